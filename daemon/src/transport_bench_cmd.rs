//! `p2x bench-transport`: a 1 MiB map message between two processes on one
//! host — round-trip latency (p50, p99) and one-way throughput — over the
//! iceoryx2 bus, the Zenoh bus (both through the postcard codec) and raw
//! Zenoh puts of the same size (no codec), each against a child process
//! that echoes.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_protocol::bus::{Bus, Listen, Route};

use p2x_protocol::msg::{Envelope, MapTile, Message};
use zenoh::Wait;

use crate::explore_cmd::percentile;
use crate::shell_args::TransportArgs;

/// Arguments of `p2x bench-transport`.
#[derive(Debug, clap::Args)]
pub struct TransportBenchArgs {
    /// Message size (bytes of tile payload).
    #[arg(long, default_value_t = 1 << 20)]
    pub size: usize,
    /// Round trips for the latency figures.
    #[arg(long, default_value_t = 200)]
    pub round_trips: usize,
    /// Messages for the throughput figure.
    #[arg(long, default_value_t = 200)]
    pub burst: usize,
    /// Transports to measure: iceoryx2, zenoh, zenoh-raw.
    #[arg(long, default_value = "iceoryx2,zenoh,zenoh-raw")]
    pub transports: String,
    /// Internal: run as the echoing child for this transport.
    #[arg(long, hide = true)]
    pub echo: Option<String>,
    /// Internal: fleet / key prefix of the child.
    #[arg(long, hide = true, default_value = "")]
    pub fleet: String,
    /// Internal: Zenoh endpoint of the child.
    #[arg(long, hide = true, default_value = "")]
    pub endpoint: String,
}

const WAIT: Duration = Duration::from_secs(20);

/// A message endpoint of either kind: the bus (codec) or raw Zenoh bytes.
enum Link {
    Bus {
        bus: Box<dyn Bus>,
        inbox: std::sync::mpsc::Receiver<Envelope>,
        me: u32,
    },
    Raw {
        session: zenoh::Session,
        inbox: std::sync::mpsc::Receiver<usize>,
        out: String,
        _sub: zenoh::pubsub::Subscriber<()>,
    },
}

impl Link {
    fn open(transport: &str, fleet: &str, endpoint: &str, parent: bool) -> Result<Self> {
        let (listen, connect) = if parent { (endpoint, "") } else { ("", endpoint) };
        match transport {
            "iceoryx2" | "zenoh" => {
                let args = TransportArgs {
                    transport: transport.into(),
                    fleet: fleet.into(),
                    zenoh_listen: listen.into(),
                    zenoh_connect: connect.into(),
                    zenoh_config: None,
                };
                // both sides publish map tiles into the uplink (as robots 1 and
                // 2) and skip their own: the message type and route map data takes
                let bus = args.open()?;
                let inbox = bus.listen(Listen::Uplinks)?;
                Ok(Link::Bus { bus, inbox, me: if parent { 1 } else { 2 } })
            }
            "zenoh-raw" => {
                let mut c = zenoh::Config::default();
                let list = |s: &str| if s.is_empty() { "[]".to_string() } else { format!("[\"{s}\"]") };
                let e = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
                c.insert_json5("mode", "\"peer\"").map_err(e)?;
                c.insert_json5("scouting/multicast/enabled", "false").map_err(e)?;
                c.insert_json5("listen/endpoints", &list(listen)).map_err(e)?;
                c.insert_json5("connect/endpoints", &list(connect)).map_err(e)?;
                let session = zenoh::open(c).wait().map_err(e)?;
                let (hear, out) = if parent { ("pong", "ping") } else { ("ping", "pong") };
                let (tx, inbox) = std::sync::mpsc::channel();
                let sub = session
                    .declare_subscriber(format!("{fleet}/{hear}"))
                    .callback(move |s| {
                        let _ = tx.send(s.payload().len());
                    })
                    .wait()
                    .map_err(e)?;
                Ok(Link::Raw { session, inbox, out: format!("{fleet}/{out}"), _sub: sub })
            }
            other => bail!("unknown transport `{other}` (iceoryx2, zenoh, zenoh-raw)"),
        }
    }

