//! `p2x bench-cycle`: the coordinator's planning cycle without the network,
//! timed stage by stage over a mission on a generated floor (or a floor
//! plan file), on one of two engines.
//!
//! `--engine coordinator` (the default, [`coordinator`]): the daemon's
//! `Coordinator::step` with simulated agents on a fake clock; the stages are
//! the coordinator's own timings.
//!
//! `--engine scripted`: the cycle's work re-enacted in finer stages. Robots
//! keep their own grids from the simulated LiDAR, as agents do; every
//! cycle they move `--steps-per-cycle` cells along their routes, and the
//! tiles they changed are packed, unpacked and merged as the coordinator
//! merges them. Then the cycle runs on the merged map, each stage timed:
//! `merge`, `frontiers` (the frontier set updated from the merged tiles, and
//! clusters), `segmentation`, `room-graph`,
//! `room-order` (the open room tour from every robot's room on that graph),
//! `goal-check` (goals another robot has cleared), `prediction` (for the
//! predictive strategies, the pass's one prediction on the fleet's one model
//! session, and for `p2` the rooms of it, as the coordinator makes them),
//! `allocation` (with `--room-allocation`, the open rooms divided among the
//! robots) and `choices` (every robot without a goal planned with
//! `fleet::plan_robot_in` and its strategy, claims as the coordinator sets
//! them, sharing the frontier, the path-cost cache and the prediction as
//! the coordinator does).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use p2x_agent::tiles::{frame_of, from_wire, pack_tile, tiles_around};
use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_core::fleet::{plan_robot_in, PlanOutcome, PlanParams, SharedPass};
use p2x_core::frontier::clusters::FrontierClusters;
use p2x_core::frontier::{is_frontier_with, FrontierSet};
use p2x_core::nav::paircost::PathCostCache;
use p2x_core::plan::{BlacklistDisc, PlanContext, Strategy};
use p2x_core::rooms::graph::{room_of, RoomGraph};
use p2x_core::rooms::incremental::IncrementalSegmentation;
use p2x_core::rooms::segment::SegmentParams;
use p2x_core::tsp::SolverOptions;
use p2x_core::{Cell, CellPos, Grid};
use p2x_protocol::msg::{unpack_cells, TILE_CELLS};
use p2x_sim::bench::random_start;
use p2x_sim::fleet::spread_starts;
use p2x_sim::generate::{generate_building, BuildingParams};
use p2x_sim::lidar::{Lidar, LidarConfig};
use p2x_sim::mission::blank_like;
use p2x_sim::World;
use serde::Serialize;

use crate::progress::ProgressBar;

mod coordinator;

/// Arguments of `p2x bench-cycle`.
#[derive(Debug, clap::Args)]
pub struct BenchCycleArgs {
    /// Generated floor of this area (m², twice as wide as deep), unless `--building` names a preset.
    #[arg(long, value_parser = crate::bounds::area_m2, default_value_t = 5000.0)]
    pub area_m2: f64,
    /// A building preset instead (small-office, office, large-office, campus).
    #[arg(long, conflicts_with = "world")]
    pub building: Option<String>,
    /// Run on this floor plan file instead (any supported format), e.g. the
    /// largest dev scene.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Robots, released on neighbouring cells of a seeded start.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub robots: u32,
    /// Strategy of every robot.
    #[arg(long, default_value = "tsp")]
    pub strategy: String,
    /// Cycles to run (fewer when the floor is explored first).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub cycles: u32,
    /// Cells each robot moves between two cycles.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub steps_per_cycle: u32,
    /// Divide the rooms with frontiers among the robots at every pass (the
    /// `allocation` stage), as `p2x daemon --room-allocation` does.
    #[arg(long)]
    pub room_allocation: bool,
    /// Seed of the floor, its clutter, the start and the strategies.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Grid resolution (m/cell).
    #[arg(long, value_parser = crate::bounds::resolution_m, default_value_t = 0.2)]
    pub resolution: f64,
    /// Write the stage statistics to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write an HTML report into this folder (`DIR/index.html`: p50 and p99
    /// per stage, the costliest stages cycle by cycle).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// The model of the predictive strategies.
    #[command(flatten)]
    pub model: crate::model_args::ModelArgs,
    /// Path-cost searches run at once (default: the cores, at most 4; the
    /// costs and so the mission are the same for any number).
    #[arg(long, value_parser = crate::bounds::threads)]
    pub search_threads: Option<usize>,
    /// coordinator (the daemon's `Coordinator::step` with simulated agents
    /// on a fake clock, a timer cycle every `--steps-per-cycle` moves, its
    /// stages timed by the coordinator itself; the default) or scripted
    /// (the cycle's work re-enacted stage by stage, finer stages). With
    /// `--model ground-truth` the coordinator's predictor reads the world.
    #[arg(long, value_enum)]
    pub engine: Option<CycleEngine>,
}

