//! `p2x bench-transport`: map messages of 64 B, 4 KiB, 64 KiB and 1 MiB
//! between two processes on one host — round-trip latency (p50, p99) and
//! throughput (a burst of echoed messages, at least `--burst` of them and
//! at least `--burst-mib` MiB) — over the iceoryx2 bus, the Zenoh bus
//! (both through the postcard codec) and raw Zenoh puts of the same size
//! (no codec), and `shm-raw`, the floor the iceoryx2 bus is measured
//! against (the same copies through a shared-memory ring with futex
//! wake-ups, [`crate::shm_ring`]), each against a child process that
//! echoes; `--json` writes one record per transport and size.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_protocol::bus::{Bus, Listen, Route};

use p2x_protocol::codec::TileHead;
use p2x_protocol::msg::{Envelope, Message};
use zenoh::Wait;

use crate::explore_cmd::percentile;
use crate::shell_args::TransportArgs;
use crate::shm_ring::ShmRing;

/// Arguments of `p2x bench-transport`.
#[derive(Debug, clap::Args)]
pub struct TransportBenchArgs {
    /// Message sizes (bytes of tile payload), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "64,4096,65536,1048576")]
    pub sizes: Vec<usize>,
    /// Write one record per transport and size as JSON (fields `transport`,
    /// `size_bytes`, `rtt_p50_us`, `rtt_p99_us`, `mib_per_s`).
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
    /// Round trips for the latency figures.
    #[arg(long, default_value_t = 200)]
    pub round_trips: usize,
    /// Messages for the throughput figure (at least; see `--burst-mib`).
    #[arg(long, default_value_t = 200)]
    pub burst: usize,
    /// MiB the throughput burst sends at least: small messages are sent in
    /// more than `--burst` (a burst of 200 messages of 64 B lasts a few
    /// milliseconds, too short to measure).
    #[arg(long, default_value_t = 16)]
    pub burst_mib: usize,
    /// Transports to measure: iceoryx2, zenoh, zenoh-raw, shm-raw (the
    /// same copies as the iceoryx2 bus through a plain shared-memory ring:
    /// the machine's floor, to read iceoryx2's figures against).
    #[arg(long, default_value = "iceoryx2,zenoh,zenoh-raw,shm-raw")]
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
/// Messages of a throughput burst in flight at most: well below the
/// smallest subscriber buffer a tile meets (iceoryx2's uplink holds 256).
const WINDOW: usize = 128;

/// A message endpoint of either kind: the bus (codec) or raw Zenoh bytes.
enum Link {
    Bus {
        bus: Box<dyn Bus>,
        inbox: p2x_protocol::bus::Inbox,
        me: u32,
    },
    Raw {
        session: zenoh::Session,
        inbox: std::sync::mpsc::Receiver<usize>,
        out: String,
        _sub: zenoh::pubsub::Subscriber<()>,
    },
    /// A shared-memory ring (`shm-raw`); its methods take `&mut`.
    Shm(std::cell::RefCell<ShmRing>),
}

impl Link {
    /// Open one end; `max_bytes` sizes a `shm-raw` ring's slots (the
    /// parent's; the child reads them from the ring).
    fn open(transport: &str, fleet: &str, endpoint: &str, parent: bool, max_bytes: usize) -> Result<Self> {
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
                // 2), the message type and route map data takes, and each
                // listens to the other's uplink only: neither hears itself,
                // as raw puts on two keys do not
                let bus = args.open()?;
                let (me, peer) = if parent { (1, 2) } else { (2, 1) };
                // read in this thread, which waits on the transport itself
                let inbox = bus.listen_direct(Listen::Uplink(peer))?;
                Ok(Link::Bus { bus, inbox, me })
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
            "shm-raw" => {
                let name = format!("/{fleet}");
                // a slot for every message a burst keeps in flight, and one more
                let ring = if parent { ShmRing::create(&name, WINDOW + 1, max_bytes)? } else { ShmRing::open(&name)? };
                Ok(Link::Shm(std::cell::RefCell::new(ring)))
            }
            other => bail!("unknown transport `{other}` (iceoryx2, zenoh, zenoh-raw, shm-raw)"),
        }
    }

    /// A message of `size` payload bytes as this link sends it: a map tile
    /// that the bus builds in the outgoing message (as a robot packs its
    /// cells there), raw bytes for Zenoh.
    fn outgoing(&self, size: usize) -> Outgoing {
        match self {
            Link::Bus { .. } | Link::Shm(_) => Outgoing::Built(size),
            Link::Raw { .. } => Outgoing::Raw(vec![0x5au8; size]),
        }
    }

