//! `p2x chaos`: a seeded fault-injection run of a whole mission over Zenoh.
//! The daemon and N agents run as processes; at seeded times the daemon and
//! every agent are killed (-9) and restarted, one agent is paused past the
//! silence timeout and resumed, and a hostile peer sends garbage, oversize
//! payloads, hostile `Hello` frames and messages whose header names another
//! robot than their key, on every key. With `--secure` the fleet runs with
//! mutual TLS and access control, and the hostile peer also tries every
//! spoof: with no certificate, and with another robot's certificate (tiles,
//! `Bye`, `Hello` and `Refused` as another robot). With `--duration` it is
//! a soak: missions back to back, each a fresh fleet with faults of its own,
//! and the daemon's memory sampled throughout.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_protocol::bus::zenoh::{free_loopback_port, ZenohMode};
use p2x_protocol::fuzz::FuzzRng;
use rustix::process::{kill_process, Pid, Signal};
use serde::Serialize;

mod hostile;

use crate::certs_cmd::write_fleet;
use crate::shell_args::WorldArgs;
use hostile::{hostile_peer, Hostile};

/// Arguments of `p2x chaos`.
#[derive(Debug, clap::Args)]
pub struct ChaosArgs {
    /// Robots (agent processes).
    #[arg(long, default_value_t = 3)]
    pub robots: u32,
    /// Seed of the fault schedule and of the hostile peer.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run missions back to back for this long (s), each a fresh fleet with
    /// faults of its own (seeds S, S+1, …), and report them all (a soak).
    /// Without it, one mission.
    #[arg(long, value_parser = crate::bounds::positive_seconds)]
    pub duration: Option<f64>,
    /// Mutual TLS and access control (certificates from `p2x certs`), and every spoof tried.
    #[arg(long)]
    pub secure: bool,
    /// Robot speed (moves per second): slow enough for the faults to land mid-mission.
    #[arg(long, value_parser = crate::bounds::rate_hz, default_value_t = 40.0)]
    pub step_hz: f64,
    /// Write the report as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// One more robot (with `--secure`, its own valid certificate) floods
    /// its own keys the whole mission: full tiles as fast as the link
    /// takes them, malformed frames, poses at 10 kHz.
    #[arg(long)]
    pub flood: bool,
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

/// Longest one mission may run (s).
const MISSION_CAP_S: f64 = 240.0;

/// The chaos run's report: the whole run, summed over its missions (a
/// coverage is the lowest), then each mission.
#[derive(Debug, Serialize)]
pub struct ChaosReport {
    /// `Complete` when every mission finished with coverage ≥ 99 %, nothing lost, no crash and no spoof accepted.
    pub outcome: String,
    /// Share of the reachable free area in the final daemon's merged map (the lowest of the missions).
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
    /// Each mission, in order.
    pub missions: Vec<MissionReport>,
    /// The daemon's resident memory (MiB) at the end of the first mission and of the last.
    pub daemon_rss_first_mib: f64,
    /// See `daemon_rss_first_mib`.
    pub daemon_rss_last_mib: f64,
    /// The daemon's resident memory sampled every 5 s: `[t_s, MiB]`.
    pub daemon_rss_curve_mib: Vec<[f64; 2]>,
}

/// One mission of a chaos run.
#[derive(Debug, Clone, Serialize)]
pub struct MissionReport {
    /// Seed of its faults and of its hostile peer.
    pub seed: u64,
    /// `Complete`, `Degraded` (finished, a check failed) or `Incomplete`.
    pub outcome: String,
    /// Share of the reachable free area covered.
    pub coverage: f64,
    /// Tiles its final daemon never received.
    pub tiles_lost: u64,
    /// Processes that died without being killed.
    pub crashes: u64,
    /// Spoofs that got through.
    pub spoofs_accepted: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// The daemon's resident memory (MiB) last seen before the mission ended.
    pub daemon_end_rss_mib: f64,
    /// Goal latency of its final daemon (ms): median and 99th percentile.
    pub goal_latency_p50_ms: f64,
    /// See `goal_latency_p50_ms`.
    pub goal_latency_p99_ms: f64,
    /// Messages the flooding robot sent (`--flood`).
    pub flood_messages: u64,
}

/// Resident memory of process `pid` (MiB), from `/proc`.
fn rss_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib: f64 =
        status.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kib / 1024.0)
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

