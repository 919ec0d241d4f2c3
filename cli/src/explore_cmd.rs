//! `p2x explore`: the main job. One host, a generated building (or a world
//! file), N simulated robots: the coordinator daemon and N agents run as
//! separate processes talking over iceoryx2 (or Zenoh on loopback); the
//! daemon prints progress, and the run ends with a summary and a PNG of the
//! final map, its rooms and every robot's path.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_sim::bench::random_start;
use p2x_sim::fleet::spread_starts;

use crate::shell_args::{parse_cell, parse_start, TransportArgs, WorldArgs};

/// Arguments of `p2x explore`.
#[derive(Debug, clap::Args)]
pub struct ExploreArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// Number of robots (agent processes).
    #[arg(long, default_value_t = 1)]
    pub robots: usize,
    /// iceoryx2 (shared memory, default on one host) or zenoh (loopback TCP).
    #[arg(long, default_value = "iceoryx2")]
    pub transport: String,
    #[command(flatten)]
    pub planning: crate::planning_args::PlanningArgs,
    /// Start of the first robot as ROW,COL in the world's own pixels (default:
    /// seeded random); the others start on the nearest free cells.
    #[arg(long, conflicts_with = "start_cell")]
    pub start: Option<String>,
    /// Start of the first robot as ROW,COL grid cell.
    #[arg(long)]
    pub start_cell: Option<String>,
    /// Robot speed in moves per second (0 = as fast as planning allows).
    #[arg(long, value_parser = crate::bounds::rate_or_zero_hz, default_value_t = 0.0)]
    pub step_hz: f64,
    /// Output picture.
    #[arg(long, default_value = "explore.png")]
    pub out: PathBuf,
    /// Also write the run's report as JSON.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// Run the fleet over Zenoh with mutual TLS and access control: a fresh
    /// CA and certificates (`p2x certs`) in a temporary directory, the daemon
    /// as the TLS router, each agent with its own certificate.
    #[arg(long)]
    pub secure: bool,
    #[command(flatten)]
    pub live: crate::live_args::LiveArgs,
    /// Give up after this many seconds.
    #[arg(long, value_parser = crate::bounds::positive_seconds, default_value_t = 1800.0)]
    pub timeout: f64,
}

/// Child processes (the daemon first), killed if the parent leaves early.
struct Children(Vec<(String, Child)>);

impl Children {
    /// Send SIGTERM to every child still running.
    fn terminate(&mut self) {
        for (_, c) in &mut self.0 {
            if matches!(c.try_wait(), Ok(None)) {
                if let Some(pid) = rustix::process::Pid::from_raw(c.id() as i32) {
                    let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
                }
            }
        }
    }

