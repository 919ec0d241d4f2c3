//! A whole fleet mission in one thread on a fake clock: the coordinator's
//! state machine ([`Coordinator::step`]) and one simulated agent's
//! ([`Agent::step`]) per robot, their messages handed over in memory. The
//! decisions are the daemon's own (same code, same timers), without the
//! transport and without waiting: `p2x fleet-bench` measures the fleet gain
//! with it, and the run is deterministic.

use std::time::{Duration, Instant};

use crate::error::{CoordError, Result};
use p2x_agent::{Agent, AgentConfig, AgentEvent};
use p2x_core::nav::reachable_mask;
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::Route;
use p2x_protocol::msg::Envelope;
use p2x_sim::mission::coverage;

use crate::coord::{Coordinator, CoordinatorConfig, CoordinatorReport, Event, Outputs};

/// How the fake clock runs.
#[derive(Debug, Clone, Copy)]
pub struct Lockstep {
    /// Fake time per tick (s); every robot moves one cell a tick.
    pub tick_s: f64,
    /// Give up after this much fake time (s).
    pub max_time_s: f64,
}

/// What a lockstep mission did.
#[derive(Debug, Clone)]
pub struct LockstepResult {
    /// The coordinator declared exploration finished.
    pub finished: bool,
    /// Each robot's path (m).
    pub path_m: Vec<f64>,
    /// The longest path (m).
    pub makespan_m: f64,
    /// Observed share of the reachable free ground truth (merged map).
    pub coverage: f64,
    /// Coordinator decisions.
    pub decisions: usize,
    /// Fake time at the end (s).
    pub mission_s: f64,
    /// What the coordinator measured (its stage times on the wall clock).
    pub report: CoordinatorReport,
    /// The longest path so far (m) when the merged map first covered each
    /// share of [`MILESTONES`] of the reachable free ground truth (`None`
    /// where it never did), sampled every 10 m of a robot's travel: how fast
    /// the fleet explores, not only when it ends.
    pub milestones_m: [Option<f64>; MILESTONES.len()],
}

/// The coverage shares [`LockstepResult::milestones_m`] is measured at.
pub const MILESTONES: [f64; 3] = [0.5, 0.9, 0.99];

/// Ticks between two coverage samples of the milestones (one robot cell a
/// tick: 10 m at 0.2 m cells).
const SAMPLE_TICKS: u64 = 50;

/// Run robots from `starts` on `truth` under a coordinator with `config`
/// (its `expect_robots` is set to the fleet size, so the first plan sees
/// every robot, and its `truth` to the world, for the ground-truth
/// predictor).
pub fn run_lockstep(
    truth: &Grid,
    starts: &[CellPos],
    config: CoordinatorConfig,
    clock: Lockstep,
) -> Result<LockstepResult> {
    if starts.is_empty() || !(clock.tick_s > 0.0 && clock.tick_s.is_finite()) {
        return Err(CoordError::EmptyLockstep);
    }
    let t0 = Instant::now(); // the fake clock's origin; never read again
    let tick = Duration::from_secs_f64(clock.tick_s);
    let config = CoordinatorConfig { expect_robots: starts.len(), truth: Some(truth.clone().into()), ..config };
    let mut c = Coordinator::new(config, 1, t0);
    let mut agents: Vec<Option<Agent>> = Vec::new();
    for (k, &start) in starts.iter().enumerate() {
        let id = k as u32 + 1;
        let cfg = AgentConfig {
            id,
            name: format!("robot{id}"),
            step_hz: 1.0 / clock.tick_s,
            publish_hz: (1.0 / clock.tick_s).min(10.0),
            give_up_after_s: 0.0,
            ..AgentConfig::default()
        };
        agents.push(Some(Agent::simulated(&cfg, truth, start, t0)?));
    }
    let mut inbox: Vec<Vec<AgentEvent>> = starts.iter().map(|_| Vec::new()).collect();
    let mut paths = vec![0.0; starts.len()];
    let mut uplink: Vec<Envelope> = Vec::new();
    let mut now = t0;
    let mut stopped = false;
    let reachable = reachable_mask(truth, starts[0]);
    let mut milestones_m = [None; MILESTONES.len()];
    let mut ticks = 0u64;
    while !stopped && agents.iter().any(Option::is_some) && now - t0 < Duration::from_secs_f64(clock.max_time_s) {
        now += tick;
        for (k, slot) in agents.iter_mut().enumerate() {
            let Some(agent) = slot.as_mut() else { continue };
            for e in std::mem::take(&mut inbox[k]).into_iter().chain([AgentEvent::Tick]) {
                uplink.extend(agent.step(e, now)?.send);
            }
            if agent.is_done() {
                if let Some(agent) = slot.take() {
                    let (last, report) = agent.finish();
                    uplink.extend(last);
                    paths[k] = report.path_m;
                }
            }
        }
        for e in std::mem::take(&mut uplink) {
            deliver(c.step(Event::Message(e), now)?, &mut inbox);
        }
        let out = c.step(Event::Tick, now)?;
        stopped = out.stop;
        deliver(out, &mut inbox);
        ticks += 1;
        if ticks.is_multiple_of(SAMPLE_TICKS) && milestones_m.iter().any(Option::is_none) {
            let seen = c.merged().map_or(0.0, |m| coverage(truth, m, &reachable));
            let longest = agents.iter().flatten().map(Agent::path_m).chain(paths.iter().copied()).fold(0.0, f64::max);
            mark_milestones(&mut milestones_m, seen, longest);
        }
    }
    for (k, slot) in agents.iter_mut().enumerate() {
        if let Some(agent) = slot.take() {
            paths[k] = agent.finish().1.path_m;
        }
    }
    let report = c.into_report();
    let seen = report.merged.as_ref().map_or(0.0, |m| coverage(truth, m, &reachable));
    let makespan_m = paths.iter().copied().fold(0.0, f64::max);
    // a share first reached after the last sample is reached at the end
    mark_milestones(&mut milestones_m, seen, makespan_m);
    Ok(LockstepResult {
        finished: report.finished,
        makespan_m,
        path_m: paths,
        coverage: seen,
        decisions: report.decision_ms.len(),
        mission_s: (now - t0).as_secs_f64(),
        report,
        milestones_m,
    })
}