    fn send(&self, payload: &[u8], seq: u64) -> Result<()> {
        match self {
            Link::Bus { bus, me, .. } => {
                let m = Message::MapTile(MapTile { seq, tx: 0, ty: 0, packed: payload.to_vec() });
                bus.send(Route::Uplink(*me), &Envelope::new(*me, m))?;
            }
            Link::Raw { session, out, .. } => session
                .put(out.clone(), payload.to_vec())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put: {e}"))?,
        }
        Ok(())
    }

    /// Receive one message; its payload size.
    fn recv(&self, within: Duration) -> Option<usize> {
        match self {
            Link::Bus { inbox, me, .. } => {
                let deadline = Instant::now() + within;
                loop {
                    let e = inbox.recv_timeout(deadline.saturating_duration_since(Instant::now())).ok()?;
                    if e.robot == *me {
                        continue;
                    }
                    return Some(match e.message {
                        Message::MapTile(t) => t.packed.len(),
                        _ => 0,
                    });
                }
            }
            Link::Raw { inbox, .. } => inbox.recv_timeout(within).ok(),
        }
    }
}

/// Run the benchmark (or the echoing child).
pub fn run(args: &TransportBenchArgs) -> Result<()> {
    if let Some(t) = &args.echo {
        let link = Link::open(t, &args.fleet, &args.endpoint, false)?;
        while let Some(n) = link.recv(Duration::from_secs(30)) {
            link.send(&vec![0u8; n], 0)?;
        }
        return Ok(());
    }
    let payload = vec![0x5au8; args.size];
    let exe = std::env::current_exe()?;
    println!("{:<12}{:>12}{:>12}{:>16}", "transport", "rtt p50 ms", "rtt p99 ms", "throughput MiB/s");
    for t in args.transports.split(',').map(str::trim) {
        let fleet = format!("tb{}{}", std::process::id(), t.replace('-', ""));
        let endpoint = if t == "iceoryx2" {
            String::new()
        } else {
            format!("tcp/127.0.0.1:{}", p2x_protocol::bus::zenoh::free_loopback_port()?)
        };
        let link = Link::open(t, &fleet, &endpoint, true)?;
        let mut child = Command::new(&exe)
            .args(["bench-transport", "--echo", t, "--fleet", &fleet, "--endpoint", &endpoint])
            .stdout(Stdio::null())
            .spawn()
            .context("starting the echo process")?;
        // handshake: small pings until one comes back
        let t0 = Instant::now();
        loop {
            link.send(&[0; 8], 0)?;
            if link.recv(Duration::from_millis(200)).is_some() {
                break;
            }
            if t0.elapsed() > WAIT {
                let _ = child.kill();
                bail!("{t}: the echo process never answered");
            }
        }
        while link.recv(Duration::from_millis(300)).is_some() {}
        let mut rtt = Vec::with_capacity(args.round_trips);
        for k in 0..args.round_trips {
            let s = Instant::now();
            link.send(&payload, k as u64)?;
            let n = link.recv(WAIT).with_context(|| format!("{t}: round trip {k} lost"))?;
            if n != args.size {
                bail!("{t}: echoed {n} bytes instead of {}", args.size);
            }
            rtt.push(s.elapsed().as_secs_f64() * 1e3);
        }
        // throughput: `burst` full-size messages sent back to back, each echoed
        let s = Instant::now();
        for k in 0..args.burst {
            link.send(&payload, k as u64)?;
        }
        for k in 0..args.burst {
            link.recv(WAIT).with_context(|| format!("{t}: burst message {k} lost"))?;
        }
        let secs = s.elapsed().as_secs_f64();
        let mib = (2 * args.burst * args.size) as f64 / (1 << 20) as f64;
        println!("{:<12}{:>12.3}{:>12.3}{:>16.0}", t, percentile(&rtt, 0.5), percentile(&rtt, 0.99), mib / secs);
        drop(link);
        let _ = child.kill();
        let _ = child.wait();
    }
    println!("(round trip = one {}-byte message there and back between two processes; throughput counts both directions of {} echoed messages)", args.size, args.burst);
    Ok(())
}