    /// Wait for the daemon, then for the agents (told the end, they stop).
    /// A child that fails, an agent that dies while the daemon runs, or a
    /// signal (forwarded to every child) is an error naming the child.
    fn wait(&mut self, shutdown: &AtomicBool) -> Result<()> {
        let mut daemon_done = false;
        let mut deadline: Option<Instant> = None;
        loop {
            if shutdown.load(Ordering::Relaxed) {
                self.terminate();
                let grace = Instant::now() + Duration::from_secs(10);
                while self.0.iter_mut().any(|(_, c)| matches!(c.try_wait(), Ok(None))) && Instant::now() < grace {
                    std::thread::sleep(Duration::from_millis(20));
                }
                bail!("stopped by a signal (forwarded to the daemon and every agent)");
            }
            let mut running = 0;
            for (k, (name, child)) in self.0.iter_mut().enumerate() {
                match child.try_wait()? {
                    None => running += 1,
                    Some(s) if !s.success() => bail!("{name} failed ({s})"),
                    Some(_) if k == 0 && !daemon_done => {
                        daemon_done = true;
                        deadline = Some(Instant::now() + Duration::from_secs(10));
                    }
                    Some(_) => {}
                }
            }
            if running == 0 && daemon_done {
                return Ok(());
            }
            if deadline.is_some_and(|d| Instant::now() > d) {
                let mut late = Vec::new();
                for (name, c) in &mut self.0 {
                    if matches!(c.try_wait(), Ok(None)) {
                        late.push(name.as_str());
                    }
                }
                bail!("{} did not stop after the end of exploration", late.join(", "));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Run the exploration.
pub fn run(args: &ExploreArgs) -> Result<()> {
    let kind = args.planning.fleet_strategy()?;
    if args.robots == 0 || args.robots > 64 {
        bail!("--robots must be between 1 and 64, got {}", args.robots);
    }
    let world = args.world.load()?;
    let start = match (&args.start, &args.start_cell) {
        (Some(text), _) => parse_start(&world, text)?,
        (None, Some(text)) => parse_cell(&world, text)?,
        (None, None) => random_start(&world, args.world.seed).context("the world has no free cell")?,
    };
    let starts = spread_starts(&world.grid, start, args.robots);
    if starts.len() < args.robots {
        bail!("only {} free cells around the start for {} robots", starts.len(), args.robots);
    }
    let res = world.grid.resolution_m();
    eprintln!(
        "exploring {} ({}x{} cells at {res} m) with {} robot(s) from cell ({}, {}), {}, over {}",
        world.name,
        world.grid.width(),
        world.grid.height(),
        args.robots,
        start.row,
        start.col,
        kind.label(),
        if args.secure { "zenoh with mutual TLS" } else { args.transport.as_str() }
    );
    let transport_name = if args.secure { "zenoh".to_string() } else { args.transport.clone() };
    let transport = TransportArgs {
        transport: transport_name.clone(),
        fleet: format!("explore{}", std::process::id()),
        zenoh_listen: String::new(),
        zenoh_connect: String::new(),
        zenoh_config: None,
    };
    if args.secure && args.live.ros2.ros2.is_some() {
        // the daemon's ROS 2 session would follow the fleet's TLS router config and take its port
        bail!("--ros2 with --secure: run `p2x daemon --ros2 … --ros2-listen …` with its own config instead");
    }
    if args.secure && args.transport != "zenoh" && args.transport != "iceoryx2" {
        bail!("unknown transport `{}` (iceoryx2, zenoh)", args.transport);
    }
    let port = p2x_protocol::bus::zenoh::free_loopback_port()?;
    let endpoint = match transport_name.as_str() {
        "zenoh" => format!("tcp/127.0.0.1:{port}"),
        "iceoryx2" => String::new(),
        other => bail!("unknown transport `{other}` (iceoryx2, zenoh)"),
    };
    let secure = if args.secure {
        let dir = std::env::temp_dir().join(format!("{}-certs", transport.fleet));
        let hosts = ["localhost".to_string(), "127.0.0.1".to_string()];
        let files = crate::certs_cmd::write_fleet(
            &transport.fleet,
            args.robots as u32,
            &dir,
            &hosts,
            &format!("tls/127.0.0.1:{port}"),
        )?;
        eprintln!("secure fleet: mutual TLS and access control, certificates in {}", files.dir.display());
        Some(files)
    } else {
        None
    };
    let exe = std::env::current_exe().context("locating the p2x binary")?;
    let summary_path =
        args.summary_json.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("{}.json", transport.fleet)));
    let mut daemon_args: Vec<String> = vec!["daemon".into()];
    daemon_args.extend(transport.child_args(""));
    match &secure {
        Some(files) => daemon_args.extend(["--zenoh-config".into(), files.coordinator_config.display().to_string()]),
        None if !endpoint.is_empty() => daemon_args.extend(["--zenoh-listen".into(), endpoint.clone()]),
        None => {}
    }
    daemon_args.extend([
        "--evaluate".into(),
        "--out".into(),
        args.out.display().to_string(),
        "--summary-json".into(),
        summary_path.display().to_string(),
        "--max-runtime".into(),
        args.timeout.to_string(),
        "--plan-seed".into(),
        args.world.seed.to_string(),
        "--expect-robots".into(),
        args.robots.to_string(),
    ]);
    daemon_args.extend(args.planning.to_args());
    daemon_args.extend(args.live.to_args());
    daemon_args.extend(args.world.to_args());
    let shutdown = crate::shell_args::shutdown_on_signals()?;
    let t0 = Instant::now();
    let mut children = Children(Vec::new());
    let daemon = Command::new(&exe).args(&daemon_args).stdin(Stdio::null()).spawn().context("starting the daemon")?;
    children.0.push(("daemon".into(), daemon));
    for (k, s) in starts.iter().enumerate() {
        let mut a: Vec<String> = vec!["agent".into()];
        match &secure {
            Some(files) => {
                a.extend(transport.child_args(""));
                a.extend(["--zenoh-config".into(), files.robot_config(k as u32 + 1).display().to_string()]);
            }
            None => a.extend(transport.child_args(&endpoint)),
        }
        a.extend(args.world.to_args());
        a.extend([
            "--id".into(),
            (k + 1).to_string(),
            "--start-cell".into(),
            format!("{},{}", s.row, s.col),
            "--step-hz".into(),
            args.step_hz.to_string(),
        ]);
        let child = Command::new(&exe)
            .args(&a)
            .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .with_context(|| format!("starting agent {}", k + 1))?;
        children.0.push((format!("agent {}", k + 1), child));
    }
    let waited = children.wait(&shutdown);
    let waited = match waited {
        Err(e) if !(args.live.any() && summary_path.exists()) => return Err(e),
        other => other,
    };
    let text = std::fs::read_to_string(&summary_path).with_context(|| format!("reading {}", summary_path.display()))?;
    let s: serde_json::Value = serde_json::from_str(&text)?;
    // a signal is the normal end of a live view serving the finished mission, and only then
    if s["finished"].as_bool() != Some(true) {
        waited?;
    }
    if args.summary_json.is_none() {
        let _ = std::fs::remove_file(&summary_path);
    }
    let num = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    let pct = percentile;
    let cycles: Vec<f64> = s["cycle_ms"].as_array().map_or(vec![], |a| a.iter().filter_map(|x| x.as_f64()).collect());
    let decisions: Vec<f64> =
        s["decision_ms"].as_array().map_or(vec![], |a| a.iter().filter_map(|x| x.as_f64()).collect());
    println!("world            {}", world.name);
    println!("robots           {} over {} (separate processes)", args.robots, s["transport"].as_str().unwrap_or("?"));
    println!("strategy         {}", kind.label());
    println!("outcome          {}", if s["finished"].as_bool() == Some(true) { "Complete" } else { "Incomplete" });
    for r in s["robots"].as_array().into_iter().flatten() {
        println!("robot {:<10} {:.1} m, {} goals", r["robot"], r["path_m"].as_f64().unwrap_or(0.0), r["goals"]);
    }
    println!("makespan         {:.1} m (longest robot path)", num("makespan_m"));
    if let Some(c) = s["coverage"].as_f64() {
        println!("coverage         {:.2} % of the reachable free area", 100.0 * c);
    }
    println!("explored         {:.0} m² free", num("explored_free_m2"));
    println!(
        "planning         {} decisions, median {:.2} ms, p99 {:.2} ms; {} cycles, p50 {:.1} ms, p99 {:.1} ms",
        decisions.len(),
        pct(&decisions, 0.5),
        pct(&decisions, 0.99),
        cycles.len(),
        pct(&cycles, 0.5),
        pct(&cycles, 0.99)
    );
    let ended = &s["replans"];
    println!(
        "goals ended      {} reached, {} seen, {} blocked, {} unknown, {} cleared",
        ended["reached"], ended["seen"], ended["blocked"], ended["unknown"], ended["cleared"]
    );
    println!(
        "map tiles        {} merged, {} lost, {} out of order, {} re-sent by resyncs",
        s["tiles"], s["lost_tiles"], s["out_of_order_tiles"], s["resynced_tiles"]
    );
    println!("wall time        {:.2} s", t0.elapsed().as_secs_f64());
    println!("picture          {}", args.out.display());
    Ok(())
}

/// The `q` quantile (0..1) of `v`, 0 for none.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}
