//! iceoryx2 backend: zero-copy publish–subscribe between processes on one
//! host. Messages are encoded straight into the loaned shared-memory sample
//! (a map tile can be built there: [`Bus::send_tile`]); receivers decode
//! from shared memory, and a large map tile keeps its sample instead of a
//! copy of its cells (at most [`MAX_HELD`] samples per receiver at a time;
//! beyond that, or below [`codec::HOLD_MIN_BYTES`], the cells are copied
//! and the sample released at once). Publishers retry until delivered (no
//! overflow), so map data is never lost. Each publish–subscribe service has
//! an event service beside it (`…/wake`): a sender notifies after every
//! sample. A direct inbox ([`Bus::listen_direct`]) has no thread of its
//! own: its reader drains the subscriber where it stands and waits on the
//! event's listener itself — a blocking wait in a thread, the listener's
//! file descriptor polled by tokio in a task — so a message wakes the
//! thread that consumes it and nothing else; its senders block once its
//! subscriber's buffer is full and unread. A plain inbox ([`Bus::listen`])
//! has a thread that drains the same way into a channel, so a reader busy
//! for a while (a planning pass) never holds up a sender. A wait lasts at
//! most [`RECHECK`] before looking again, so a sender that died between
//! its sample and its notification delays a message, never loses it. A bus
//! that is dropped wakes its own receivers to end them. No presence: the
//! coordinator relies on silence timeouts.

use std::collections::{HashMap, VecDeque};
use std::future::Future;
use std::os::fd::{AsRawFd, RawFd};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use iceoryx2::node::NodeState;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::file_descriptor::FileDescriptorBased;
use tokio::io::unix::AsyncFd;

use super::inbox::{pulled, Pull};
use super::{inbox, Bus, BusError, Inbox, InboxSender, Listen, Presence, PresenceToken, Route, SharedCounters};
use crate::codec::{self, CounterSnapshot, TileHead, TileWriter};
use crate::msg::{Envelope, RobotId};
use crate::wire_bytes::HeldBuffer;

const BACKEND: &str = "iceoryx2";
/// Robots a fleet may have on one host (plus tools: status viewers, load tests).
const MAX_ROBOTS: usize = 256;
/// Samples one receiver keeps for the large tiles it handed on undecoded
/// (each until its message is dropped); the publishers' pools hold that
/// many more samples per subscriber, so a slow consumer never starves them.
pub const MAX_HELD: usize = 4;
/// The longest a receiver waits before looking at its subscriber again
/// even without a notification (a sender that died between its sample and
/// its notification delays that sample by at most this).
pub const RECHECK: Duration = Duration::from_secs(1);

/// Port limits and subscriber buffer of one service. Shared memory per
/// publisher grows with subscribers × buffer × sample size, so each route
/// gets only what it needs: many publishers into the uplink, many
/// subscribers to the status, few of either on a robot's downlink.
#[derive(Clone, Copy)]
struct Limits {
    publishers: usize,
    subscribers: usize,
    buffer: usize,
}

fn limits(route: Route) -> Limits {
    match route {
        Route::Uplink(_) => Limits { publishers: MAX_ROBOTS, subscribers: 4, buffer: 256 },
        Route::Downlink(_) | Route::Sensor(_) => Limits { publishers: 4, subscribers: 4, buffer: 64 },
        Route::Status => Limits { publishers: 4, subscribers: MAX_ROBOTS, buffer: 4 },
    }
}

/// iceoryx2's thread-safe inter-process service: its ports may be shared
/// between threads (an inbox is read from any tokio worker), and its event
/// is a Unix datagram socket, whose file descriptor tokio can poll.
type Service = iceoryx2::service::ipc_threadsafe::Service;

type Pub = iceoryx2::port::publisher::Publisher<Service, [u8], ()>;
type PubSubFactory = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, [u8], ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Service>;
type Notifier = iceoryx2::port::notifier::Notifier<Service>;

/// A bus over iceoryx2 services `p2x/<fleet>/uplink`, `…/robot/<id>/downlink`, `…/status`.
pub struct IceoryxBus {
    fleet: String,
    node: Arc<Node<Service>>,
    services: Mutex<HashMap<String, Arc<PubSubFactory>>>,
    events: Mutex<HashMap<String, Arc<EventFactory>>>,
    publishers: Mutex<HashMap<String, (Pub, Notifier)>>,
    /// The events this bus listens to: dropped, it notifies each once to
    /// wake its receivers (they wait without a timeout). The notifier is
    /// made then, not kept: a notifier holds a connection to every
    /// listener of its event, and the status event has one per robot.
    listened: Mutex<Vec<Arc<EventFactory>>>,
    counters: SharedCounters,
    stop: Arc<AtomicBool>,
}