    /// Send `out` as message `seq`: the bus writes the tile's cells in
    /// place (the loaned sample over iceoryx2; one buffer for Zenoh), an
    /// echoed tile copied from the one received; a raw put copies the
    /// bytes once; the ring writes its slot as the bus writes a sample.
    fn send(&self, out: &mut Outgoing, seq: u64) -> Result<()> {
        match (self, out) {
            (Link::Bus { bus, me, .. }, Outgoing::Built(size)) => {
                let head = TileHead { robot: *me, seq, tx: 0, ty: 0 };
                bus.send_tile(Route::Uplink(*me), head, *size, &mut |w| w.put_repeated(0x5a, w.remaining()))?;
            }
            (Link::Bus { bus, me, .. }, Outgoing::Tile(envelope)) => {
                // an echoed tile goes back under this side's robot id
                let Message::MapTile(t) = &envelope.message else { bail!("echoed a message that is no tile") };
                let head = TileHead { robot: *me, seq: t.seq, tx: t.tx, ty: t.ty };
                bus.send_tile(Route::Uplink(*me), head, t.packed.len(), &mut |w| w.put(&t.packed))?;
            }
            (Link::Raw { session, out, .. }, Outgoing::Raw(bytes)) => session
                .put(out.clone(), bytes.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put: {e}"))?,
            (Link::Shm(ring), Outgoing::Built(size)) => ring.borrow_mut().send(*size, WAIT, |s| s.fill(0x5a))?,
            _ => bail!("a message of the other kind of link"),
        }
        Ok(())
    }

    /// Receive one message within `within`: its payload size, and for the
    /// bus the message itself (an echo sends it back as it came).
    fn recv(&self, within: Duration) -> Option<(usize, Option<Outgoing>)> {
        match self {
            Link::Bus { inbox, .. } => {
                let e = inbox.recv_timeout(within).ok()?;
                let n = match &e.message {
                    Message::MapTile(t) => t.packed.len(),
                    _ => 0,
                };
                Some((n, Some(Outgoing::Tile(e))))
            }
            Link::Raw { inbox, .. } => inbox.recv_timeout(within).ok().map(|n| (n, None)),
            Link::Shm(ring) => ring.borrow_mut().recv(within, <[u8]>::len).map(|n| (n, None)),
        }
    }
}

/// A message ready to send on a [`Link`].
enum Outgoing {
    /// A tile of this many cell bytes, written where it is sent.
    Built(usize),
    /// A tile received, sent back.
    Tile(Envelope),
    Raw(Vec<u8>),
}

/// One transport at one message size.
#[derive(Debug, serde::Serialize)]
pub struct TransportRecord {
    /// iceoryx2, zenoh, zenoh-raw or shm-raw.
    pub transport: String,
    /// Payload bytes.
    pub size_bytes: usize,
    /// Median round trip (µs).
    pub rtt_p50_us: f64,
    /// 99th percentile round trip (µs).
    pub rtt_p99_us: f64,
    /// Throughput, both directions (MiB/s).
    pub mib_per_s: f64,
}

/// Messages of `size` bytes in a throughput burst: `burst`, or more where
/// that many would carry less than `burst_mib`.
fn burst_messages(size: usize, burst: usize, burst_mib: usize) -> usize {
    burst.max((burst_mib << 20).div_ceil(size.max(1)))
}

fn measure(link: &Link, t: &str, size: usize, round_trips: usize, burst: usize) -> Result<TransportRecord> {
    let mut out = link.outgoing(size);
    let mut rtt = Vec::with_capacity(round_trips);
    for k in 0..round_trips {
        let s = Instant::now();
        link.send(&mut out, k as u64)?;
        let (n, _) = link.recv(WAIT).with_context(|| format!("{t}: round trip {k} lost"))?;
        if n != size {
            bail!("{t}: echoed {n} bytes instead of {size}");
        }
        rtt.push(s.elapsed().as_secs_f64() * 1e6);
    }
    // throughput: `burst` messages sent back to back, each echoed, at most
    // `WINDOW` of them unanswered; echoes that have arrived are taken
    // between sends, as a consumer keeps up. Without the window, both sides
    // can end up blocked in a send, each on the other's full buffer: the
    // bus never drops map data (iceoryx2 retries until delivered, Zenoh
    // blocks), and here the reader is also the sender.
    let s = Instant::now();
    let mut echoed = 0;
    for k in 0..burst {
        while k - echoed >= WINDOW {
            link.recv(WAIT).with_context(|| format!("{t}: burst message {echoed} lost"))?;
            echoed += 1;
        }
        link.send(&mut out, k as u64)?;
        while echoed <= k && link.recv(Duration::ZERO).is_some() {
            echoed += 1;
        }
    }
    for k in echoed..burst {
        link.recv(WAIT).with_context(|| format!("{t}: burst message {k} lost"))?;
    }
    let secs = s.elapsed().as_secs_f64();
    let mib = (2 * burst * size) as f64 / (1 << 20) as f64;
    Ok(TransportRecord {
        transport: t.to_string(),
        size_bytes: size,
        rtt_p50_us: percentile(&rtt, 0.5),
        rtt_p99_us: percentile(&rtt, 0.99),
        mib_per_s: mib / secs,
    })
}

/// Run the benchmark (or the echoing child).
pub fn run(args: &TransportBenchArgs) -> Result<()> {
    if let Some(t) = &args.echo {
        let link = Link::open(t, &args.fleet, &args.endpoint, false, 0)?;
        if let Link::Shm(ring) = &link {
            // copied from the slot that came into one going back
            while ring.borrow_mut().echo(Duration::from_secs(30))?.is_some() {}
            return Ok(());
        }
        // the bus sends back the tile it got; raw Zenoh bytes of the same size
        let mut raw = Outgoing::Raw(Vec::new());
        while let Some((n, got)) = link.recv(Duration::from_secs(30)) {
            match got {
                Some(mut tile) => link.send(&mut tile, 0)?,
                None => {
                    if !matches!(&raw, Outgoing::Raw(b) if b.len() == n) {
                        raw = Outgoing::Raw(vec![0u8; n]);
                    }
                    link.send(&mut raw, 0)?;
                }
            }
        }
        return Ok(());
    }
    let exe = std::env::current_exe()?;
    if args.sizes.is_empty() || args.sizes.iter().any(|&n| n == 0 || n > 3 << 20) {
        bail!("--sizes must be between 1 byte and 3 MiB each");
    }
    println!("{:<12}{:>10}{:>14}{:>14}{:>18}", "transport", "bytes", "rtt p50 µs", "rtt p99 µs", "throughput MiB/s");
    let mut records = Vec::new();
    for t in args.transports.split(',').map(str::trim) {
        let fleet = format!("tb{}{}", std::process::id(), t.replace('-', ""));
        let endpoint = if t == "iceoryx2" || t == "shm-raw" {
            String::new()
        } else {
            format!("tcp/127.0.0.1:{}", p2x_protocol::bus::zenoh::free_loopback_port()?)
        };
        let max_bytes = args.sizes.iter().copied().max().unwrap_or(8).max(8);
        let link = Link::open(t, &fleet, &endpoint, true, max_bytes)?;
        let mut child = Command::new(&exe)
            .args(["bench-transport", "--echo", t, "--fleet", &fleet, "--endpoint", &endpoint])
            .stdout(Stdio::null())
            .spawn()
            .context("starting the echo process")?;
        // handshake: small pings until one comes back
        let t0 = Instant::now();
        let mut ping = link.outgoing(8);
        loop {
            link.send(&mut ping, 0)?;
            if link.recv(Duration::from_millis(200)).is_some() {
                break;
            }
            if t0.elapsed() > WAIT {
                let _ = child.kill();
                bail!("{t}: the echo process never answered");
            }
        }
        while link.recv(Duration::from_millis(300)).is_some() {}
        for &size in &args.sizes {
            let r = measure(&link, t, size, args.round_trips, burst_messages(size, args.burst, args.burst_mib))?;
            println!("{:<12}{:>10}{:>14.1}{:>14.1}{:>18.1}", t, size, r.rtt_p50_us, r.rtt_p99_us, r.mib_per_s);
            records.push(r);
        }
        drop(link);
        let _ = child.kill();
        let _ = child.wait();
    }
    print_ratios(&records);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&records)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!(
        "(round trip = one message there and back between two processes; throughput counts both directions of \
         a burst of echoed messages: {} or more, at least {} MiB)",
        args.burst, args.burst_mib
    );
    Ok(())
}

/// Each transport's round trips as ratios to `shm-raw`'s at the same size,
/// where both ran: what the transport costs above the machine's floor.
fn print_ratios(records: &[TransportRecord]) {
    for r in records.iter().filter(|r| r.transport != "shm-raw") {
        let Some(floor) = records.iter().find(|f| f.transport == "shm-raw" && f.size_bytes == r.size_bytes) else {
            continue;
        };
        println!(
            "{} ÷ shm-raw at {} B: rtt p50 {:.2} ×, p99 {:.2} ×",
            r.transport,
            r.size_bytes,
            r.rtt_p50_us / floor.rtt_p50_us,
            r.rtt_p99_us / floor.rtt_p99_us
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_carries_at_least_its_mebibytes() {
        assert_eq!(burst_messages(1 << 20, 200, 16), 200, "200 MiB already");
        assert_eq!(burst_messages(64 << 10, 200, 16), 256);
        assert_eq!(burst_messages(64, 200, 16), 262_144);
        assert_eq!(burst_messages(100, 10, 1), 10_486, "rounded up");
        assert_eq!(burst_messages(64, 200, 0), 200, "no minimum");
    }
}
