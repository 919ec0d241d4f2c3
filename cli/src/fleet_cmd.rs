//! `p2x fleet-bench`: the fleet gain. The largest scenes of a manifest are
//! explored by 1, 2, 4… robots released together at the scene's start (on
//! neighbouring cells); the makespan (longest robot path) of N robots is
//! compared with one robot's. By default the daemon's own coordinator and
//! agents run it (`p2x_daemon::lockstep`: their state machines on a fake
//! clock, messages in memory, each robot with its own map; with
//! `--model ground-truth` the coordinator's predictor reads the simulated
//! world); `--engine in-process` runs the older in-process loop (one shared
//! map, the coordinator's decision rule, no messages).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_core::fleet::allocate::SplitRule;
use p2x_core::fleet::PlanParams;
use p2x_daemon::coord::CoordinatorConfig;
use p2x_daemon::lockstep::{run_lockstep, Lockstep};
use p2x_sim::bench::{parse_manifest, prepare_scene};
use p2x_sim::bound::ReachBound;
use p2x_sim::fleet::{run_fleet, spread_starts, FleetPrediction, FleetRules};
use p2x_sim::lidar::Lidar;
use serde::Serialize;

use crate::progress::{fmt_duration, ProgressBar};

/// Arguments of `p2x fleet-bench`.
#[derive(Debug, clap::Args)]
pub struct FleetBenchArgs {
    /// TSV manifest (as for `p2x bench`).
    #[arg(long)]
    pub manifest: PathBuf,
    /// Use only this many scenes, the largest by reachable free area.
    #[arg(long, default_value_t = 10)]
    pub largest: usize,
    /// Comma-separated fleet sizes; the first is the baseline.
    #[arg(long, default_value = "1,2,4")]
    pub robots: String,
    /// Strategy of every robot (nearest, nbv, tsp, p2-observed, and on one
    /// prediction per planning pass p2, prebased, p2-tour); comma-separated
    /// for several, each run on every scene and fleet size.
    #[arg(long, default_value = "tsp")]
    pub strategy: String,
    /// Frontiers within this distance (m) of another robot's goal are left to it.
    #[arg(long, value_parser = crate::bounds::metres, default_value_t = 6.0)]
    pub claim_radius: f64,
    /// Divide the rooms with frontiers among the robots at every planning
    /// pass (min-makespan tours over the room graph); each robot picks among
    /// its own rooms' frontiers first, claims the fallback.
    #[arg(long)]
    pub room_allocation: bool,
    /// Split the frontier clusters among the robots at every planning pass,
    /// each robot's share starting at its goal (or where it stands):
    /// `makespan` (one open tour per robot, the longest as short as can be)
    /// or `nearest` (each cluster to the robot nearest to it). Each robot
    /// picks among its own clusters first, claims the fallback.
    #[arg(long, value_parser = crate::planning_args::split_rule)]
    pub tour_split: Option<SplitRule>,
    /// Grid resolution (m/cell).
    #[arg(long, value_parser = crate::bounds::resolution_m, default_value_t = 0.2)]
    pub resolution: f64,
    /// Seed for random starts and strategies.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write every run to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write an HTML report into this folder (`DIR/index.html`: makespan and
    /// gain against the number of robots, per strategy and per scene).
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub model: crate::model_args::ModelArgs,
    /// coordinator (the daemon's coordinator and agents, stepped on a fake
    /// clock; the default) or in-process (one shared map, no messages:
    /// idealised).
    #[arg(long, value_enum)]
    pub engine: Option<Engine>,
}

/// What runs a fleet mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// The daemon's coordinator and agents, stepped on a fake clock.
    Coordinator,
    /// One shared map and the coordinator's decision rule, no messages.
    InProcess,
}

/// One fleet mission as written to JSON and the report.
#[derive(Debug, Clone, Serialize)]
pub struct FleetRun {
    /// Scene name.
    pub scene: String,
    /// The robots' strategy.
    pub strategy: StrategyKind,
    /// Fleet size.
    pub robots: usize,
    /// Longest robot path (m).
    pub makespan_m: f64,
    /// Sum of the robots' paths (m).
    pub total_m: f64,
    /// Explored share of the reachable free area.
    pub coverage: f64,
    /// The fleet finished before the cap.
    pub complete: bool,
    /// How the robots' goals ended (the coordinator engine).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replans: Option<p2x_daemon::coord::Replans>,
    /// The longest robot path (m) when the merged map first covered 50,
    /// 90 and 99 % of the reachable free area (the coordinator engine).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coverage_at_m: Option<CoverageAt>,
    /// The least makespan (m) with which any fleet released at these
    /// starts can see the whole reachable free area
    /// ([`p2x_sim::bound::ReachBound`]): a robot must drive to where a scan
    /// sees a cell before it is seen.
    pub bound_m: f64,
    /// The same bound at 50, 90 and 99 % of the area.
    pub bound_at_m: CoverageAt,
}

