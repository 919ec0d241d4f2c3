//! `p2x loadtest`: N simulated agents (threads sharing one bus session in
//! this process) against one coordinator daemon (a child process, so its
//! CPU time and peak memory can be read from /proc). Reports update and goal
//! rates, planning-cycle and decision latency, goal latency, lost and
//! out-of-order updates from sequence numbers, daemon CPU and memory.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_agent::{run_agent, AgentConfig};
use rustix::thread::CpuSet;
use serde::Serialize;

use crate::explore_cmd::percentile;
use crate::shell_args::{TransportArgs, WorldArgs};

/// How long the daemon gets after the agents end to merge what they sent.
const DRAIN: Duration = Duration::from_secs(2);

/// Arguments of `p2x loadtest`.
#[derive(Debug, clap::Args)]
pub struct LoadtestArgs {
    /// Simulated agents.
    #[arg(long, default_value_t = 50)]
    pub agents: usize,
    /// Duration (s).
    #[arg(long, value_parser = crate::bounds::positive_seconds, default_value_t = 60.0)]
    pub duration: f64,
    /// Map and pose publications per agent per second.
    #[arg(long, value_parser = crate::bounds::rate_hz, default_value_t = 2.0)]
    pub rate_hz: f64,
    /// Agent speed (moves per second; 5 = 1 m/s at 0.2 m).
    #[arg(long, value_parser = crate::bounds::rate_or_zero_hz, default_value_t = 5.0)]
    pub step_hz: f64,
    /// Coordinator strategy.
    #[arg(long, default_value = "nearest")]
    pub strategy: String,
    /// iceoryx2 or zenoh.
    #[arg(long, default_value = "zenoh")]
    pub transport: String,
    /// World (default: the generated large office, 200 m × 150 m).
    #[command(flatten)]
    pub world: WorldArgs,
    /// Write the measurements as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// One more robot, registered with its own session, floods its own
    /// keys (full tiles as fast as the link takes them, malformed frames,
    /// poses at 10 kHz): the others' latencies show what it costs them (zenoh only).
    #[arg(long)]
    pub flood: bool,
    /// The daemon's `--robot-budget` (messages and MB a second per robot; `0,0` = none).
    #[arg(long, default_value = "2000,16")]
    pub robot_budget: String,
    /// The simulated agents' CPU priority (their threads' nice value,
    /// 0–19): the agents stand in for robots that compute on their own
    /// hardware, and at the default 10 they yield the shared cores to the
    /// daemon under test instead of starving it (0: equal shares).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(i32).range(0..=19))]
    pub agent_nice: i32,
    /// How the agents' threads yield the CPU to the daemon: `idle` (the
    /// default; Linux `SCHED_IDLE`: they run only on time the daemon and
    /// the transports leave, however many there are) or `nice` (at
    /// `--agent-nice` only: a thousand runnable threads at nice 10 together
    /// still outweigh the daemon's ~100 to 1). `idle` yields to every other
    /// process too: on a machine busy with other work, use `nice`.
    #[arg(long, default_value = "idle", value_parser = ["idle", "nice"])]
    pub agent_sched: String,
    /// Run the daemon on these CPUs alone (e.g. `0`; Linux), and the
    /// agents with their transport on the others, as a coordinator host
    /// apart from its robots; by default every process shares every CPU.
    #[arg(long, value_delimiter = ',')]
    pub daemon_cpus: Vec<usize>,
    /// Also keep the daemon's own summary (`p2x daemon --summary-json`:
    /// every cycle, pass, decision and goal latency) here.
    #[arg(long)]
    pub daemon_summary: Option<PathBuf>,
    /// Write an HTML report into this folder (`DIR/index.html`: this run's
    /// latency distributions, and p50 / p99 against agents over every run
    /// reported into the folder, kept in `DIR/loadtest-runs.json`).
    #[arg(long)]
    pub report: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct LoadReport {
    agents: usize,
    /// The agents' threads' nice value (`--agent-nice`).
    agent_nice: i32,
    /// How the agents' threads yield to the daemon (`--agent-sched`).
    agent_sched: String,
    /// The CPUs the daemon ran on alone (`--daemon-cpus`; empty: shared).
    daemon_cpus: Vec<usize>,
    duration_s: f64,
    transport: String,
    rate_hz: f64,
    tiles_sent: u64,
    tiles_merged: u64,
    tile_updates_per_s: f64,
    goals: u64,
    goals_per_s: f64,
    lost_updates: u64,
    out_of_order_updates: u64,
    dropped_messages: u64,
    cycle_p50_ms: f64,
    cycle_p99_ms: f64,
    /// Each timer-cycle stage: p50 and p99 (ms).
    stages: BTreeMap<String, Spread>,
    passes: usize,
    pass_p50_ms: f64,
    pass_p99_ms: f64,
    decision_p50_ms: f64,
    decision_p99_ms: f64,
    goal_latency_p50_ms: f64,
    goal_latency_p99_ms: f64,
    daemon_cpu_s: f64,
    daemon_cpu_share: f64,
    daemon_peak_rss_mib: f64,
    /// Messages the flooding robot sent (`--flood`), and how many the
    /// daemon dropped unread as over its budget.
    flood_messages: u64,
    over_budget_drops: u64,
}

/// The median and 99th percentile of a series (ms).
#[derive(Debug, Serialize)]
struct Spread {
    p50_ms: f64,
    p99_ms: f64,
}

/// (CPU seconds, peak RSS MiB) of a process, from /proc.
fn proc_usage(pid: u32) -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let hwm_kib: f64 = status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some((ticks / 100.0, hwm_kib / 1024.0))
}

