//! Zenoh backend: peer mode on loopback by default, or any mode (router,
//! client, TLS) from a Zenoh config file. Map data is sent with
//! `CongestionControl::Block`; robot presence uses liveliness tokens. A
//! large map tile borrows its received payload (joined once where Zenoh
//! delivers it in fragments) instead of a second copy. Large messages are
//! encoded into, and joined into, buffers kept for reuse
//! ([`super::buffers`]), so their memory is not mapped afresh each time.

use std::borrow::Cow;
use std::collections::hash_map::Entry;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, RwLock};

use zenoh::bytes::ZBytes;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use super::buffers::{BufferPool, Pooled, POOLED_MIN_BYTES};
use super::{inbox, Bus, BusError, Inbox, InboxSender, Listen, Presence, PresenceToken, Route, SharedCounters};
use crate::codec::{self, CounterSnapshot};
use crate::keys;
use crate::msg::{Envelope, RobotId};
use crate::wire_bytes::HeldBuffer;

/// How to open the Zenoh session.
#[derive(Debug, Clone, PartialEq)]
pub enum ZenohMode {
    /// Peer mode, multicast scouting off: listen on `listen`, connect to `connect`
    /// (endpoints such as `tcp/127.0.0.1:7447`).
    Peer {
        /// Endpoints to listen on.
        listen: Vec<String>,
        /// Endpoints to connect to.
        connect: Vec<String>,
    },
    /// A Zenoh JSON5 config file (router, client, TLS, access control).
    ConfigFile(PathBuf),
}

const BACKEND: &str = "zenoh";

/// Concrete keys a bus has received valid messages on, at most this many,
/// are declared to its session ([`ReceivedKeys`]).
pub const MAX_DECLARED_KEYS: usize = 4096;

/// The concrete keys this bus has received valid messages on, each
/// declared to its session. Zenoh keeps a route for a key only where the
/// key has a resource of its own; a key that only wildcard subscriptions
/// match (a robot's uplink at the coordinator, `p2x/<fleet>/robot/*/map`)
/// is routed afresh for every message otherwise: matched against every
/// resource and subscription. At most [`MAX_DECLARED_KEYS`] (beyond them,
/// messages are still delivered, routed each time), and only after a
/// message on the key decoded and passed the checks, so a peer that sends
/// garbage on made-up keys declares nothing.
struct ReceivedKeys {
    state: RwLock<Declared>,
}

/// What [`ReceivedKeys`] guards.
struct Declared {
    /// The session to declare on; let go when the bus closes, so no
    /// subscription callback keeps it open.
    session: Option<Session>,
    /// The declarations by key, each undeclared when dropped.
    keys: HashMap<String, KeyExpr<'static>>,
}

impl ReceivedKeys {
    fn new(session: &Session) -> Self {
        Self { state: RwLock::new(Declared { session: Some(session.clone()), keys: HashMap::new() }) }
    }

    /// Declare `key` unless it is declared already, the limit is reached or
    /// the bus has closed.
    fn learn(&self, key: &KeyExpr<'_>) {
        // every message asks; a new key is rare
        if self.state.read().map_or(true, |s| s.keys.contains_key(key.as_str())) {
            return;
        }
        let Ok(mut state) = self.state.write() else { return };
        let Declared { session, keys } = &mut *state;
        if keys.len() >= MAX_DECLARED_KEYS || keys.contains_key(key.as_str()) {
            return;
        }
        let Some(session) = session else { return };
        match session.declare_keyexpr(key.as_str().to_string()).wait() {
            Ok(k) => {
                keys.insert(key.as_str().to_string(), k);
            }
            Err(e) => tracing::debug!("zenoh: declaring {key}: {e}"),
        }
    }

    /// Keys declared now.
    fn len(&self) -> usize {
        self.state.read().map_or(0, |s| s.keys.len())
    }

    /// Undeclare every key and let the session go.
    fn close(&self) {
        if let Ok(mut state) = self.state.write() {
            state.keys.clear();
            state.session = None;
        }
    }
}

