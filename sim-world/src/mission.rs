//! The in-process mission runner: one robot, one strategy, one world.
//!
//! As in the paper: the robot scans, chooses a goal, moves cell by cell along
//! its shortest path on the known map and scans at every cell. It decides
//! again as soon as its goal stops being a frontier (which includes reaching
//! it). The mission ends when no reachable frontier is left. Goals that are
//! reached but stay frontiers are blacklisted with a radius, and a step cap
//! ends a run that still goes wrong (reported, never hidden).

use std::time::Instant;

use p2x_core::fleet::{plan_robot, PlanOutcome, PlanParams};
use p2x_core::frontier::is_frontier_with;
use p2x_core::nav::{path_length_m, reachable_mask};
use p2x_core::plan::{BlacklistDisc, FrontierParams, Strategy};
use p2x_core::{Cell, CellPos, Grid};
use serde::Serialize;

use crate::lidar::{Lidar, LidarConfig};

/// Mission settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionConfig {
    /// The simulated sensor.
    pub lidar: LidarConfig,
    /// Frontier clustering.
    pub frontier: FrontierParams,
    /// Radius (m) blacklisted around a goal that could not be resolved.
    pub blacklist_radius_m: f64,
    /// Moves allowed, as a multiple of the ground truth's free cells (at least 10 000).
    pub step_cap_per_free_cell: f64,
    /// Seed handed to the strategy (mixed with the decision number).
    pub seed: u64,
    /// Robot radius (m): planning uses the observed map with obstacles grown
    /// by it. 0 (the paper's setting) plans on the observed map itself.
    pub robot_radius_m: f64,
}

impl MissionConfig {
    /// The planning settings of one decision (claims apply to fleets only).
    pub fn plan_params(&self) -> PlanParams {
        PlanParams { frontier: self.frontier, robot_radius_m: self.robot_radius_m, ..PlanParams::default() }
    }
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            lidar: LidarConfig::default(),
            frontier: FrontierParams::default(),
            blacklist_radius_m: 0.6,
            step_cap_per_free_cell: 20.0,
            seed: 0,
            robot_radius_m: 0.0,
        }
    }
}

/// How a mission ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// No reachable frontier left.
    Complete,
    /// The step cap was hit: a failure.
    StepCap,
}

/// Everything measured in one mission.
#[derive(Debug, Clone)]
pub struct MissionResult {
    /// How it ended.
    pub outcome: Outcome,
    /// Total path length (m).
    pub path_length_m: f64,
    /// Share of the ground-truth free area reachable from the start that was observed.
    pub coverage: f64,
    /// Reachable free area from the start (m²).
    pub reachable_free_m2: f64,
    /// Goal decisions taken.
    pub decisions: usize,
    /// Planning time of every decision (s).
    pub plan_times_s: Vec<f64>,
    /// Wall time of the whole mission (s).
    pub wall_s: f64,
    /// Goals blacklisted.
    pub blacklisted: usize,
    /// Every cell the robot occupied, in order.
    pub path: Vec<CellPos>,
    /// The robot's final map.
    pub observed: Grid,
}

impl MissionResult {
    /// Median planning time per decision (s), 0 when there was none.
    pub fn plan_median_s(&self) -> f64 {
        median(&self.plan_times_s)
    }
    /// Longest planning time of a decision (s).
    pub fn plan_max_s(&self) -> f64 {
        self.plan_times_s.iter().copied().fold(0.0, f64::max)
    }
}

/// Median of a slice (0 for an empty one).
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// An all-unknown map with the size and frame of `truth`: a robot's map before its first scan.
pub fn blank_like(truth: &Grid) -> Grid {
    let mut g = truth.clone();
    g.cells_mut().fill(Cell::Unknown);
    g
}

/// Observed share of the reachable free ground truth.
pub fn coverage(truth: &Grid, observed: &Grid, reachable: &[bool]) -> f64 {
    let total = reachable.iter().filter(|&&r| r).count();
    if total == 0 {
        return 0.0;
    }
    let seen = reachable.iter().zip(observed.cells()).filter(|(&r, &o)| r && o != Cell::Unknown).count();
    debug_assert_eq!(truth.len(), observed.len());
    seen as f64 / total as f64
}

/// A progress report, sent after every decision.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Decisions so far.
    pub decisions: usize,
    /// Path so far (m).
    pub path_length_m: f64,
    /// Free cells observed so far.
    pub known_free_cells: usize,
    /// Free ground-truth cells reachable from the start.
    pub reachable_cells: usize,
}