/// What runs the cycles of `p2x bench-cycle`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CycleEngine {
    /// The daemon's coordinator and simulated agents on a fake clock.
    Coordinator,
    /// The cycle's stages re-enacted one by one.
    Scripted,
}

/// Goals that cannot be resolved are blacklisted with this radius (m), as the coordinator's default.
const BLACKLIST_RADIUS_M: f64 = 0.6;

/// The scripted cycle's stages, in order.
const STAGES: [&str; 9] = [
    "merge",
    "frontiers",
    "segmentation",
    "room-graph",
    "room-order",
    "goal-check",
    "prediction",
    "allocation",
    "choices",
];

#[derive(Debug, Serialize)]
pub(crate) struct StageStats {
    stage: String,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    mean_ms: f64,
}

#[derive(Debug, Serialize)]
pub(crate) struct CycleReport {
    floor: String,
    width_cells: u32,
    height_cells: u32,
    resolution_m: f64,
    area_m2: f64,
    robots: u32,
    strategy: String,
    /// The engine that ran the cycles (`coordinator`, `scripted`).
    engine: String,
    cycles: usize,
    decisions: usize,
    tiles_merged: usize,
    explored: bool,
    known_m2: f64,
    /// Prediction windows used (the predictive strategies), and how many of
    /// them ran through the model (the others came from the cache).
    prediction_windows: u64,
    inferred_windows: u64,
    stages: Vec<StageStats>,
    cycle: StageStats,
}

struct Robot {
    local: Grid,
    at: CellPos,
    goal: Option<CellPos>,
    route: std::collections::VecDeque<CellPos>,
    done: bool,
    dirty: std::collections::BTreeSet<(u32, u32)>,
    decisions: u64,
    strategy: Box<dyn Strategy>,
}

fn floor(args: &BenchCycleArgs) -> Result<World> {
    if let Some(path) = &args.world {
        return p2x_sim::load::load_world(path, args.resolution, None)
            .with_context(|| format!("loading the floor plan {}", path.display()));
    }
    let (name, mut params) = match &args.building {
        Some(b) => (
            b.clone(),
            BuildingParams::preset(b).with_context(|| {
                format!("unknown building preset `{b}` (small-office, office, large-office, campus)")
            })?,
        ),
        None => {
            let depth = (args.area_m2 / 2.0).sqrt();
            (format!("{:.0}m2", args.area_m2), BuildingParams::sized(2.0 * depth, depth))
        }
    };
    params.resolution_m = args.resolution;
    Ok(World::from_grid(format!("{name}-seed{}", args.seed), generate_building(&params, args.seed)))
}

pub(crate) fn stats(stage: &str, samples: &[f64]) -> StageStats {
    let mut v = samples.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
    let mean = if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
    StageStats { stage: stage.into(), p50_ms: at(0.5), p99_ms: at(0.99), max_ms: at(1.0), mean_ms: mean }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Run the mission on the chosen engine and report the stage times.
pub fn run(args: &BenchCycleArgs) -> Result<()> {
    let kind = StrategyKind::parse(&args.strategy)?;
    if kind == StrategyKind::Oracle {
        bail!("the oracle is evaluation-only and has no fleet mode");
    }
    if let Some(dir) = &args.report {
        crate::report::prepare_dir(dir)?;
    }
    let search_threads = crate::shared_cores(args.search_threads, 1);
    let options = StrategyOptions {
        lambda: 0.08,
        predictor: if kind.needs_model() { Some(args.model.source(1)?) } else { None },
        search_threads,
        ..Default::default()
    };
    let engine = args.engine.unwrap_or(CycleEngine::Coordinator);
    let world = floor(args)?;
    let starts = starts(args, &world, kind, engine)?;
    let (report, stages, totals) = match engine {
        CycleEngine::Coordinator => coordinator::run(args, &world, &starts, kind, options)?,
        CycleEngine::Scripted => scripted(args, &world, &starts, kind, options)?,
    };
    emit(args, &report, &stages, &totals)
}

/// The robots' starts (neighbouring cells of a seeded start), announced
/// with the floor; an error when the floor has too few free cells.
fn starts(args: &BenchCycleArgs, world: &World, kind: StrategyKind, engine: CycleEngine) -> Result<Vec<CellPos>> {
    let truth = &world.grid;
    let res = truth.resolution_m();
    let start = random_start(world, args.seed).context("the floor has no free cell")?;
    let starts = spread_starts(truth, start, args.robots as usize);
    if starts.len() < args.robots as usize {
        bail!("only {} free cells around the start for {} robots", starts.len(), args.robots);
    }
    eprintln!(
        "bench-cycle: {} ({}×{} cells, {:.0} m² free), {} robots, strategy {}, {} engine",
        world.name,
        truth.width(),
        truth.height(),
        truth.count(Cell::Free) as f64 * res * res,
        args.robots,
        kind.label(),
        engine.name()
    );
    Ok(starts)
}

impl CycleEngine {
    /// Its name on the command line and in the report.
    fn name(self) -> &'static str {
        match self {
            Self::Coordinator => "coordinator",
            Self::Scripted => "scripted",
        }
    }
}