/// Give the calling thread the nice value `nice` (Linux: a thread's own
/// priority), and with `idle` the `SCHED_IDLE` policy as well; a failure is
/// logged once and the agent runs as it is.
fn lower_priority(nice: i32, idle: bool) {
    static WARNED: AtomicBool = AtomicBool::new(false);
    let warn = |what: String| {
        if !WARNED.swap(true, Ordering::Relaxed) {
            tracing::warn!("could not lower the agents' priority ({what})");
        }
    };
    if nice != 0 {
        if let Err(e) = rustix::process::setpriority_process(Some(rustix::thread::gettid()), nice) {
            warn(format!("nice {nice}: {e}"));
        }
    }
    if idle {
        if let Err(e) = sched_idle() {
            warn(format!("SCHED_IDLE: {e}"));
        }
    }
}

/// Put the calling thread under `SCHED_IDLE` (Linux: a thread may always
/// lower its own policy).
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn sched_idle() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid sched_param for the call; pid 0 is the
    // calling thread, and the call reads nothing else
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// No `SCHED_IDLE` off Linux: the nice value alone.
#[cfg(not(target_os = "linux"))]
fn sched_idle() -> std::io::Result<()> {
    Err(std::io::Error::new(std::io::ErrorKind::Unsupported, "SCHED_IDLE is Linux only"))
}

/// The CPUs `cpus` as a set, and the other CPUs of this machine's `cores`
/// as another; an error when a CPU is not there or none is left over.
fn split_cpus(cpus: &[usize], cores: usize) -> Result<(CpuSet, CpuSet)> {
    let (mut mine, mut rest) = (CpuSet::new(), CpuSet::new());
    for &c in cpus {
        if c >= cores || c >= CpuSet::MAX_CPU {
            bail!("--daemon-cpus: CPU {c} is not one of this machine's {cores} (0–{})", cores.saturating_sub(1));
        }
        mine.set(c);
    }
    for c in (0..cores.min(CpuSet::MAX_CPU)).filter(|c| !cpus.contains(c)) {
        rest.set(c);
    }
    if rest.count() == 0 {
        bail!("--daemon-cpus leaves no CPU for the agents (this machine has {cores})");
    }
    Ok((mine, rest))
}

