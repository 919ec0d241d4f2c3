//! `p2x daemon`: the coordinator as a process.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use p2x_core::rooms::segment::{segment_rooms, SegmentParams};
use p2x_core::Cell;
use p2x_sim::render::render_fleet;
use serde::Serialize;

use crate::shell_args::{TransportArgs, WorldArgs};
use p2x_daemon::coord::{run_coordinator_observed, CoordinatorConfig, CoordinatorReport};

/// Arguments of `p2x daemon`.
#[derive(Debug, clap::Args)]
pub struct DaemonArgs {
    #[command(flatten)]
    pub transport: TransportArgs,
    #[command(flatten)]
    pub planning: crate::planning_args::PlanningArgs,
    /// A robot silent this long (s) has left.
    #[arg(long, value_parser = crate::bounds::positive_seconds, default_value_t = 3.0)]
    pub silence_timeout: f64,
    /// Keep running after exploration is finished (a long-lived deployment).
    #[arg(long)]
    pub keep_running: bool,
    /// Stop after this many seconds (0 = never).
    #[arg(long, value_parser = crate::bounds::seconds, default_value_t = 0.0)]
    pub max_runtime: f64,
    /// Hold planning until this many robots have joined and sent their first
    /// map (at most 10 s).
    #[arg(long, default_value_t = 0)]
    pub expect_robots: usize,
    /// Seed of the strategies.
    #[arg(long = "plan-seed", default_value_t = 1)]
    pub plan_seed: u64,
    /// Score coverage against this ground-truth world (simulation only).
    #[arg(long)]
    pub evaluate: bool,
    #[command(flatten)]
    pub world: WorldArgs,
    /// Final picture: merged map, rooms, robot trails.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Final report as JSON.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// Write the merged map as ASCII (`.` free, `#` occupied, `?` unknown).
    #[arg(long)]
    pub map_out: Option<PathBuf>,
    /// Save the merged map, registry, paths and blacklist here every
    /// `--snapshot-every` seconds and on exit, and resume from it at start.
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// How often to save the state (s).
    #[arg(long, value_parser = crate::bounds::positive_seconds, default_value_t = 2.0)]
    pub snapshot_every: f64,
    /// A planning pass stops deciding after this long (ms; 0 = never); the
    /// robots left are planned first in the next pass, a tick later.
    #[arg(long, value_parser = crate::bounds::seconds, default_value_t = 100.0)]
    pub pass_budget_ms: f64,
    /// What each robot may send: messages and megabytes a second, each with
    /// a burst of four seconds' worth; beyond it, its messages are dropped
    /// unread (counted as `over_budget`), so a robot that floods cannot
    /// starve the others. `0,0` = no limit.
    #[arg(long, value_parser = parse_robot_budget, default_value = "2000,16")]
    pub robot_budget: (f64, f64),
    /// Print a progress line at most this often (s); 0 = never.
    #[arg(long, value_parser = crate::bounds::seconds, default_value_t = 2.0)]
    pub progress_every: f64,
    #[command(flatten)]
    pub live: crate::live_args::LiveArgs,
}

/// The JSON summary.
#[derive(Debug, Serialize)]
pub struct Summary<'a> {
    /// The coordinator's report.
    #[serde(flatten)]
    pub report: &'a CoordinatorReport,
    /// Transport used.
    pub transport: &'a str,
    /// Free area of the merged map (m²).
    pub explored_free_m2: f64,
    /// Share of the ground truth's free area reachable from the first robot that was seen (with --evaluate).
    pub coverage: Option<f64>,
    /// Longest robot path (m).
    pub makespan_m: f64,
}

/// `MESSAGES_PER_S,MB_PER_S` of `--robot-budget`.
fn parse_robot_budget(text: &str) -> std::result::Result<(f64, f64), String> {
    let parts: Vec<&str> = text.split(',').collect();
    let [m, mb] = parts[..] else { return Err(format!("`{text}`: expected MESSAGES_PER_S,MB_PER_S (e.g. 2000,16)")) };
    let num = |t: &str| t.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0);
    match (num(m), num(mb)) {
        (Some(m), Some(mb)) if (m == 0.0) == (mb == 0.0) => Ok((m, mb)),
        (Some(_), Some(_)) => Err(format!("`{text}`: both rates are 0 (no limit) or neither is")),
        _ => Err(format!("`{text}`: the rates must be finite numbers ≥ 0")),
    }
}

impl DaemonArgs {
    /// The per-robot budget of `--robot-budget` (`None` for `0,0`).
    fn robot_budget(&self) -> Option<p2x_protocol::codec::SenderBudget> {
        let (messages_per_s, mb_per_s) = self.robot_budget;
        (messages_per_s > 0.0).then_some(p2x_protocol::codec::SenderBudget {
            messages_per_s,
            message_burst: 4.0 * messages_per_s,
            bytes_per_s: mb_per_s * 1e6,
            byte_burst: 4.0 * mb_per_s * 1e6,
        })
    }
}