/// The longest robot path (m) when the fleet's merged map first covered a
/// share of the reachable free area (`None`: it never did).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CoverageAt {
    /// At 50 %.
    pub p50: Option<f64>,
    /// At 90 %.
    pub p90: Option<f64>,
    /// At 99 %.
    pub p99: Option<f64>,
}

impl CoverageAt {
    /// At 50, 90 and 99 %.
    pub fn shares(&self) -> [Option<f64>; 3] {
        [self.p50, self.p90, self.p99]
    }
}

impl From<[Option<f64>; p2x_daemon::lockstep::MILESTONES.len()]> for CoverageAt {
    /// The lockstep engine's milestones ([`p2x_daemon::lockstep::MILESTONES`]).
    fn from([p50, p90, p99]: [Option<f64>; p2x_daemon::lockstep::MILESTONES.len()]) -> Self {
        Self { p50, p90, p99 }
    }
}

/// Run the fleet benchmark.
pub fn run(args: &FleetBenchArgs) -> Result<()> {
    let sizes: Vec<usize> = args
        .robots
        .split(',')
        .map(|s| s.trim().parse::<usize>().ok().filter(|&n| n > 0))
        .collect::<Option<_>>()
        .with_context(|| format!("--robots {:?}: expected positive counts like 1,2,4", args.robots))?;
    if sizes.is_empty() {
        bail!("--robots names no fleet size");
    }
    let kinds = StrategyKind::parse_list(&args.strategy)?;
    if kinds.is_empty() {
        bail!("--strategy names no strategy");
    }
    if kinds.contains(&StrategyKind::Oracle) {
        bail!("the oracle is evaluation-only and has no fleet mode");
    }
    if let Some(dir) = &args.report {
        crate::report::prepare_dir(dir)?;
    }
    let threads = args.threads.unwrap_or_else(crate::cores);
    let predictor = if kinds.iter().any(|k| k.needs_model()) { Some(args.model.source(threads)?) } else { None };
    let options = StrategyOptions { predictor, ..StrategyOptions::default() };
    let rows = parse_manifest(&args.manifest)?;
    let loading = ProgressBar::new("loading", rows.len());
    let mut scenes = Vec::new();
    for row in &rows {
        let scene = prepare_scene(row, args.resolution, args.seed, None)
            .with_context(|| format!("{}:{}", args.manifest.display(), row.line))?;
        loading.inc(&scene.world.name);
        scenes.push(scene);
    }
    scenes.sort_by(|a, b| b.reachable_m2.total_cmp(&a.reachable_m2));
    scenes.truncate(args.largest);
    let Some(first) = scenes.first() else { bail!("{}: no scene", args.manifest.display()) };
    options.for_fleet(Some(&first.world.grid))?; // a model that fails fails here, before anything runs
    let engine = args.engine.unwrap_or(Engine::Coordinator);
    let config = crate::mission_config(args.seed, 0.0)?;
    let lidar = Lidar::new(config.lidar, args.resolution);
    let mut jobs: Vec<(usize, StrategyKind, usize)> = Vec::new();
    for si in 0..scenes.len() {
        for &k in &kinds {
            jobs.extend(sizes.iter().map(|&n| (si, k, n)));
        }
    }
    let bar = ProgressBar::new("fleet", jobs.len());
    let next = AtomicUsize::new(0);
    let out = Mutex::new(Vec::new());
    let started = std::time::Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                while let Some(&(si, kind, n)) = jobs.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let scene = &scenes[si];
                    let starts = spread_starts(&scene.world.grid, scene.start, n);
                    let bound = ReachBound::new(&scene.world.grid, &starts, &lidar);
                    let r = match engine {
                        Engine::Coordinator => by_coordinator(args, kind, &options, &scene.world.grid, &starts),
                        Engine::InProcess => in_process(args, kind, &options, &scene.world.grid, &starts, &config),
                    };
                    let r = match r {
                        Ok(r) => r,
                        Err(e) => {
                            bar.inc(&format!("{} {} x{n}: failed: {e:#}", scene.world.name, kind.label()));
                            continue;
                        }
                    };
                    bar.inc(&format!("{} {} x{n}: {:.1} m", scene.world.name, kind.label(), r.makespan_m));
                    let run = FleetRun {
                        scene: scene.world.name.clone(),
                        strategy: kind,
                        robots: n,
                        makespan_m: r.makespan_m,
                        total_m: r.path_m.iter().sum(),
                        coverage: r.coverage,
                        complete: r.complete,
                        replans: r.replans,
                        coverage_at_m: r.coverage_at_m,
                        bound_m: bound.to_see_all_m(),
                        bound_at_m: CoverageAt {
                            p50: Some(bound.to_see_m(0.5)),
                            p90: Some(bound.to_see_m(0.9)),
                            p99: Some(bound.to_see_m(0.99)),
                        },
                    };
                    if let Ok(mut o) = out.lock() {
                        o.push((si, run));
                    }
                }
            });
        }
    });
    let mut runs = out.into_inner().unwrap_or_else(|e| e.into_inner());
    runs.sort_by_key(|(si, r)| (*si, kinds.iter().position(|&k| k == r.strategy), r.robots));
    let runs: Vec<FleetRun> = runs.into_iter().map(|(_, r)| r).collect();
    let ground_truth = options.predictor.as_ref().is_some_and(|p| p.is_ground_truth());
    let label = |kind: StrategyKind| match ground_truth && kind.needs_model() {
        true => format!("{} [ground truth, eval only]", kind.label()),
        false => kind.label().to_string(),
    };
    for &kind in &kinds {
        if kinds.len() > 1 {
            println!("\n{}:", label(kind));
        }
        let of_kind: Vec<FleetRun> = runs.iter().filter(|r| r.strategy == kind).cloned().collect();
        print!("{}", table(&of_kind, &sizes));
    }
    println!(
        "\n{} runs on {} scenes ({} strategy, claim radius {} m{}, {} engine), {} threads, wall time {}",
        runs.len(),
        scenes.len(),
        kinds.iter().map(|&k| label(k)).collect::<Vec<_>>().join(", "),
        args.claim_radius,
        match (args.room_allocation, args.tour_split) {
            (true, _) => ", room allocation".to_string(),
            (false, Some(rule)) => format!(", tour split {}", rule.name()),
            (false, None) => String::new(),
        },
        match engine {
            Engine::Coordinator => "coordinator",
            Engine::InProcess => "in-process",
        },
        threads,
        fmt_duration(started.elapsed().as_secs_f64())
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&runs)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(dir) = &args.report {
        let command = std::env::args().collect::<Vec<_>>().join(" ");
        let names: Vec<String> = kinds.iter().map(|&k| label(k)).collect();
        let report =
            crate::report::fleet::FleetReport { command, runs: &runs, kinds: &kinds, names: &names, sizes: &sizes };
        let path = crate::report::fleet::write(dir, &report)?;
        println!("wrote {}", path.display());
    }
    if runs.len() < jobs.len() {
        bail!("{} of {} fleet runs failed (see above)", jobs.len() - runs.len(), jobs.len());
    }
    if runs.iter().any(|r| !r.complete) {
        bail!("some fleet runs hit the step cap");
    }
    Ok(())
}