/// What one mission adds to the run's report.
struct Mission {
    report: MissionReport,
    faults: BTreeMap<String, u64>,
    drops: BTreeMap<String, u64>,
    spoof_attempts: u64,
    /// Where its logs are.
    dir: PathBuf,
}

/// The daemon's memory, sampled for the report.
struct RssSampler {
    t0: Instant,
    curve: Vec<[f64; 2]>,
    next_s: f64,
}

impl RssSampler {
    /// Sample `daemon` (every 5 s into the curve); the last value seen.
    fn sample(&mut self, daemon: &Proc, last: &mut f64) {
        let Some(mib) = daemon.child.as_ref().and_then(|c| rss_mib(c.id())) else { return };
        *last = mib;
        let t = self.t0.elapsed().as_secs_f64();
        if t >= self.next_s {
            self.curve.push([t, mib]);
            self.next_s = t + 5.0;
        }
    }
}

/// Run `p2x chaos`: one mission, or missions back to back for `--duration`.
pub fn run(args: &ChaosArgs) -> Result<()> {
    crate::shell_args::init_logging_at("error");
    if args.robots == 0 || args.robots > 32 {
        bail!("--robots must be between 1 and 32, got {}", args.robots);
    }
    let exe = std::env::current_exe().context("locating the p2x binary")?;
    let t0 = Instant::now();
    let mut rss = RssSampler { t0, curve: Vec::new(), next_s: 0.0 };
    let mut missions: Vec<Mission> = Vec::new();
    loop {
        let seed = args.seed + missions.len() as u64;
        let m = mission(args, seed, &exe, &mut rss)?;
        let r = &m.report;
        if args.duration.is_some() {
            eprintln!(
                "chaos: mission {} (seed {seed}) {} in {:.0} s: coverage {:.3}, {} lost, {} crashes, daemon {:.1} MiB",
                missions.len() + 1,
                r.outcome,
                r.wall_s,
                r.coverage,
                r.tiles_lost,
                r.crashes,
                r.daemon_end_rss_mib
            );
        }
        missions.push(m);
        let longest_s = missions.iter().map(|m| m.report.wall_s).fold(0.0, f64::max);
        match args.duration {
            Some(d) if t0.elapsed().as_secs_f64() + 1.5 * longest_s <= d => continue,
            _ => break,
        }
    }
    let mut faults: BTreeMap<String, u64> = BTreeMap::new();
    let mut drops: BTreeMap<String, u64> = BTreeMap::new();
    for m in &missions {
        for (into, from) in [(&mut faults, &m.faults), (&mut drops, &m.drops)] {
            for (k, v) in from {
                *into.entry(k.clone()).or_default() += v;
            }
        }
    }
    let reports: Vec<MissionReport> = missions.iter().map(|m| m.report.clone()).collect();
    let sum = |f: fn(&MissionReport) -> u64| reports.iter().map(f).fold(0u64, u64::saturating_add);
    let ok = reports.iter().all(|r| r.outcome == "Complete");
    let report = ChaosReport {
        outcome: if ok {
            "Complete".into()
        } else {
            reports.iter().find(|r| r.outcome != "Complete").map(|r| r.outcome.clone()).unwrap_or_default()
        },
        coverage: reports.iter().map(|r| r.coverage).fold(1.0, f64::min),
        tiles_lost: sum(|r| r.tiles_lost),
        crashes: sum(|r| r.crashes),
        faults_injected: faults,
        drops,
        spoof_attempts: missions.iter().map(|m| m.spoof_attempts).sum(),
        spoofs_accepted: sum(|r| r.spoofs_accepted),
        seed: args.seed,
        robots: args.robots,
        secure: args.secure,
        wall_s: t0.elapsed().as_secs_f64(),
        daemon_rss_first_mib: reports.first().map_or(0.0, |r| r.daemon_end_rss_mib),
        daemon_rss_last_mib: reports.last().map_or(0.0, |r| r.daemon_end_rss_mib),
        daemon_rss_curve_mib: rss.curve,
        missions: reports,
    };
    let text = serde_json::to_string_pretty(&report)?;
    println!("{text}");
    if let Some(path) = &args.json {
        std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?;
    }
    if !ok {
        let dirs: Vec<String> =
            missions.iter().filter(|m| m.report.outcome != "Complete").map(|m| m.dir.display().to_string()).collect();
        bail!(
            "chaos run {}: coverage {:.3}, {} tiles lost, {} crashes, {} spoofs accepted (logs in {})",
            report.outcome,
            report.coverage,
            report.tiles_lost,
            report.crashes,
            report.spoofs_accepted,
            dirs.join(", ")
        );
    }
    Ok(())
}

