//! `p2x chaos`: a seeded fault-injection run of a whole mission over Zenoh.
//! The daemon and N agents run as processes; at seeded times the daemon and
//! every agent are killed (-9) and restarted, one agent is paused past the
//! silence timeout and resumed, and a hostile peer sends garbage, oversize
//! payloads, hostile `Hello` frames and messages whose header names another
//! robot than their key, on every key. With `--secure` the fleet runs with
//! mutual TLS and access control, and the hostile peer also tries every
//! spoof: with no certificate, and with another robot's certificate (tiles,
//! `Bye`, `Hello` and `Refused` as another robot).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_protocol::bus::zenoh::{free_loopback_port, ZenohBus, ZenohMode};
use p2x_protocol::bus::Bus;
use p2x_protocol::codec::encode;
use p2x_protocol::fuzz::{self, FuzzRng};
use p2x_protocol::keys::{robot_key, DOWNLINK_KINDS, UPLINK_KINDS};
use p2x_protocol::msg::*;
use rustix::process::{kill_process, Pid, Signal};
use serde::Serialize;

use crate::certs_cmd::{write_fleet, FleetFiles};
use crate::shell_args::WorldArgs;

/// Arguments of `p2x chaos`.
#[derive(Debug, clap::Args)]
pub struct ChaosArgs {
    /// Robots (agent processes).
    #[arg(long, default_value_t = 3)]
    pub robots: u32,
    /// Seed of the fault schedule and of the hostile peer.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Give the mission at most this long (s).
    #[arg(long, value_parser = crate::bounds::positive_seconds, default_value_t = 240.0)]
    pub duration: f64,
    /// Mutual TLS and access control (certificates from `p2x certs`), and every spoof tried.
    #[arg(long)]
    pub secure: bool,
    /// Robot speed (moves per second): slow enough for the faults to land mid-mission.
    #[arg(long, value_parser = crate::bounds::rate_hz, default_value_t = 40.0)]
    pub step_hz: f64,
    /// Write the report as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Explore this world file instead of a generated building.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Generated building preset: small-office, office, large-office, campus.
    #[arg(long, default_value = "office")]
    pub building: String,
    /// Seed of the building, its clutter and the start.
    #[arg(long, default_value_t = 7)]
    pub world_seed: u64,
}

impl ChaosArgs {
    fn world_args(&self) -> WorldArgs {
        WorldArgs { world: self.world.clone(), building: self.building.clone(), seed: self.world_seed, resolution: 0.2 }
    }
}

/// The chaos run's report.
#[derive(Debug, Serialize)]
pub struct ChaosReport {
    /// `Complete` when the mission finished with coverage ≥ 99 %, nothing lost, no crash and no spoof accepted.
    pub outcome: String,
    /// Share of the reachable free area in the final daemon's merged map.
    pub coverage: f64,
    /// Tiles the final daemon never received.
    pub tiles_lost: u64,
    /// Processes that died without being killed.
    pub crashes: u64,
    /// Faults injected, per kind.
    pub faults_injected: BTreeMap<String, u64>,
    /// Messages the final daemon dropped, per cause.
    pub drops: BTreeMap<String, u64>,
    /// Spoofs tried (secure mode) and how many the coordinator accepted (must be 0).
    pub spoof_attempts: u64,
    /// Spoofs that got through: robots named by a forged hello, forged byes.
    pub spoofs_accepted: u64,
    /// Seed, robots, mode.
    pub seed: u64,
    /// Robots.
    pub robots: u32,
    /// Mutual TLS and access control.
    pub secure: bool,
    /// Wall time (s).
    pub wall_s: f64,
}

/// A child process and how to start it again.
struct Proc {
    name: String,
    args: Vec<String>,
    child: Option<Child>,
    log: PathBuf,
    /// How the last run ended (exit code or signal), for the crash report.
    last_exit: Option<std::process::ExitStatus>,
}

