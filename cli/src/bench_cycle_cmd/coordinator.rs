//! `p2x bench-cycle --engine coordinator` (the default): the daemon's
//! [`p2x_daemon::coord::Coordinator`] stepped with one simulated agent per
//! robot on a fake clock ([`run_lockstep`]), a timer cycle every
//! `--steps-per-cycle` moves, at most `--cycles` of them. The stages are the
//! coordinator's own timings (wall clock): per timer cycle `merge` (the
//! tiles unpacked and merged since the last cycle), `frontiers`,
//! `segmentation`, `goal-check` and `assignment`; per planning pass
//! (timer or event driven) `pass` and its shared `prediction`; per robot
//! `decision`. The cycle is the whole timer cycle.

use anyhow::{Context, Result};
use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_core::fleet::PlanParams;
use p2x_core::{Cell, CellPos};
use p2x_daemon::coord::CoordinatorConfig;
use p2x_daemon::lockstep::{run_lockstep, Lockstep};
use p2x_sim::World;

use super::{BenchCycleArgs, CycleEngine, CycleReport, RunCounts, StageSamples};

/// Fake time per move (s): 0.2 m cells at 4 m/s, as `p2x fleet-bench`.
const TICK_S: f64 = 0.05;

/// The timer-cycle stages the coordinator times, in order.
const CYCLE_STAGES: [&str; 5] = ["merge", "frontiers", "segmentation", "goal-check", "assignment"];

/// Run the mission through the coordinator; its report, the stages'
/// samples and the cycle times (ms).
pub(super) fn run(
    args: &BenchCycleArgs,
    world: &World,
    starts: &[CellPos],
    kind: StrategyKind,
    options: StrategyOptions,
) -> Result<(CycleReport, StageSamples, Vec<f64>)> {
    let truth = &world.grid;
    let cycle_every_s = f64::from(args.steps_per_cycle) * TICK_S;
    let config = CoordinatorConfig {
        strategy: kind,
        options,
        plan: PlanParams { allocate_rooms: args.room_allocation, ..PlanParams::default() },
        seed: args.seed,
        cycle_every_s,
        ..CoordinatorConfig::default()
    };
    let clock = Lockstep { tick_s: TICK_S, max_time_s: f64::from(args.cycles) * cycle_every_s };
    let r = run_lockstep(truth, starts, config, clock).context("the lockstep mission")?;
    let report = r.report;
    let mut samples: StageSamples =
        CYCLE_STAGES.iter().map(|&s| (s.to_string(), report.stage_ms.get(s).cloned().unwrap_or_default())).collect();
    samples.push(("pass".into(), report.pass_ms.clone()));
    samples.push(("prediction".into(), report.pass_prediction_ms.clone()));
    samples.push(("decision".into(), report.decision_ms.clone()));
    let counts = RunCounts {
        cycles: report.cycle_ms.len(),
        decisions: report.decision_ms.len(),
        tiles_merged: report.tiles as usize,
        explored: report.finished,
        known_cells: report.merged.as_ref().map_or(0, |m| m.len() - m.count(Cell::Unknown)),
        prediction_windows: report.prediction_windows,
    };
    let out = CycleReport::of(args, world, kind, CycleEngine::Coordinator, counts, &samples, &report.cycle_ms);
    if report.finished {
        eprintln!("the floor is explored after {} cycles", out.cycles);
    }
    Ok((out, samples, report.cycle_ms))
}