/// Run the coordinator.
pub fn run(args: &DaemonArgs) -> Result<()> {
    crate::shell_args::init_logging();
    let strategy = args.planning.fleet_strategy()?;
    let truth = if args.evaluate { Some(args.world.load()?) } else { None };
    let options = args.planning.options()?;
    // the ground-truth predictor (evaluation only) reads the simulated world of --evaluate
    let ground_truth = options.predictor.as_ref().is_some_and(|p| p.is_ground_truth());
    if ground_truth && truth.is_none() {
        bail!("--model ground-truth is evaluation only: it reads the simulated world of --evaluate (and the world's options)");
    }
    let truth_grid = truth.as_ref().filter(|_| ground_truth).map(|w| std::sync::Arc::new(w.grid.clone()));
    strategy.make(&options, truth_grid.as_deref())?; // a predictor that cannot run here fails before anything starts
    let revoked = match &args.transport.zenoh_config {
        Some(path) => crate::certs_cmd::revoked_in_config(path)?,
        None => Default::default(),
    };
    if !revoked.is_empty() {
        tracing::info!("robots revoked from the fleet, refused: {revoked:?}");
    }
    let bus = args.transport.open()?;
    tracing::info!("coordinator on {} (fleet `{}`), strategy {}", bus.name(), args.transport.fleet, strategy.label());
    let config = CoordinatorConfig {
        strategy,
        options,
        plan: args.planning.plan(),
        seed: args.plan_seed,
        silence_timeout_s: args.silence_timeout,
        exit_when_finished: !args.keep_running,
        max_runtime_s: args.max_runtime,
        expect_robots: args.expect_robots,
        state_dir: args.state_dir.clone(),
        snapshot_every_s: args.snapshot_every,
        pass_budget_ms: args.pass_budget_ms,
        robot_budget: args.robot_budget(),
        revoked,
        truth: truth_grid,
        ..CoordinatorConfig::default()
    };
    let shutdown = crate::shell_args::shutdown_on_signals()?;
    let mut live = args.live.start(args.transport.zenoh_config.as_deref())?;
    let t0 = Instant::now();
    let mut last_line = t0;
    let every = args.progress_every;
    let res = truth.as_ref().map_or(0.2, |w| w.grid.resolution_m());
    let truth_free = truth.as_ref().map(|w| w.grid.count(Cell::Free));
    let mut on_status = |s: &p2x_protocol::msg::CoordinatorStatus| {
        if every > 0.0 && (last_line.elapsed().as_secs_f64() >= every || s.finished) {
            last_line = Instant::now();
            let share = truth_free
                .map_or(String::new(), |t| format!(" ({:.1} %)", 100.0 * s.free_cells as f64 / t.max(1) as f64));
            let paths: Vec<String> = s.robots.iter().map(|r| format!("r{} {:.1} m", r.robot, r.path_m)).collect();
            println!(
                "[{:>6.1} s] explored {:.0} m²{share}, {} frontiers in {} rooms, cycle {:.1} ms | {}",
                t0.elapsed().as_secs_f64(),
                s.free_cells as f64 * res * res,
                s.frontiers,
                s.open_rooms,
                s.cycle_ms,
                paths.join(", ")
            );
        }
    };
    let report = run_coordinator_observed(bus.as_ref(), config, &shutdown, &mut on_status, live.observer())?;
    let merged = report.merged.as_ref();
    let coverage = match (&truth, merged, report.robots.first().and_then(|r| r.trail.first())) {
        (Some(w), Some(m), Some(&start)) if w.grid.width() == m.width() && w.grid.height() == m.height() => {
            let reach = p2x_core::nav::reachable_mask(&w.grid, start);
            Some(p2x_sim::mission::coverage(&w.grid, m, &reach))
        }
        _ => None,
    };
    let summary = Summary {
        report: &report,
        transport: bus.name(),
        explored_free_m2: merged.map_or(0.0, |m| m.count(Cell::Free) as f64 * m.resolution_m().powi(2)),
        coverage,
        makespan_m: report.robots.iter().map(|r| r.path_m).fold(0.0, f64::max),
    };
    if let (Some(path), Some(m)) = (&args.out, merged) {
        let seg = segment_rooms(m, &SegmentParams::default());
        let trails: Vec<_> = report.robots.iter().map(|r| r.trail.clone()).collect();
        let truth_grid = truth.as_ref().map(|w| &w.grid).filter(|g| g.width() == m.width() && g.height() == m.height());
        render_fleet(truth_grid, m, Some(&seg.room), &trails, path)?;
    }
    if let (Some(path), Some(m)) = (&args.map_out, merged) {
        std::fs::write(path, m.to_ascii()).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.summary_json {
        std::fs::write(path, serde_json::to_string_pretty(&summary)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    args.live.linger(&live, &shutdown);
    if shutdown.load(Ordering::Relaxed) && !(args.live.any() && report.finished) {
        eprintln!("coordinator stopped by a signal; summary, map and picture written");
        return Ok(());
    }
    if !report.finished && !args.keep_running && args.max_runtime == 0.0 {
        anyhow::bail!("the coordinator stopped before exploration finished");
    }
    Ok(())
}