/// What a run counted, beside its stage times.
pub(crate) struct RunCounts {
    /// Cycles run.
    pub cycles: usize,
    /// Robot decisions.
    pub decisions: usize,
    /// Tiles merged.
    pub tiles_merged: usize,
    /// Whether every robot was done before the last cycle.
    pub explored: bool,
    /// Cells known on the merged map at the end.
    pub known_cells: usize,
    /// Prediction windows used, and how many ran through the model.
    pub prediction_windows: (u64, u64),
}

impl CycleReport {
    /// The report of a run of `engine` on `world`: its counts, and the
    /// statistics of its stages' samples and of its cycle times.
    pub(crate) fn of(
        args: &BenchCycleArgs,
        world: &World,
        kind: StrategyKind,
        engine: CycleEngine,
        counts: RunCounts,
        samples: &StageSamples,
        cycles_ms: &[f64],
    ) -> Self {
        let truth = &world.grid;
        let res = truth.resolution_m();
        Self {
            floor: world.name.clone(),
            width_cells: truth.width(),
            height_cells: truth.height(),
            resolution_m: res,
            area_m2: truth.width() as f64 * truth.height() as f64 * res * res,
            robots: args.robots,
            strategy: kind.label().into(),
            engine: engine.name().into(),
            cycles: counts.cycles,
            decisions: counts.decisions,
            tiles_merged: counts.tiles_merged,
            explored: counts.explored,
            known_m2: counts.known_cells as f64 * res * res,
            prediction_windows: counts.prediction_windows.0,
            inferred_windows: counts.prediction_windows.1,
            stages: samples.iter().map(|(s, v)| stats(s, v)).collect(),
            cycle: stats("cycle", cycles_ms),
        }
    }
}

/// Stage names with their samples (ms), in order.
pub(crate) type StageSamples = Vec<(String, Vec<f64>)>;