/// What the table needs of a fleet mission.
struct Mission {
    makespan_m: f64,
    path_m: Vec<f64>,
    coverage: f64,
    complete: bool,
    replans: Option<p2x_daemon::coord::Replans>,
    coverage_at_m: Option<CoverageAt>,
}

/// A mission through the daemon's coordinator and agents on a fake clock.
fn by_coordinator(
    args: &FleetBenchArgs,
    kind: StrategyKind,
    options: &StrategyOptions,
    truth: &p2x_core::Grid,
    starts: &[p2x_core::CellPos],
) -> Result<Mission> {
    let config = CoordinatorConfig {
        strategy: kind,
        options: options.clone(),
        plan: PlanParams {
            claim_radius_m: args.claim_radius,
            allocate_rooms: args.room_allocation,
            split_tours: args.tour_split,
            ..PlanParams::default()
        },
        seed: args.seed,
        ..CoordinatorConfig::default()
    };
    // every robot moves a cell a tick; the cap is generous (a fleet that
    // stalls ends there, counted as incomplete)
    let max_time_s = (truth.count(p2x_core::Cell::Free) as f64 * 20.0).max(600.0) * TICK_S;
    let r = run_lockstep(truth, starts, config, Lockstep { tick_s: TICK_S, max_time_s })?;
    let replans = Some(r.report.replans);
    Ok(Mission {
        makespan_m: r.makespan_m,
        path_m: r.path_m,
        coverage: r.coverage,
        complete: r.finished,
        replans,
        coverage_at_m: Some(r.milestones_m.into()),
    })
}

/// Fake time per move of the lockstep missions (s): 0.2 m cells at 4 m/s.
const TICK_S: f64 = 0.05;