/// Each share of [`MILESTONES`] that `seen` covers and no earlier sample
/// did is reached at `longest_m`.
fn mark_milestones(milestones_m: &mut [Option<f64>], seen: f64, longest_m: f64) {
    for (slot, &share) in milestones_m.iter_mut().zip(&MILESTONES) {
        if slot.is_none() && seen >= share {
            *slot = Some(longest_m);
        }
    }
}

/// Hand the coordinator's messages to the agents: a downlink to its robot,
/// the status to every robot.
fn deliver(out: Outputs, inbox: &mut [Vec<AgentEvent>]) {
    for (route, e) in out.send {
        match route {
            Route::Downlink(id) => {
                if let Some(q) = inbox.get_mut((id as usize).wrapping_sub(1)) {
                    q.push(AgentEvent::Downlink(e));
                }
            }
            Route::Status => inbox.iter_mut().for_each(|q| q.push(AgentEvent::Status(e.clone()))),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lockstep_fleet_explores_everything_and_is_deterministic() {
        let truth = crate::coord::tests::two_rooms();
        let starts = [CellPos::new(2, 2), CellPos::new(3, 2)];
        let clock = Lockstep { tick_s: 0.05, max_time_s: 600.0 };
        let a = run_lockstep(&truth, &starts, CoordinatorConfig::default(), clock).unwrap();
        assert!(a.finished, "{a:?}");
        assert!(a.coverage > 0.999, "{a:?}");
        assert!(a.decisions >= 2 && a.path_m.iter().all(|&p| p > 0.0), "both robots worked: {a:?}");
        let at: Vec<f64> = a.milestones_m.iter().map(|m| m.expect("every share was covered")).collect();
        assert!(at.windows(2).all(|w| w[0] <= w[1]) && at[2] <= a.makespan_m + 1e-9, "{at:?} within {}", a.makespan_m);
        let b = run_lockstep(&truth, &starts, CoordinatorConfig::default(), clock).unwrap();
        assert_eq!(format!("{:?}", a.path_m), format!("{:?}", b.path_m), "the fake clock makes it repeatable");
        assert_eq!(a.milestones_m, b.milestones_m);
    }

    #[test]
    fn one_robot_follows_p2_tour_s_plans_through_the_coordinator_as_the_mission_runner_does() {
        use p2x_core::explore::registry::{PredictorSource, StrategyKind, StrategyOptions};
        use p2x_core::explore::tour::P2Tour;
        use p2x_core::predict::{GroundTruth, WINDOW_CELLS};
        use p2x_sim::generate::{generate_building, BuildingParams};
        use p2x_sim::mission::{run_mission, MissionConfig};
        let params = BuildingParams { clutter: None, ..BuildingParams::sized(30.0, 20.0) };
        let truth = generate_building(&params, 3);
        let start =
            (0..truth.len()).map(|i| truth.pos(i)).find(|&p| truth.get(p) == Some(p2x_core::Cell::Free)).unwrap();
        let mut tour = P2Tour::new(Box::new(GroundTruth::new(truth.clone(), WINDOW_CELLS)));
        let solo = run_mission(&truth, start, &mut tour, &MissionConfig::default(), &mut |_| {});
        assert!(solo.replans.seen + solo.replans.reached > 1, "the mission followed plans: {:?}", solo.replans);
        let options = StrategyOptions { predictor: Some(PredictorSource::GroundTruth), ..StrategyOptions::default() };
        let config = CoordinatorConfig { strategy: StrategyKind::P2Tour, options, ..CoordinatorConfig::default() };
        let clock = Lockstep { tick_s: 0.05, max_time_s: 3000.0 };
        let fleet = run_lockstep(&truth, &[start], config, clock).unwrap();
        assert!(fleet.finished && fleet.coverage > 0.999, "{fleet:?}");
        let plans = fleet.report.replans;
        assert_eq!((plans.seen, plans.reached), (solo.replans.seen, solo.replans.reached), "the same plans");
        assert!(
            (fleet.makespan_m - solo.path_length_m).abs() < 1e-6,
            "{} m against {} m",
            fleet.makespan_m,
            solo.path_length_m
        );
    }
}