/// A bus over one Zenoh session.
pub struct ZenohBus {
    fleet: String,
    session: Session,
    /// Keys received on, declared so that Zenoh keeps their routes.
    received: Arc<ReceivedKeys>,
    /// A publisher per route and message kind (the two name the key).
    publishers: Mutex<HashMap<(Route, &'static str), Publisher<'static>>>,
    subscribers: Mutex<Vec<Subscriber<()>>>,
    counters: SharedCounters,
    /// Buffers of large messages, sent and received, kept for reuse.
    buffers: Arc<BufferPool>,
    /// Stops the TLS probe's thread (a client config with mutual TLS) when dropped.
    _probe: Option<ProbeGuard>,
}

/// Set when the bus goes: the probe thread ends.
struct ProbeGuard(Arc<std::sync::atomic::AtomicBool>);

impl Drop for ProbeGuard {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Probe `target` until the coordinator answers: a refused handshake is
/// logged once as an error with the reason (Zenoh keeps retrying).
fn spawn_probe(target: super::tls_probe::ProbeTarget) -> Option<ProbeGuard> {
    use super::tls_probe::{probe, Probe};
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    let spawned = std::thread::Builder::new().name("p2x-tls-probe".into()).spawn(move || {
        while !flag.load(std::sync::atomic::Ordering::Relaxed) {
            match probe(&target, std::time::Duration::from_secs(2)) {
                Probe::Accepted => return,
                Probe::Refused(reason) => {
                    tracing::error!("zenoh: tls/{}: {reason}", target.address);
                    return;
                }
                Probe::Unreachable => std::thread::sleep(std::time::Duration::from_secs(2)),
            }
        }
    });
    spawned.ok().map(|_| ProbeGuard(stop))
}

impl ZenohBus {
    /// Open a session for `fleet`.
    pub fn open(fleet: &str, mode: &ZenohMode) -> Result<Self, BusError> {
        let fail = |e: zenoh::Error| BusError::transport(BACKEND, e);
        let mut config = match mode {
            ZenohMode::ConfigFile(path) => {
                let config = zenoh::Config::from_file(path)
                    .map_err(|e| BusError::transport(BACKEND, format!("config {}: {e}", path.display())))?;
                super::tls_check::check_own_certificates(&config, x509_parser::time::ASN1Time::now())
                    .map_err(|e| BusError::transport(BACKEND, format!("config {}: {e}", path.display())))?;
                config
            }
            ZenohMode::Peer { listen, connect } => {
                let mut c = zenoh::Config::default();
                let list = |v: &[String]| serde_json_list(v);
                c.insert_json5("mode", "\"peer\"").map_err(fail)?;
                c.insert_json5("scouting/multicast/enabled", "false").map_err(fail)?;
                c.insert_json5("listen/endpoints", &list(listen)).map_err(fail)?;
                c.insert_json5("connect/endpoints", &list(connect)).map_err(fail)?;
                c
            }
        };
        // refuse oversize messages while they are reassembled, not after
        let limit = (codec::MAX_MESSAGE_BYTES + (64 << 10)).to_string();
        config.insert_json5("transport/link/rx/max_message_size", &limit).map_err(fail)?;
        let probe = super::tls_probe::target_of(&config).and_then(spawn_probe);
        let session = zenoh::open(config).wait().map_err(fail)?;
        Ok(Self {
            fleet: fleet.to_string(),
            received: Arc::new(ReceivedKeys::new(&session)),
            session,
            publishers: Mutex::new(HashMap::new()),
            subscribers: Mutex::new(Vec::new()),
            counters: SharedCounters::default(),
            buffers: Arc::default(),
            _probe: probe,
        })
    }

    fn subscribe(&self, key: &str, tx: InboxSender) -> Result<(), BusError> {
        let counters = self.counters.clone();
        let fleet = self.fleet.clone();
        let buffers = self.buffers.clone();
        let received = self.received.clone();
        let sub = self
            .session
            .declare_subscriber(key.to_string())
            .callback(move |sample| {
                // the key names the sender and the kind: the header must agree
                let Some((robot, kind)) = keys::origin_of(&fleet, sample.key_expr().as_str()) else {
                    counters.drop_bad_key(sample.key_expr().as_str());
                    return;
                };
                let origin = codec::Origin { robot: Some(robot), kind: Some(kind) };
                let payload = sample.payload();
                let decoded = if payload.len() >= codec::HOLD_MIN_BYTES {
                    counters.accept_held(Box::new(HeldPayload::of(payload, &buffers)), origin)
                } else {
                    counters.accept(&payload.to_bytes(), origin)
                };
                if let Ok(e) = decoded {
                    received.learn(sample.key_expr());
                    let _ = tx.send(e);
                }
            })
            .wait()
            .map_err(|e| BusError::transport(BACKEND, e))?;
        self.subscribers.lock().map_err(|e| BusError::transport(BACKEND, e))?.push(sub);
        Ok(())
    }
}

impl ZenohBus {
    /// Buffers of large messages kept idle for reuse now (encode and join).
    pub fn idle_buffers(&self) -> usize {
        self.buffers.idle()
    }

    /// Concrete keys received on and declared to the session now (at most
    /// [`MAX_DECLARED_KEYS`]).
    pub fn declared_keys(&self) -> usize {
        self.received.len()
    }