/// The scripted cycles: the cycle's work re-enacted stage by stage.
fn scripted(
    args: &BenchCycleArgs,
    world: &World,
    starts: &[CellPos],
    kind: StrategyKind,
    options: StrategyOptions,
) -> Result<(CycleReport, StageSamples, Vec<f64>)> {
    let search_threads = options.search_threads;
    let truth = &world.grid;
    let (options, mut prediction) = options.for_fleet(Some(truth))?;
    let res = truth.resolution_m();
    let lidar = Lidar::new(LidarConfig::default(), res);
    let scan_radius = (LidarConfig::default().range_m / res).ceil() as u32 + 1;
    let frame = frame_of(truth);
    let mut robots = Vec::new();
    for &at in starts {
        let strategy = kind.make(&options, Some(truth))?.context("strategy has no fleet mode")?;
        let mut local = blank_like(truth);
        lidar.scan(truth, &mut local, at);
        let dirty = tiles_around(&frame, at.row, at.col, scan_radius).collect();
        let route = Default::default();
        robots.push(Robot { local, at, goal: None, route, done: false, dirty, decisions: 0, strategy });
    }
    let mut merged = blank_like(truth);
    let plan = PlanParams { allocate_rooms: args.room_allocation, ..PlanParams::default() };
    let ignore = plan.frontier.ignore_wall_holes;
    let mut frontier_set = FrontierSet::new(&merged, ignore);
    let mut costs = PathCostCache::with_threads(search_threads);
    let seg_params = SegmentParams::default();
    let guidance = options.guidance();
    let solver = SolverOptions::default();
    let mut blacklist: Vec<BlacklistDisc> = Vec::new();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); STAGES.len()];
    let mut totals = Vec::new();
    let (mut decisions, mut tiles_merged, mut explored) = (0usize, 0usize, false);
    let progress = ProgressBar::new("cycles", args.cycles as usize);
    // the last cycle's clusters, which the next brings up to date
    let mut kept_clusters: Option<FrontierClusters> = None;
    // the segmentation, brought up to date from the merged tiles
    let mut segmenter: Option<IncrementalSegmentation> = None;
    for cycle in 0..args.cycles {
        // the robots move and scan (the agents' work, not timed)
        for r in &mut robots {
            for _ in 0..args.steps_per_cycle {
                let Some(next) = r.route.pop_front() else { break };
                r.at = next;
                lidar.scan(truth, &mut r.local, next);
                r.dirty.extend(tiles_around(&frame, next.row, next.col, scan_radius));
            }
        }
        let packed: Vec<Vec<(u32, u32, Vec<u8>)>> = robots
            .iter_mut()
            .map(|r| {
                std::mem::take(&mut r.dirty).into_iter().map(|(tx, ty)| (tx, ty, pack_tile(&r.local, tx, ty))).collect()
            })
            .collect();
        let cycle_t0 = Instant::now();
        let mut lap = Instant::now();
        let mut stage = 0;
        let mut mark = |stage: &mut usize, lap: &mut Instant| {
            times[*stage].push(ms(*lap));
            *stage += 1;
            *lap = Instant::now();
        };
        // merge, as the coordinator merges a tile
        for (tx, ty, bytes) in packed.iter().flatten() {
            let (w, h) = frame.tile_size(*tx, *ty);
            let states = unpack_cells(bytes, (w * h) as usize).context("a tile packed here did not unpack")?;
            let cells: Vec<Cell> = states.into_iter().map(from_wire).collect();
            p2x_core::grid::merge::merge_block(&mut merged, ty * TILE_CELLS, tx * TILE_CELLS, w, h, &cells);
            tiles_merged += 1;
        }
        mark(&mut stage, &mut lap);
        let blocks: Vec<(u32, u32, u32, u32)> = packed
            .iter()
            .flatten()
            .map(|&(tx, ty, _)| {
                let (w, h) = frame.tile_size(tx, ty);
                (ty * TILE_CELLS, tx * TILE_CELLS, w, h)
            })
            .collect();
        frontier_set.update_blocks(&merged, &blocks);
        let frontier = frontier_set.cells();
        let clusters = match kept_clusters.take() {
            Some(last) => last.updated(&merged, &frontier),
            None => FrontierClusters::new(&merged, &frontier, plan.frontier.link_cells, plan.frontier.max_extent_cells),
        };
        mark(&mut stage, &mut lap);
        let seg = match segmenter.as_mut() {
            Some(kept) => kept.update_blocks(&merged, &blocks),
            None => segmenter.insert(IncrementalSegmentation::new(&merged, &seg_params)).segmentation(),
        };
        mark(&mut stage, &mut lap);
        let graph = RoomGraph::build(&merged, seg, &frontier);
        mark(&mut stage, &mut lap);
        for r in &robots {
            if let Some(room) = room_of(seg, &merged, r.at) {
                std::hint::black_box(graph.visit_order(room, &solver));
            }
        }
        mark(&mut stage, &mut lap);
        let mut changed = false;
        for r in &mut robots {
            let Some(goal) = r.goal else { continue };
            let seen = !is_frontier_with(&merged, goal, ignore);
            if seen || r.route.is_empty() {
                if !seen {
                    // standing on a goal that stays a frontier: never again
                    blacklist.push(BlacklistDisc { centre: goal, radius_cells: BLACKLIST_RADIUS_M / res });
                }
                r.goal = None;
                r.route.clear();
                changed = true;
            }
        }
        mark(&mut stage, &mut lap);
        let planning = robots.iter().any(|r| r.goal.is_none() && (!r.done || changed));
        let mut pass = match prediction.as_mut().filter(|_| planning) {
            Some(prediction) => {
                let spec = kind.pass_spec(&options);
                SharedPass::predict(&merged, &frontier, &blacklist, &plan, prediction, &spec)
            }
            None => SharedPass::default(),
        };
        mark(&mut stage, &mut lap);
        if planning && args.room_allocation {
            let at: Vec<CellPos> = robots.iter().map(|r| r.goal.unwrap_or(r.at)).collect();
            pass.allocate(&merged, &frontier, &blacklist, &guidance.segment, &at, &solver);
        }
        mark(&mut stage, &mut lap);
        if planning {
            costs.refresh(&merged, None);
        }
        // as the coordinator: the pass's clusters, and its free components
        // for a strategy that looks at the nearest clusters only
        let nearest = planning && robots.iter().any(|r| r.strategy.nearest_only().is_some());
        let components = nearest.then(|| p2x_core::nav::free_components(&merged).0);
        let shared = PlanContext {
            components: components.as_deref(),
            clusters: Some(&clusters),
            ..pass.context(&frontier, Some(&costs))
        };
        for k in 0..robots.len() {
            let ctx = PlanContext { allotted: pass.allotment(k), ..shared };
            if robots[k].goal.is_some() || (robots[k].done && !changed) || merged.get(robots[k].at) != Some(Cell::Free)
            {
                continue;
            }
            let claimed: Vec<CellPos> =
                robots.iter().enumerate().filter(|&(j, _)| j != k).filter_map(|(_, r)| r.goal).collect();
            let r = &mut robots[k];
            loop {
                let seed = p2x_core::rng::mix_seed(&[args.seed ^ ((k as u64) << 32), r.decisions]);
                r.decisions += 1;
                decisions += 1;
                let outcome =
                    plan_robot_in(&merged, &ctx, r.at, &claimed, &blacklist, r.strategy.as_mut(), &plan, seed);
                match outcome {
                    PlanOutcome::Goal(choice) => {
                        r.goal = Some(choice.target);
                        r.route = choice.route.into_iter().skip(1).collect();
                        r.done = false;
                    }
                    PlanOutcome::NoPath(t) => {
                        blacklist.push(BlacklistDisc { centre: t, radius_cells: BLACKLIST_RADIUS_M / res });
                        continue;
                    }
                    PlanOutcome::Done => r.done = true,
                }
                break;
            }
        }
        mark(&mut stage, &mut lap);
        kept_clusters = Some(clusters);
        totals.push(ms(cycle_t0));
        progress.inc(&format!("cycle {} ms", totals.last().map_or(0, |t| t.round() as u64)));
        if robots.iter().all(|r| r.goal.is_none() && r.done) {
            explored = true;
            eprintln!("the floor is explored after {} cycles", cycle + 1);
            break;
        }
    }
    let counts = RunCounts {
        cycles: totals.len(),
        decisions,
        tiles_merged,
        explored,
        known_cells: merged.len() - merged.count(Cell::Unknown),
        prediction_windows: prediction.as_ref().map_or((0, 0), |p| (p.windows, p.inferred)),
    };
    let stages: StageSamples = STAGES.iter().map(|s| s.to_string()).zip(times).collect();
    let report = CycleReport::of(args, world, kind, CycleEngine::Scripted, counts, &stages, &totals);
    Ok((report, stages, totals))
}