impl Proc {
    fn start(&mut self, exe: &Path) -> Result<()> {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(&self.log)?;
        let child = Command::new(exe)
            .args(&self.args)
            .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting {}", self.name))?;
        self.child = Some(child);
        Ok(())
    }
    fn signal(&self, sig: Signal) {
        if let Some(pid) = self.child.as_ref().and_then(|c| Pid::from_raw(c.id() as i32)) {
            let _ = kill_process(pid, sig);
        }
    }
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
    /// `Some(success)` once it has exited.
    fn exited(&mut self) -> Option<bool> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        self.last_exit = Some(status);
        Some(status.success())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

#[derive(Debug, Clone, Copy)]
enum Fault {
    KillDaemon,
    RestartDaemon,
    KillAgent(usize),
    RestartAgent(usize),
    Pause(usize),
    Resume(usize),
}

fn schedule(rng: &mut FuzzRng, robots: usize, silence_s: f64) -> Vec<(f64, Fault)> {
    let at = |rng: &mut FuzzRng, lo: f64, hi: f64| lo + (hi - lo) * rng.below(1000) as f64 / 1000.0;
    let mut s = Vec::new();
    let t = at(rng, 8.0, 16.0);
    s.push((t, Fault::KillDaemon));
    s.push((t + at(rng, 0.3, 1.5), Fault::RestartDaemon));
    for k in 0..robots {
        let t = at(rng, 4.0, 24.0);
        s.push((t, Fault::KillAgent(k)));
        s.push((t + at(rng, 0.2, 1.0), Fault::RestartAgent(k)));
    }
    let k = rng.below(robots as u64) as usize;
    let t = at(rng, 3.0, 20.0);
    s.push((t, Fault::Pause(k)));
    s.push((t + silence_s + 1.5, Fault::Resume(k)));
    s.sort_by(|a, b| a.0.total_cmp(&b.0));
    s
}

/// Counts shared with the hostile peer's thread.
#[derive(Default)]
struct Hostile {
    sent: Mutex<BTreeMap<String, u64>>,
    spoofs: Mutex<u64>,
}

impl Hostile {
    fn count(&self, kind: &str) {
        if let Ok(mut m) = self.sent.lock() {
            *m.entry(format!("hostile_{kind}")).or_default() += 1;
        }
    }
}

/// The hostile peer: what any peer on the network can send, and with
/// `secure` the spoofs a stolen robot certificate allows.
#[allow(clippy::too_many_arguments)]
fn hostile_peer(
    fleet: &str,
    endpoint: &str,
    mode: ZenohMode,
    secure: Option<&FleetFiles>,
    robots: u32,
    seed: u64,
    stop: &AtomicBool,
    out: &Hostile,
) {
    let mut rng = FuzzRng::new(seed ^ 0x5eed);
    let Ok(peer) = ZenohBus::open(fleet, &mode) else { return };
    let any_key = |rng: &mut FuzzRng| {
        let id = 1 + rng.below(u64::from(robots) + 1) as u32;
        let kinds: Vec<&str> = UPLINK_KINDS.iter().chain(DOWNLINK_KINDS.iter()).copied().collect();
        if rng.chance(10) {
            format!("p2x/{fleet}/coordinator/status")
        } else {
            robot_key(fleet, id, kinds[rng.below(kinds.len() as u64) as usize])
        }
    };
    let mut last_nocert = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20 + rng.below(80)));
        let key = any_key(&mut rng);
        match rng.below(10) {
            0..=3 => {
                let len = rng.below(200) as usize;
                let _ = peer.put_raw(&key, (0..len).map(|_| rng.next_u64() as u8).collect());
                out.count("garbage");
            }
            4 if rng.chance(20) => {
                let _ = peer.put_raw(&key, vec![0x50; 8 << 20]);
                out.count("oversize");
            }
            5 => {
                let id = 1 + rng.below(u64::from(robots)) as u32;
                let frame = match rng.below(3) {
                    0 => MapFrame { width: 0, height: 10, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 },
                    1 => MapFrame { width: 10, height: 10, resolution_m: f64::NAN, origin_x_m: 0.0, origin_y_m: 0.0 },
                    _ => MapFrame {
                        width: u32::MAX,
                        height: u32::MAX,
                        resolution_m: 0.2,
                        origin_x_m: 0.0,
                        origin_y_m: 0.0,
                    },
                };
                let hello = Hello { name: "chaos-spoof".into(), frame, at: WireCell { row: 0, col: 0 } };
                if let Ok(b) = encode(&Envelope::new(id, Message::Hello(hello))) {
                    let _ = peer.put_raw(&robot_key(fleet, id, "hello"), b);
                }
                out.count("bad_hello");
            }
            6 | 7 => {
                // a message whose header names another robot than its key
                let key_id = 1 + rng.below(u64::from(robots)) as u32;
                let other = key_id % robots + 1;
                let e = fuzz::envelope(&mut rng, 1);
                let e = Envelope::new(other, e.message);
                if let Ok(b) = encode(&e) {
                    let _ = peer.put_raw(&robot_key(fleet, key_id, e.message.kind()), b);
                }
                out.count("header_not_key");
            }
            _ => {
                let Some(files) = secure else { continue };
                spoof(fleet, &peer, &mut rng, robots, out);
                if last_nocert.elapsed() > Duration::from_secs(2) {
                    last_nocert = Instant::now();
                    no_certificate(fleet, files, endpoint, out);
                }
            }
        }
    }
}