/// Run one mission from `start` (a free ground-truth cell).
pub fn run_mission(
    truth: &Grid,
    start: CellPos,
    strategy: &mut dyn Strategy,
    config: &MissionConfig,
    progress: &mut dyn FnMut(Progress),
) -> MissionResult {
    let t0 = Instant::now();
    let res = truth.resolution_m();
    let lidar = Lidar::new(config.lidar, res);
    let mut observed = blank_like(truth);
    let reachable = reachable_mask(truth, start);
    let reachable_cells = reachable.iter().filter(|&&r| r).count();
    let step_cap = ((truth.count(Cell::Free) as f64 * config.step_cap_per_free_cell) as usize).max(10_000);
    let mut path = vec![start];
    let mut robot = start;
    let mut known = lidar.scan(truth, &mut observed, robot);
    let mut blacklist: Vec<BlacklistDisc> = Vec::new();
    let mut plan_times_s = Vec::new();
    let mut decisions = 0usize;
    let outcome = loop {
        if path.len() > step_cap {
            break Outcome::StepCap;
        }
        let tp = Instant::now();
        let seed = p2x_core::rng::mix_seed(&[config.seed, decisions as u64]);
        let outcome = plan_robot(&observed, robot, &[], &blacklist, strategy, &config.plan_params(), seed);
        plan_times_s.push(tp.elapsed().as_secs_f64());
        decisions += 1;
        let (goal, route) = match outcome {
            PlanOutcome::Goal(choice) => (choice.target, choice.route),
            PlanOutcome::NoPath(target) => {
                // chosen but no path: should not happen, never loop on it
                blacklist.push(BlacklistDisc { centre: target, radius_cells: config.blacklist_radius_m / res });
                continue;
            }
            PlanOutcome::Done => break Outcome::Complete,
        };
        for &next in &route[1..] {
            robot = next;
            path.push(next);
            known += lidar.scan(truth, &mut observed, robot);
            if !is_frontier_with(&observed, goal, config.frontier.ignore_wall_holes) || path.len() > step_cap {
                break;
            }
        }
        if is_frontier_with(&observed, goal, config.frontier.ignore_wall_holes) && robot == goal {
            blacklist.push(BlacklistDisc { centre: goal, radius_cells: config.blacklist_radius_m / res });
        }
        progress(Progress {
            decisions,
            path_length_m: path_length_m(&path, res),
            known_free_cells: known,
            reachable_cells,
        });
    };
    let cov = coverage(truth, &observed, &reachable);
    MissionResult {
        outcome,
        path_length_m: path_length_m(&path, res),
        coverage: cov,
        reachable_free_m2: reachable_cells as f64 * res * res,
        decisions,
        plan_times_s,
        wall_s: t0.elapsed().as_secs_f64(),
        blacklisted: blacklist.len(),
        path,
        observed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_core::explore::{FrontierTsp, Nbv, Nearest};

    fn office() -> Grid {
        Grid::from_ascii(
            "
            ????????????????????????
            ?######################?
            ?#.........#..........#?
            ?#.........#..........#?
            ?#.....................#
            ?#.........#..........#?
            ?###.#######..........#?
            ?#.........#..........#?
            ?#.........#####.######?
            ?#....##..............#?
            ?#....##..............#?
            ?######################?
            ????????????????????????",
            0.2,
        )
        .unwrap()
    }

    #[test]
    fn every_strategy_explores_the_whole_office() {
        let truth = office();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 2.0, rays: 360 }, ..Default::default() };
        let strategies: Vec<Box<dyn Strategy>> =
            vec![Box::new(Nearest), Box::new(Nbv::default()), Box::new(FrontierTsp::default())];
        for mut s in strategies {
            let r = run_mission(&truth, CellPos::new(2, 2), s.as_mut(), &cfg, &mut |_| {});
            assert_eq!(r.outcome, Outcome::Complete, "{}", s.name());
            assert!(r.coverage > 0.999, "{}: coverage {}", s.name(), r.coverage);
            assert!(r.path_length_m > 2.0 && r.path_length_m < 40.0, "{}: {}", s.name(), r.path_length_m);
            assert!(r.path.windows(2).all(|p| p2x_core::nav::adjacent(p[0], p[1])));
            // the robot never stood on a non-free cell
            assert!(r.path.iter().all(|&p| truth.get(p) == Some(Cell::Free)));
        }
    }

    #[test]
    fn a_robot_radius_keeps_the_path_off_the_walls() {
        let truth = office();
        let cfg =
            MissionConfig { lidar: LidarConfig { range_m: 2.0, rays: 360 }, robot_radius_m: 0.2, ..Default::default() };
        let r = run_mission(&truth, CellPos::new(3, 3), &mut Nearest, &cfg, &mut |_| {});
        assert_eq!(r.outcome, Outcome::Complete);
        let inflated = truth.inflated(0.2);
        let off_wall = r.path.iter().skip(1).filter(|&&p| inflated.get(p) == Some(Cell::Free)).count();
        assert_eq!(off_wall, r.path.len() - 1, "every move keeps 0.2 m from obstacles");
    }

    #[test]
    fn missions_are_deterministic() {
        let truth = office();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 2.0, rays: 180 }, ..Default::default() };
        let a = run_mission(&truth, CellPos::new(2, 2), &mut FrontierTsp::default(), &cfg, &mut |_| {});
        let b = run_mission(&truth, CellPos::new(2, 2), &mut FrontierTsp::default(), &cfg, &mut |_| {});
        assert_eq!(a.path, b.path);
        assert_eq!(a.observed, b.observed);
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