/// One mission: a fresh fleet (certificates, daemon, agents, hostile peer) and its faults.
fn mission(args: &ChaosArgs, seed: u64, exe: &Path, rss: &mut RssSampler) -> Result<Mission> {
    let world_args = args.world_args();
    let world = world_args.load()?;
    let start = p2x_sim::bench::random_start(&world, world_args.seed).context("the world has no free cell")?;
    let starts = p2x_sim::fleet::spread_starts(&world.grid, start, args.robots as usize);
    let fleet = format!("chaos{}s{seed}", std::process::id());
    let dir = std::env::temp_dir().join(&fleet);
    std::fs::create_dir_all(&dir)?;
    let port = free_loopback_port()?;
    let scheme = if args.secure { "tls" } else { "tcp" };
    let endpoint = format!("{scheme}/127.0.0.1:{port}");
    let files = if args.secure {
        let hosts = ["localhost".to_string(), "127.0.0.1".to_string()];
        Some(write_fleet(&fleet, args.robots + u32::from(args.flood), &dir.join("certs"), &hosts, &endpoint)?)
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
    daemon_args.extend([silence_s.to_string(), "--max-runtime".into(), MISSION_CAP_S.to_string()]);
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
    daemon.start(exe)?;
    for a in &mut agents {
        a.start(exe)?;
    }
    let mut rng = FuzzRng::new(seed);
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
    let mut daemon_rss = 0.0;
    let flood_counts = crate::flood::FloodCounts::default();
    let frame = p2x_agent::tiles::frame_of(&world.grid);
    std::thread::scope(|s| -> Result<()> {
        let (fleet, endpoint, files, hostile, stop) = (&fleet, &endpoint, files.as_ref(), &hostile, &stop);
        s.spawn(move || hostile_peer(fleet, endpoint, peer_mode, files, args.robots, seed, stop, hostile));
        if args.flood {
            let id = args.robots + 1;
            let mode = match files {
                Some(f) => ZenohMode::ConfigFile(f.robot_config(id)),
                None => ZenohMode::Peer { listen: vec![], connect: vec![endpoint.clone()] },
            };
            let counts = &flood_counts;
            s.spawn(move || match p2x_protocol::bus::zenoh::ZenohBus::open(fleet, &mode) {
                Ok(bus) => crate::flood::flood(&bus, fleet, id, frame, stop, counts),
                Err(e) => eprintln!("chaos: the flooding robot could not open its session: {e}"),
            });
        }
        let deadline = Duration::from_secs_f64(MISSION_CAP_S + 30.0);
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
                        daemon.start(exe)?;
                        daemon_down = false;
                        "daemon_restart"
                    }
                    Fault::KillAgent(k) => {
                        agents[k].kill();
                        "agent_kill9"
                    }
                    Fault::RestartAgent(k) => {
                        agents[k].start(exe)?;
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
                rss.sample(&daemon, &mut daemon_rss);
                match daemon.exited() {
                    Some(true) => {
                        finished = true;
                        break;
                    }
                    Some(false) => {
                        crashes += 1;
                        tracing::error!("the daemon died without being killed; restarting it");
                        daemon.start(exe)?;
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
    let latency: Vec<f64> =
        s["goal_latency_ms"].as_array().into_iter().flatten().filter_map(serde_json::Value::as_f64).collect();
    let ok = finished && coverage >= 0.99 && tiles_lost == 0 && crashes == 0 && spoofs_accepted == 0;
    let outcome = if ok {
        "Complete"
    } else if finished {
        "Degraded"
    } else {
        "Incomplete"
    };
    Ok(Mission {
        report: MissionReport {
            seed,
            outcome: outcome.into(),
            coverage,
            tiles_lost,
            crashes,
            spoofs_accepted,
            wall_s: t0.elapsed().as_secs_f64(),
            daemon_end_rss_mib: daemon_rss,
            goal_latency_p50_ms: crate::explore_cmd::percentile(&latency, 0.5),
            goal_latency_p99_ms: crate::explore_cmd::percentile(&latency, 0.99),
            flood_messages: flood_counts.messages.load(std::sync::atomic::Ordering::Relaxed),
        },
        faults,
        drops: serde_json::from_value(s["drops"].clone()).unwrap_or_default(),
        spoof_attempts: hostile.spoofs.lock().map_or(0, |n| *n),
        dir,
    })
}