/// With robot 1's certificate (the peer's session), speak as another robot on its keys.
fn spoof(fleet: &str, peer: &ZenohBus, rng: &mut FuzzRng, robots: u32, out: &Hostile) {
    let victim = 2 + rng.below(u64::from(robots.max(2) - 1)) as u32;
    let wall = vec![WireState::Occupied; (TILE_CELLS * TILE_CELLS) as usize];
    let frame = MapFrame { width: 64, height: 64, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
    let (kind, message) = match rng.below(4) {
        0 => ("map", Message::MapTile(MapTile { seq: 1, tx: 0, ty: 0, packed: pack_cells(&wall).into() })),
        1 => ("bye", Message::Bye),
        2 => ("hello", Message::Hello(Hello { name: "chaos-spoof".into(), frame, at: WireCell { row: 1, col: 1 } })),
        _ => ("control", Message::Refused(Refused { reason: "chaos-spoof".into() })),
    };
    if let Ok(b) = encode(&Envelope::new(victim, message)) {
        let _ = peer.put_raw(&robot_key(fleet, victim, kind), b);
        out.count(&format!("spoof_{kind}"));
        if let Ok(mut n) = out.spoofs.lock() {
            *n += 1;
        }
    }
}

/// A session with the fleet's CA but no certificate of its own: it must not get in.
fn no_certificate(fleet: &str, files: &FleetFiles, endpoint: &str, out: &Hostile) {
    let ca = files.dir.join("ca.pem");
    let config = format!(
        "{{ mode: \"client\", connect: {{ endpoints: [\"{endpoint}\"], timeout_ms: 500, exit_on_failure: true }},\n\
         transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
        ca.display().to_string()
    );
    let path = files.dir.join("chaos-nocert.json5");
    if std::fs::write(&path, config).is_ok() {
        if let Ok(intruder) = ZenohBus::open(fleet, &ZenohMode::ConfigFile(path)) {
            let _ = intruder.send(p2x_protocol::bus::Route::Uplink(2), &Envelope::new(2, Message::Bye));
        }
        out.count("spoof_no_certificate");
        if let Ok(mut n) = out.spoofs.lock() {
            *n += 1;
        }
    }
}

/// Run the chaos mission.
pub fn run(args: &ChaosArgs) -> Result<()> {
    crate::shell_args::init_logging_at("error");
    if args.robots == 0 || args.robots > 32 {
        bail!("--robots must be between 1 and 32, got {}", args.robots);
    }
    let world_args = args.world_args();
    let world = world_args.load()?;
    let start = p2x_sim::bench::random_start(&world, world_args.seed).context("the world has no free cell")?;
    let starts = p2x_sim::fleet::spread_starts(&world.grid, start, args.robots as usize);
    let exe = std::env::current_exe().context("locating the p2x binary")?;
    let fleet = format!("chaos{}s{}", std::process::id(), args.seed);
    let dir = std::env::temp_dir().join(&fleet);
    std::fs::create_dir_all(&dir)?;
    let port = free_loopback_port()?;
    let scheme = if args.secure { "tls" } else { "tcp" };
    let endpoint = format!("{scheme}/127.0.0.1:{port}");
    let files = if args.secure {
        let hosts = ["localhost".to_string(), "127.0.0.1".to_string()];
        Some(write_fleet(&fleet, args.robots, &dir.join("certs"), &hosts, &endpoint)?)
    } else {
        None
    };
    let silence_s = 3.0;
    let summary = dir.join("summary.json");
    let mut daemon_args: Vec<String> = ["daemon", "--transport", "zenoh", "--fleet", &fleet].map(String::from).to_vec();
    match &files {
        Some(f) => daemon_args.extend(["--zenoh-config".into(), f.coordinator_config.display().to_string()]),
        None => daemon_args.extend(["--zenoh-listen".into(), endpoint.clone()]),
    }
    daemon_args.extend(world_args.to_args());
    daemon_args.extend(["--evaluate", "--progress-every", "0", "--silence-timeout"].map(String::from));
    daemon_args.extend([silence_s.to_string(), "--max-runtime".into(), args.duration.to_string()]);
    daemon_args.extend(["--summary-json".into(), summary.display().to_string()]);
    let mut daemon =
        Proc { name: "daemon".into(), args: daemon_args, child: None, last_exit: None, log: dir.join("daemon.log") };
    let mut agents: Vec<Proc> = (0..args.robots as usize)
        .map(|k| {
            let id = k as u32 + 1;
            let mut a: Vec<String> = ["agent", "--transport", "zenoh", "--fleet", &fleet].map(String::from).to_vec();
            match &files {
                Some(f) => a.extend(["--zenoh-config".into(), f.robot_config(id).display().to_string()]),
                None => a.extend(["--zenoh-connect".into(), endpoint.clone()]),
            }
            a.extend(world_args.to_args());
            let s = starts[k.min(starts.len().saturating_sub(1))];
            a.extend(["--id".into(), id.to_string(), "--start-cell".into(), format!("{},{}", s.row, s.col)]);
            a.extend(["--step-hz".into(), args.step_hz.to_string()]);
            Proc {
                name: format!("agent {id}"),
                args: a,
                child: None,
                last_exit: None,
                log: dir.join(format!("agent{id}.log")),
            }
        })
        .collect();
    let t0 = Instant::now();
    daemon.start(&exe)?;
    for a in &mut agents {
        a.start(&exe)?;
    }
    let mut rng = FuzzRng::new(args.seed);
    let mut plan = schedule(&mut rng, agents.len(), silence_s).into_iter().peekable();
    let mut faults: BTreeMap<String, u64> = BTreeMap::new();
    let mut crashes = 0u64;
    let stop = AtomicBool::new(false);
    let hostile = Arc::new(Hostile::default());
    let peer_mode = match &files {
        Some(f) => ZenohMode::ConfigFile(f.robot_config(1)),
        None => ZenohMode::Peer { listen: vec![], connect: vec![endpoint.clone()] },
    };
    let mut finished = false;
    std::thread::scope(|s| -> Result<()> {
        let (fleet, endpoint, files, hostile, stop) = (&fleet, &endpoint, files.as_ref(), &hostile, &stop);
        s.spawn(move || hostile_peer(fleet, endpoint, peer_mode, files, args.robots, args.seed, stop, hostile));
        let deadline = Duration::from_secs_f64(args.duration + 30.0);
        let mut daemon_down = false;
        while t0.elapsed() < deadline {
            let now_s = t0.elapsed().as_secs_f64();
            while let Some(&(_, fault)) = plan.peek().filter(|(t, _)| *t <= now_s) {
                plan.next();
                let name = match fault {
                    Fault::KillDaemon => {
                        daemon.kill();
                        daemon_down = true;
                        "daemon_kill9"
                    }
                    Fault::RestartDaemon => {
                        daemon.start(&exe)?;
                        daemon_down = false;
                        "daemon_restart"
                    }
                    Fault::KillAgent(k) => {
                        agents[k].kill();
                        "agent_kill9"
                    }
                    Fault::RestartAgent(k) => {
                        agents[k].start(&exe)?;
                        "agent_restart"
                    }
                    Fault::Pause(k) => {
                        agents[k].signal(Signal::STOP);
                        "agent_pause"
                    }
                    Fault::Resume(k) => {
                        agents[k].signal(Signal::CONT);
                        "agent_resume"
                    }
                };
                *faults.entry(name.into()).or_default() += 1;
            }
            if !daemon_down {
                match daemon.exited() {
                    Some(true) => {
                        finished = true;
                        break;
                    }
                    Some(false) => {
                        crashes += 1;
                        tracing::error!("the daemon died without being killed; restarting it");
                        daemon.start(&exe)?;
                    }
                    None => {}
                }
            }
            for a in &mut agents {
                if a.exited() == Some(false) {
                    crashes += 1;
                    let how = a.last_exit.map(|s| s.to_string()).unwrap_or_default();
                    eprintln!("chaos: {} died without being killed ({how}; log {})", a.name, a.log.display());
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        stop.store(true, Ordering::Relaxed);
        Ok(())
    })?;
    // the agents were told the end; what is still running after 15 s is stopped
    let grace = Instant::now() + Duration::from_secs(15);
    for a in &mut agents {
        a.signal(Signal::CONT);
        while a.child.is_some() && Instant::now() < grace {
            if a.exited() == Some(false) {
                crashes += 1;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        a.kill();
    }
    daemon.kill();
    let s: serde_json::Value = std::fs::read_to_string(&summary)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    if let Ok(sent) = hostile.sent.lock() {
        faults.extend(sent.iter().map(|(k, v)| (k.clone(), *v)));
    }
    let robots_named_by_spoofs =
        s["robots"].as_array().into_iter().flatten().filter(|r| r["name"] == "chaos-spoof").count() as u64;
    let byes = s["left_reasons"]["said bye"].as_u64().unwrap_or(0);
    let spoofs_accepted = robots_named_by_spoofs + byes.saturating_sub(u64::from(args.robots));
    let coverage = s["coverage"].as_f64().unwrap_or(0.0);
    let tiles_lost = s["lost_tiles"].as_u64().unwrap_or(u64::MAX);
    let ok = finished && coverage >= 0.99 && tiles_lost == 0 && crashes == 0 && spoofs_accepted == 0;
    let report = ChaosReport {
        outcome: if ok {
            "Complete"
        } else if finished {
            "Degraded"
        } else {
            "Incomplete"
        }
        .into(),
        coverage,
        tiles_lost,
        crashes,
        faults_injected: faults,
        drops: serde_json::from_value(s["drops"].clone()).unwrap_or_default(),
        spoof_attempts: hostile.spoofs.lock().map_or(0, |n| *n),
        spoofs_accepted,
        seed: args.seed,
        robots: args.robots,
        secure: args.secure,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let text = serde_json::to_string_pretty(&report)?;
    println!("{text}");
    if let Some(path) = &args.json {
        std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?;
    }
    if !ok {
        bail!("chaos run {}: coverage {:.3}, {tiles_lost} tiles lost, {crashes} crashes, {spoofs_accepted} spoofs accepted (logs in {})", report.outcome, coverage, dir.display());
    }
    Ok(())
}