fn fail(e: impl std::fmt::Debug) -> BusError {
    BusError::transport(BACKEND, format!("{e:?}"))
}

impl IceoryxBus {
    /// Create a node for `fleet`, after removing what dead processes left behind.
    pub fn open(fleet: &str) -> Result<Self, BusError> {
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        let _ = Node::<Service>::list(Config::global_config(), |state| {
            if let NodeState::Dead(view) = state {
                let _ = view.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
        let node =
            NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<Service>().map_err(fail)?;
        Ok(Self {
            fleet: fleet.to_string(),
            node: Arc::new(node),
            services: Mutex::new(HashMap::new()),
            events: Mutex::new(HashMap::new()),
            publishers: Mutex::new(HashMap::new()),
            listened: Mutex::new(Vec::new()),
            counters: SharedCounters::default(),
            stop: Arc::new(AtomicBool::new(false)),
        })
    }

    fn service_name(&self, route: Route) -> String {
        match route {
            Route::Uplink(_) => format!("p2x/{}/uplink", self.fleet),
            Route::Downlink(id) => format!("p2x/{}/robot/{id}/downlink", self.fleet),
            Route::Status => format!("p2x/{}/status", self.fleet),
            Route::Sensor(id) => format!("p2x/{}/robot/{id}/sensor", self.fleet),
        }
    }

    fn service(&self, route: Route) -> Result<Arc<PubSubFactory>, BusError> {
        let name = self.service_name(route);
        let name = name.as_str();
        let limits = limits(route);
        let mut services = self.services.lock().map_err(fail)?;
        if let Some(s) = services.get(name) {
            return Ok(s.clone());
        }
        let service_name: ServiceName = name.try_into().map_err(fail)?;
        let s = self
            .node
            .service_builder(&service_name)
            .publish_subscribe::<[u8]>()
            .max_publishers(limits.publishers)
            .max_subscribers(limits.subscribers)
            .max_nodes(MAX_ROBOTS + 8)
            .subscriber_max_buffer_size(limits.buffer)
            .subscriber_max_borrowed_samples(MAX_HELD + 1)
            .history_size(0)
            .enable_safe_overflow(false)
            .open_or_create()
            .map_err(fail)?;
        let s = Arc::new(s);
        services.insert(name.to_string(), s.clone());
        Ok(s)
    }

    /// The event service that wakes `route`'s receivers.
    fn event(&self, route: Route) -> Result<Arc<EventFactory>, BusError> {
        let name = format!("{}/wake", self.service_name(route));
        let limits = limits(route);
        let mut events = self.events.lock().map_err(fail)?;
        if let Some(e) = events.get(&name) {
            return Ok(e.clone());
        }
        let service_name: ServiceName = name.as_str().try_into().map_err(fail)?;
        let e = self
            .node
            .service_builder(&service_name)
            .event()
            // the senders' notifiers and the wakers of buses being dropped
            .max_notifiers(limits.publishers + limits.subscribers)
            .max_listeners(limits.subscribers)
            .max_nodes(MAX_ROBOTS + 8)
            .open_or_create()
            .map_err(fail)?;
        let e = Arc::new(e);
        events.insert(name, e.clone());
        Ok(e)
    }

    /// A subscriber and a listener for `what`, drained by whoever holds them.
    fn receiver(&self, what: Listen) -> Result<Receiver, BusError> {
        let route = match what {
            Listen::Uplinks => Route::Uplink(0),
            Listen::Uplink(id) => Route::Uplink(id),
            Listen::Downlink(id) => Route::Downlink(id),
            Listen::Status => Route::Status,
            Listen::Sensor(id) => Route::Sensor(id),
        };
        let service = self.service(route)?;
        let subscriber = service.subscriber_builder().buffer_size(limits(route).buffer).create().map_err(fail)?;
        let event = self.event(route)?;
        let listener = event.listener_builder().create().map_err(fail)?;
        self.listened.lock().map_err(fail)?.push(event);
        Ok(Receiver {
            polled: OnceLock::new(),
            subscriber,
            listener,
            counters: self.counters.clone(),
            stop: self.stop.clone(),
            what,
            held: Arc::new(AtomicUsize::new(0)),
        })
    }

    /// Loan a sample of `len` bytes on `route`, let `write` initialise it
    /// (returning the bytes it wrote), send it and notify the receivers.
    fn publish(
        &self,
        route: Route,
        len: usize,
        write: impl FnOnce(&mut [std::mem::MaybeUninit<u8>]) -> Result<usize, BusError>,
    ) -> Result<(), BusError> {
        let name = self.service_name(route);
        let mut pubs = self.publishers.lock().map_err(fail)?;
        if !pubs.contains_key(&name) {
            let p = self
                .service(route)?
                .publisher_builder()
                .initial_max_slice_len(2048)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .create()
                .map_err(fail)?;
            let n = self.event(route)?.notifier_builder().create().map_err(fail)?;
            pubs.insert(name.clone(), (p, n));
        }
        let (publisher, notifier) = pubs.get(&name).ok_or_else(|| fail("publisher vanished"))?;
        // loaned uninitialised: zeroing 1 MiB first would cost as much as writing it
        let mut sample = publisher.loan_slice_uninit(len).map_err(fail)?;
        let written = write(sample.payload_mut())?;
        if written != len {
            return Err(BusError::transport(BACKEND, format!("wrote {written} of {len} bytes")));
        }
        #[allow(unsafe_code)]
        // SAFETY: `write` initialised bytes 0..written (its contract, kept
        // by the codec and by `TileWriter`), and written == len is the
        // whole loaned slice
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(fail)?;
        notifier.notify().map_err(fail)?;
        Ok(())
    }
}

impl Bus for IceoryxBus {
    fn name(&self) -> &'static str {
        BACKEND
    }
    fn send(&self, route: Route, message: &Envelope) -> Result<(), BusError> {
        let len = codec::encoded_len(message)?;
        self.publish(route, len, |buf| Ok(codec::encode_into_uninit(message, buf)?))
    }
    fn send_tile(
        &self,
        route: Route,
        head: TileHead,
        len: usize,
        fill: &mut dyn FnMut(&mut TileWriter<'_>),
    ) -> Result<(), BusError> {
        let prefix = codec::tile_prefix(&head, len)?;
        self.publish(route, prefix.len() + len, |buf| {
            let (front, packed) = buf.split_at_mut(prefix.len());
            crate::copy::write_uninit(front, &prefix);
            let mut writer = TileWriter::new(packed);
            fill(&mut writer);
            Ok(prefix.len() + writer.finish()?)
        })
    }
    fn listen(&self, what: Listen) -> Result<Inbox, BusError> {
        let receiver = self.receiver(what)?;
        let (tx, rx) = inbox();
        std::thread::Builder::new()
            .name("iceoryx2-listen".into())
            .spawn(move || forward(&receiver, &tx))
            .map_err(fail)?;
        Ok(rx)
    }
    fn listen_direct(&self, what: Listen) -> Result<Inbox, BusError> {
        Ok(pulled(self.receiver(what)?))
    }
    fn announce(&self, _id: RobotId) -> Result<Option<Box<dyn PresenceToken>>, BusError> {
        Ok(None)
    }
    fn presence(&self) -> Result<Option<Inbox<Presence>>, BusError> {
        Ok(None)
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

/// One listener's end, drained by its inbox's reader: the subscriber,
/// the event's listener that says it has more, and (in a tokio task) that
/// listener's socket registered with tokio.
struct Receiver {
    /// Declared first: deregistered before the listener closes its socket.
    polled: OnceLock<Option<AsyncFd<Socket>>>,
    subscriber: iceoryx2::port::subscriber::Subscriber<Service, [u8], ()>,
    listener: iceoryx2::port::listener::Listener<Service>,
    counters: SharedCounters,
    stop: Arc<AtomicBool>,
    what: Listen,
    /// Samples handed on undecoded and not yet released.
    held: Arc<AtomicUsize>,
}

/// The listener's socket as tokio polls it (the listener owns it).
struct Socket(RawFd);

impl AsRawFd for Socket {
    fn as_raw_fd(&self) -> RawFd {
        self.0
    }
}

impl Receiver {
    /// The messages this listener wants: a robot's downlink and sensor
    /// services carry only its own messages; the uplink is shared, so any
    /// local process may speak for any robot (iceoryx2 trusts the host's
    /// users), and one robot's uplink is the shared service's messages from
    /// that robot.
    fn origin(&self) -> Option<RobotId> {
        match self.what {
            Listen::Downlink(id) | Listen::Sensor(id) => Some(id),
            Listen::Status => Some(0),
            Listen::Uplinks | Listen::Uplink(_) => None,
        }
    }

    /// The socket registered with the running tokio runtime, once; `None`
    /// when it cannot be (the task then looks every [`RECHECK`]).
    fn polled(&self) -> Option<&AsyncFd<Socket>> {
        self.polled
            .get_or_init(|| {
                #[allow(unsafe_code)]
                // SAFETY: the listener owns the socket and outlives the
                // registration (`polled` is dropped before `listener`), and
                // nothing closes or replaces the descriptor meanwhile
                let registered = unsafe {
                    let fd = self.listener.file_descriptor().native_handle();
                    AsyncFd::register_with_interest(Socket(fd), tokio::io::Interest::READABLE)
                };
                registered.inspect_err(|e| tracing::warn!("iceoryx2: cannot poll the listener's socket: {e}")).ok()
            })
            .as_ref()
    }

    /// Empty the listener's pending notifications (they are read after
    /// a wake-up, before the subscriber is drained).
    fn take_notifications(&self) {
        match self.listener.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => tracing::warn!("iceoryx2 event wait failed: {e:?}"),
        }
    }
}

impl Pull<Envelope> for Receiver {
    fn pull(&self, into: &mut VecDeque<Envelope>) -> bool {
        if self.stop.load(Ordering::Acquire) {
            return false;
        }
        let robot = self.origin();
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    let origin = codec::Origin { robot, kind: None };
                    let bytes = sample.payload();
                    let held = &self.held;
                    let decoded = if bytes.len() >= codec::HOLD_MIN_BYTES && held.load(Ordering::Acquire) < MAX_HELD {
                        held.fetch_add(1, Ordering::AcqRel);
                        let sample = HeldSample { sample: Some(sample), held: held.clone() };
                        self.counters.accept_held(Box::new(sample), origin)
                    } else {
                        self.counters.accept(bytes, origin)
                    };
                    if let Ok(e) = decoded {
                        if !matches!(self.what, Listen::Uplink(id) if e.robot != id) {
                            into.push_back(e);
                        }
                    }
                }
                Ok(None) => return true,
                Err(e) => {
                    // looked at again after the next wait
                    tracing::warn!("iceoryx2 receive failed: {e:?}");
                    return true;
                }
            }
        }
    }

    fn wait(&self, timeout: Duration) {
        match self.listener.timed_wait(|_| {}, timeout.min(RECHECK)) {
            // a signal handled on this thread: the caller looks and waits again
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => {
                tracing::warn!("iceoryx2 event wait failed: {e:?}");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }

    fn signalled(&self) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        Box::pin(async move {
            let Some(fd) = self.polled() else {
                tokio::time::sleep(RECHECK).await;
                return;
            };
            if let Ok(Ok(mut ready)) = tokio::time::timeout(RECHECK, fd.readable()).await {
                self.take_notifications();
                // a notification after the one just read is still seen:
                // tokio keeps readiness that came after this guard's
                ready.clear_ready();
            }
        })
    }
}

/// A plain inbox's thread: drain `receiver` into `tx`, wait, again, until
/// the bus or the inbox is gone.
fn forward(receiver: &Receiver, tx: &InboxSender) {
    let mut got = VecDeque::new();
    loop {
        let open = receiver.pull(&mut got);
        if got.drain(..).any(|e| tx.send(e).is_err()) || !open {
            return;
        }
        receiver.wait(RECHECK);
    }
}

/// A received sample whose bytes a decoded message borrows; counted in
/// `held` until it is released.
struct HeldSample {
    sample: Option<iceoryx2::sample::Sample<Service, [u8], ()>>,
    held: Arc<AtomicUsize>,
}

impl HeldBuffer for HeldSample {
    fn bytes(&self) -> &[u8] {
        self.sample.as_ref().map_or(&[], |s| s.payload())
    }
}

impl Drop for HeldSample {
    fn drop(&mut self) {
        // released first: the count never says less than iceoryx2 lends
        drop(self.sample.take());
        self.held.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Drop for IceoryxBus {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        // wakes every listener of those events, other processes' too: they
        // find nothing new and wait again
        if let Ok(listened) = self.listened.lock() {
            for event in listened.iter() {
                if let Ok(waker) = event.notifier_builder().create() {
                    let _ = waker.notify();
                }
            }
        }
    }
}