/// A mission of the older in-process loop.
fn in_process(
    args: &FleetBenchArgs,
    kind: StrategyKind,
    options: &StrategyOptions,
    truth: &p2x_core::Grid,
    starts: &[p2x_core::CellPos],
    config: &p2x_sim::mission::MissionConfig,
) -> Result<Mission> {
    // one model session per fleet, one prediction per pass
    let (fleet, mut prediction) = options.for_fleet(Some(truth))?;
    let mut strategies: Vec<_> =
        (0..starts.len()).filter_map(|_| kind.make(&fleet, Some(truth)).ok().flatten()).collect();
    let rules = FleetRules {
        claim_radius_m: args.claim_radius,
        allocate_rooms: args.room_allocation,
        split_tours: args.tour_split,
    };
    let spec = kind.pass_spec(options);
    let shared = prediction.as_mut().map(|prediction| FleetPrediction { prediction, spec });
    let r = run_fleet(truth, starts, &mut strategies, config, &rules, shared);
    let complete = r.outcome == p2x_sim::mission::Outcome::Complete;
    Ok(Mission {
        makespan_m: r.makespan_m,
        path_m: r.path_m,
        coverage: r.coverage,
        complete,
        replans: None,
        coverage_at_m: None,
    })
}

/// Per-scene makespans and the gain of each fleet size over the first.
fn table(runs: &[FleetRun], sizes: &[usize]) -> String {
    let mut out = format!("{:<32}", "scene");
    for n in sizes {
        out += &format!("{:>12}", format!("x{n} m"));
    }
    for n in &sizes[1..] {
        out += &format!("{:>10}", format!("gain x{n}"));
    }
    out += "\n";
    let mut scenes: Vec<&str> = runs.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    let run_of = |scene: &str, n: usize| runs.iter().find(|r| r.scene == scene && r.robots == n);
    let makespan = |scene: &str, n: usize| run_of(scene, n).map(|r| r.makespan_m);
    let mut gains: Vec<Vec<f64>> = vec![Vec::new(); sizes.len()];
    for scene in &scenes {
        out += &format!("{:<32}", scene.chars().take(31).collect::<String>());
        for n in sizes {
            out += &format!("{:>12.1}", makespan(scene, *n).unwrap_or(f64::NAN));
        }
        let base = makespan(scene, sizes[0]).unwrap_or(f64::NAN);
        for (i, n) in sizes.iter().enumerate().skip(1) {
            let g = base / makespan(scene, *n).unwrap_or(f64::NAN);
            gains[i].push(g);
            out += &format!("{:>9.2}x", g);
        }
        out += "\n";
    }
    out += &format!("{:<32}", "mean");
    for n in sizes {
        let v: Vec<f64> = scenes.iter().filter_map(|s| makespan(s, *n)).collect();
        out += &format!("{:>12.1}", v.iter().sum::<f64>() / v.len().max(1) as f64);
    }
    for g in gains.iter().skip(1) {
        out += &format!("{:>9.2}x", g.iter().sum::<f64>() / g.len().max(1) as f64);
    }
    out += "\n";
    // how fast the fleet explores: the mean longest path when 50 / 90 / 99 %
    // was covered (runs that never got there left out)
    for (k, name) in ["50 %", "90 %", "99 %"].into_iter().enumerate() {
        let mut line = format!("{:<32}", format!("mean m to {name} covered"));
        let mut any = false;
        for n in sizes {
            let v: Vec<f64> = runs
                .iter()
                .filter(|r| r.robots == *n)
                .filter_map(|r| r.coverage_at_m.and_then(|c| c.shares()[k]))
                .collect();
            any |= !v.is_empty();
            line += &format!("{:>12.1}", v.iter().sum::<f64>() / v.len().max(1) as f64);
        }
        if any {
            out += &line;
            out += "\n";
        }
    }
    // the floor's own limit: no fleet released at these starts can see it
    // all on a shorter makespan, so one robot's makespan over that caps
    // the gain
    let bound = |scene: &str, n: usize| run_of(scene, n).map(|r| r.bound_m);
    out += &format!("{:<32}", "bound m, gain ceiling");
    for n in sizes {
        let v: Vec<f64> = scenes.iter().filter_map(|s| bound(s, *n)).collect();
        out += &format!("{:>12.1}", v.iter().sum::<f64>() / v.len().max(1) as f64);
    }
    for n in &sizes[1..] {
        let v: Vec<f64> = scenes
            .iter()
            .filter_map(|s| Some(makespan(s, sizes[0])? / bound(s, *n)?))
            .filter(|g| g.is_finite())
            .collect();
        out += &format!("{:>9.2}x", v.iter().sum::<f64>() / v.len().max(1) as f64);
    }
    out += "\n";
    out
}