    /// Put raw bytes on `key` (under nothing: the whole key expression), as a
    /// faulty or hostile peer would: fault injection and its tests.
    pub fn put_raw(&self, key: &str, bytes: Vec<u8>) -> Result<(), BusError> {
        self.session
            .put(key.to_string(), bytes)
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| BusError::transport(BACKEND, e))
    }
}

/// A large received payload that a decoded tile borrows: Zenoh's own
/// buffer when the payload is one slice, else the fragments joined once
/// into a buffer of the bus's pool (given back when the tile is dropped).
enum HeldPayload {
    Shared(ZBytes),
    Joined(Pooled),
}

impl HeldPayload {
    fn of(payload: &ZBytes, pool: &Arc<BufferPool>) -> Self {
        if payload.slices().nth(1).is_none() {
            return Self::Shared(payload.clone());
        }
        let mut joined = pool.take(payload.len());
        for slice in payload.slices() {
            crate::copy::extend(&mut joined, slice);
        }
        Self::Joined(Pooled::new(joined, pool.clone()))
    }
}

impl HeldBuffer for HeldPayload {
    fn bytes(&self) -> &[u8] {
        match self {
            // one slice, so `to_bytes` borrows
            Self::Shared(payload) => match payload.to_bytes() {
                Cow::Borrowed(bytes) => bytes,
                Cow::Owned(_) => &[],
            },
            Self::Joined(bytes) => bytes.as_ref(),
        }
    }
}

/// A JSON list of strings.
fn serde_json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("\"{}\"", s.replace('"', ""))).collect();
    format!("[{}]", quoted.join(","))
}

impl Bus for ZenohBus {
    fn name(&self) -> &'static str {
        BACKEND
    }
    fn send(&self, route: Route, message: &Envelope) -> Result<(), BusError> {
        // a large message in a kept buffer that Zenoh gives back once sent
        let large = |len| len >= POOLED_MIN_BYTES;
        let buf =
            codec::encode_with(
                message,
                |len| if large(len) { self.buffers.take(len) } else { Vec::with_capacity(len) },
            )?;
        let bytes: ZBytes = if large(buf.len()) {
            bytes::Bytes::from_owner(Pooled::new(buf, self.buffers.clone())).into()
        } else {
            buf.into()
        };
        let kind = message.message.kind();
        let mut pubs = self.publishers.lock().map_err(|e| BusError::transport(BACKEND, e))?;
        let publisher = match pubs.entry((route, kind)) {
            Entry::Occupied(p) => p.into_mut(),
            Entry::Vacant(slot) => slot.insert(
                self.session
                    .declare_publisher(keys::route_key(&self.fleet, route, kind))
                    .congestion_control(CongestionControl::Block)
                    .wait()
                    .map_err(|e| BusError::transport(BACKEND, e))?,
            ),
        };
        publisher.put(bytes).wait().map_err(|e| BusError::transport(BACKEND, e))
    }
    fn listen(&self, what: Listen) -> Result<Inbox, BusError> {
        let (tx, rx) = inbox();
        for key in keys::listen_keys(&self.fleet, what) {
            self.subscribe(&key, tx.clone())?;
        }
        Ok(rx)
    }
    fn announce(&self, id: RobotId) -> Result<Option<Box<dyn PresenceToken>>, BusError> {
        let token = self
            .session
            .liveliness()
            .declare_token(keys::alive(&self.fleet, id))
            .wait()
            .map_err(|e| BusError::transport(BACKEND, e))?;
        Ok(Some(Box::new(token)))
    }
    fn presence(&self) -> Result<Option<Inbox<Presence>>, BusError> {
        let (tx, rx) = inbox();
        let prefix = keys::alive_prefix(&self.fleet);
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(format!("{prefix}*"))
            .history(true)
            .callback(move |sample| {
                let id = sample.key_expr().as_str().strip_prefix(&prefix).and_then(|s| s.parse::<RobotId>().ok());
                if let Some(id) = id {
                    let event = match sample.kind() {
                        SampleKind::Put => Presence::Joined(id),
                        SampleKind::Delete => Presence::Left(id),
                    };
                    let _ = tx.send(event);
                }
            })
            .wait()
            .map_err(|e| BusError::transport(BACKEND, e))?;
        self.subscribers.lock().map_err(|e| BusError::transport(BACKEND, e))?.push(sub);
        Ok(Some(rx))
    }
    fn counters(&self) -> CounterSnapshot {
        self.counters.snapshot()
    }
    fn set_sender_budget(&self, budget: crate::codec::SenderBudget) {
        self.counters.set_budget(budget);
    }
    fn take_version_mismatches(&self) -> Vec<(RobotId, u16)> {
        self.counters.take_mismatches()
    }
}

/// A free TCP port on loopback (bound, then released) for a peer to listen on.
pub fn free_loopback_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

impl Drop for ZenohBus {
    fn drop(&mut self) {
        if let Ok(mut subs) = self.subscribers.lock() {
            subs.clear();
        }
        self.received.close();
        let _ = self.session.close().wait();
    }
}