/// Pin every thread of process `pid` to `cpus` (threads it starts later
/// inherit it from the thread that starts them).
fn pin_process(pid: u32, cpus: &CpuSet) -> Result<()> {
    let tasks =
        std::fs::read_dir(format!("/proc/{pid}/task")).with_context(|| format!("listing process {pid}'s threads"))?;
    for task in tasks {
        let tid = task?.file_name().to_string_lossy().parse::<i32>().context("a thread id")?;
        let Some(tid) = rustix::thread::Pid::from_raw(tid) else { continue };
        match rustix::thread::sched_setaffinity(Some(tid), cpus) {
            // a thread that ended since the listing needs no pinning
            Ok(()) | Err(rustix::io::Errno::SRCH) => {}
            Err(e) => {
                return Err(e).with_context(|| format!("pinning thread {} of process {pid}", tid.as_raw_nonzero()))
            }
        }
    }
    Ok(())
}

/// Run the load test.
pub fn run(args: &LoadtestArgs) -> Result<()> {
    crate::shell_args::init_logging();
    if args.agents == 0 {
        bail!("--agents must be at least 1");
    }
    if args.flood && args.transport != "zenoh" {
        bail!("--flood needs --transport zenoh (the flooding robot has a network session of its own)");
    }
    if let Some(dir) = &args.report {
        crate::report::prepare_dir(dir)?;
    }
    let mut world_args = args.world.clone();
    if world_args.world.is_none() && world_args.building == "office" {
        world_args.building = "large-office".into();
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cpus = if args.daemon_cpus.is_empty() { None } else { Some(split_cpus(&args.daemon_cpus, cores)?) };
    let world = world_args.load()?;
    let fleet = format!("load{}", std::process::id());
    let port = p2x_protocol::bus::zenoh::free_loopback_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let transport = TransportArgs {
        transport: args.transport.clone(),
        fleet: fleet.clone(),
        zenoh_listen: String::new(),
        zenoh_connect: if args.transport == "zenoh" { endpoint.clone() } else { String::new() },
        zenoh_config: None,
    };
    let summary = std::env::temp_dir().join(format!("{fleet}.json"));
    let exe = std::env::current_exe()?;
    let mut daemon_cmd = Command::new(exe);
    daemon_cmd.arg("daemon").args(transport.child_args(""));
    if args.transport == "zenoh" {
        daemon_cmd.args(["--zenoh-listen", &endpoint]);
    }
    daemon_cmd
        .args(["--strategy", &args.strategy, "--keep-running", "--progress-every", "0"])
        // stopped by SIGTERM once the agents are done (this is a safety net)
        .args(["--max-runtime", &(args.duration + 120.0).to_string()])
        .args(["--silence-timeout", "10", "--robot-budget", &args.robot_budget])
        .arg("--summary-json")
        .arg(&summary)
        .stdout(Stdio::null());
    let mut daemon = daemon_cmd.spawn().context("starting the daemon")?;
    let pid = daemon.id();
    std::thread::sleep(Duration::from_millis(300));
    if let Some((daemon_cpus, agent_cpus)) = &cpus {
        // before the agents and their transport start: their threads inherit it
        if let Err(e) = pin_process(pid, daemon_cpus).and_then(|()| pin_process(std::process::id(), agent_cpus)) {
            let _ = daemon.kill();
            return Err(e);
        }
    }
    let bus = transport.open()?;
    let shutdown = AtomicBool::new(false);
    let sent = AtomicU64::new(0);
    let starts: Vec<_> = (0..args.agents)
        .filter_map(|k| p2x_sim::bench::random_start(&world, p2x_core::rng::mix_seed(&[args.world.seed, k as u64])))
        .collect();
    let idle = args.agent_sched == "idle";
    eprintln!(
        "load test: {} agents ({}{}) at {} Hz on {} ({}x{} cells) over {} for {} s",
        args.agents,
        if idle { "SCHED_IDLE".to_string() } else { format!("nice {}", args.agent_nice) },
        if args.daemon_cpus.is_empty() {
            String::new()
        } else {
            format!(", the daemon alone on CPUs {:?}", args.daemon_cpus)
        },
        args.rate_hz,
        world.name,
        world.grid.width(),
        world.grid.height(),
        args.transport,
        args.duration
    );
    let t0 = Instant::now();
    let mut usage = (0.0, 0.0);
    let flood_counts = crate::flood::FloodCounts::default();
    let flooder = if args.flood {
        let mode = p2x_protocol::bus::zenoh::ZenohMode::Peer { listen: vec![], connect: vec![endpoint.clone()] };
        Some(p2x_protocol::bus::zenoh::ZenohBus::open(&fleet, &mode)?)
    } else {
        None
    };
    let frame = p2x_agent::tiles::frame_of(&world.grid);
    std::thread::scope(|s| {
        if let Some(bus) = &flooder {
            let (fleet, shutdown, counts) = (&fleet, &shutdown, &flood_counts);
            let id = args.agents as u32 + 1;
            s.spawn(move || crate::flood::flood(bus, fleet, id, frame, shutdown, counts));
        }
        for (k, &start) in starts.iter().enumerate() {
            let (bus, shutdown, sent, world) = (bus.as_ref(), &shutdown, &sent, &world);
            s.spawn(move || {
                lower_priority(args.agent_nice, idle);
                let config = AgentConfig {
                    id: k as u32 + 1,
                    name: format!("load-{}", k + 1),
                    step_hz: args.step_hz,
                    publish_hz: args.rate_hz,
                    solo_after_s: 1e9,
                    give_up_after_s: 0.0,
                    ..AgentConfig::default()
                };
                match run_agent(bus, &config, &world.grid, start, shutdown) {
                    Ok(r) => {
                        sent.fetch_add(r.tiles_sent, Ordering::Relaxed);
                    }
                    Err(e) => tracing::error!("agent {}: {e}", k + 1),
                }
            });
        }
        while t0.elapsed().as_secs_f64() < args.duration {
            std::thread::sleep(Duration::from_millis(500));
            if let Some(u) = proc_usage(pid) {
                usage = u;
            }
            eprint!("\r  {:>5.1} s / {} s", t0.elapsed().as_secs_f64(), args.duration);
        }
        shutdown.store(true, Ordering::Relaxed);
    });
    eprintln!();
    // the agents' last tiles and byes are on their way: let the daemon
    // merge them, then stop it (SIGTERM: it drains its inbox and writes
    // its summary)
    std::thread::sleep(DRAIN);
    if let Some(pid) = rustix::process::Pid::from_raw(pid as i32) {
        let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
    }
    let status = daemon.wait()?;
    if !status.success() {
        bail!("the daemon failed ({status})");
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary)?)?;
    if let Some(path) = &args.daemon_summary {
        std::fs::copy(&summary, path).with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_file(&summary);
    let list =
        |k: &str| -> Vec<f64> { s[k].as_array().map_or(vec![], |a| a.iter().filter_map(|x| x.as_f64()).collect()) };
    let (cycles, decisions, latency) = (list("cycle_ms"), list("decision_ms"), list("goal_latency_ms"));
    let passes = list("pass_ms");
    let goals: u64 = s["robots"].as_array().into_iter().flatten().filter_map(|r| r["goals"].as_u64()).sum();
    let wall = s["wall_s"].as_f64().unwrap_or(args.duration);
    let tiles = s["tiles"].as_u64().unwrap_or(0);
    let honest_lost: u64 = s["robots"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| r["name"] != "flood")
        .filter_map(|r| r["lost_tiles"].as_u64())
        .sum();
    let report = LoadReport {
        agents: args.agents,
        agent_nice: args.agent_nice,
        agent_sched: args.agent_sched.clone(),
        daemon_cpus: args.daemon_cpus.clone(),
        duration_s: args.duration,
        transport: args.transport.clone(),
        rate_hz: args.rate_hz,
        tiles_sent: sent.load(Ordering::Relaxed),
        tiles_merged: tiles,
        tile_updates_per_s: tiles as f64 / wall,
        goals,
        goals_per_s: goals as f64 / wall,
        // the honest robots' gaps in sequence numbers, plus anything sent that
        // never arrived (which the flood's merged tiles would hide: gaps only)
        lost_updates: honest_lost + if args.flood { 0 } else { sent.load(Ordering::Relaxed).saturating_sub(tiles) },
        out_of_order_updates: s["out_of_order_tiles"].as_u64().unwrap_or(0),
        dropped_messages: s["dropped_messages"].as_u64().unwrap_or(0),
        cycle_p50_ms: percentile(&cycles, 0.5),
        cycle_p99_ms: percentile(&cycles, 0.99),
        stages: s["stage_ms"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(stage, v)| {
                let v: Vec<f64> = v.as_array().into_iter().flatten().filter_map(|x| x.as_f64()).collect();
                (stage.clone(), Spread { p50_ms: percentile(&v, 0.5), p99_ms: percentile(&v, 0.99) })
            })
            .collect(),
        passes: passes.len(),
        pass_p50_ms: percentile(&passes, 0.5),
        pass_p99_ms: percentile(&passes, 0.99),
        decision_p50_ms: percentile(&decisions, 0.5),
        decision_p99_ms: percentile(&decisions, 0.99),
        goal_latency_p50_ms: percentile(&latency, 0.5),
        goal_latency_p99_ms: percentile(&latency, 0.99),
        daemon_cpu_s: usage.0,
        daemon_cpu_share: usage.0 / wall,
        daemon_peak_rss_mib: usage.1,
        flood_messages: flood_counts.messages.load(Ordering::Relaxed),
        over_budget_drops: s["drops"]["over_budget"].as_u64().unwrap_or(0),
    };
    println!("{}", serde_json::to_string_pretty(&report)?);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
    }
    if let Some(dir) = &args.report {
        let point = crate::report::perf::LoadPoint {
            agents: report.agents,
            transport: report.transport.clone(),
            goal_latency_p50_ms: report.goal_latency_p50_ms,
            goal_latency_p99_ms: report.goal_latency_p99_ms,
            cycle_p50_ms: report.cycle_p50_ms,
            cycle_p99_ms: report.cycle_p99_ms,
            daemon_peak_rss_mib: report.daemon_peak_rss_mib,
        };
        let command = std::env::args().collect::<Vec<_>>().join(" ");
        let samples = [("goal latency", &latency[..]), ("planning cycle", &cycles[..]), ("decision", &decisions[..])];
        let path = crate::report::perf::write_load(dir, &command, point, &samples)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_daemon_s_cpus_and_the_agents_are_apart_and_a_bad_split_is_refused() {
        let (daemon, agents) = split_cpus(&[0], 2).unwrap();
        assert!(daemon.is_set(0) && !daemon.is_set(1) && daemon.count() == 1);
        assert!(agents.is_set(1) && !agents.is_set(0) && agents.count() == 1);
        let all = split_cpus(&[0, 1], 2).unwrap_err().to_string();
        assert!(all.contains("no CPU for the agents"), "{all}");
        let absent = split_cpus(&[5], 2).unwrap_err().to_string();
        assert!(absent.contains("CPU 5 is not one of"), "{absent}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn an_idle_agent_thread_runs_under_sched_idle_and_a_nice_one_does_not() {
        let policy = |idle: bool| {
            std::thread::spawn(move || {
                lower_priority(0, idle);
                // SAFETY: reads the calling thread's policy, nothing else
                #[allow(unsafe_code)]
                unsafe {
                    libc::sched_getscheduler(0)
                }
            })
            .join()
            .unwrap()
        };
        assert_eq!(policy(true), libc::SCHED_IDLE);
        assert_eq!(policy(false), libc::SCHED_OTHER);
    }
}