/// Print the stage table, and write the JSON file and the HTML report asked for.
fn emit(args: &BenchCycleArgs, report: &CycleReport, stages: &StageSamples, totals: &[f64]) -> Result<()> {
    println!("{:<14} {:>9} {:>9} {:>9} {:>9}", "stage", "p50 ms", "p99 ms", "max ms", "mean ms");
    for s in report.stages.iter().chain([&report.cycle]) {
        println!("{:<14} {:>9.2} {:>9.2} {:>9.2} {:>9.2}", s.stage, s.p50_ms, s.p99_ms, s.max_ms, s.mean_ms);
    }
    println!(
        "{} cycles, {} decisions, {} tiles merged, {:.0} m² known{} ({} engine)",
        report.cycles,
        report.decisions,
        report.tiles_merged,
        report.known_m2,
        if report.explored { ", explored" } else { "" },
        report.engine
    );
    if report.prediction_windows > 0 {
        println!("{} prediction windows, {} through the model", report.prediction_windows, report.inferred_windows);
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = &args.report {
        let command = std::env::args().collect::<Vec<_>>().join(" ");
        let about = format!(
            "{} ({}×{} cells, {:.0} m²), {} robots, {}, {} engine: {} cycles, {} decisions",
            report.floor,
            report.width_cells,
            report.height_cells,
            report.area_m2,
            report.robots,
            report.strategy,
            report.engine,
            report.cycles,
            report.decisions
        );
        let stages: Vec<crate::report::perf::StageTimes> =
            stages.iter().map(|(stage, v)| crate::report::perf::StageTimes { stage, samples_ms: v }).collect();
        let path = crate::report::perf::write_cycle(dir, &command, &about, &stages, totals)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
