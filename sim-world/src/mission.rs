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
    /// Explored free area (m²) against path length (m), sampled along the
    /// path: `[path_m, explored_m2]` (see [`ExploredCurve`]).
    pub explored_curve: Vec<[f64; 2]>,
}

/// Most samples an [`ExploredCurve`] keeps.
pub const CURVE_POINTS: usize = 512;

/// Explored free area sampled along a path, every metre at first; when
/// [`CURVE_POINTS`] samples are reached every other one is dropped and the
/// spacing doubles, so a long path keeps 256–512 evenly spaced samples. The
/// first sample is at 0 m and the last at the path's end.
#[derive(Debug, Clone)]
pub struct ExploredCurve {
    resolution_m: f64,
    step_m: f64,
    next_m: f64,
    length_m: f64,
    at: CellPos,
    points: Vec<[f64; 2]>,
}

impl ExploredCurve {
    /// A curve starting at `start` with `known_free_cells` already seen.
    pub fn new(resolution_m: f64, start: CellPos, known_free_cells: usize) -> Self {
        let cell_m2 = resolution_m * resolution_m;
        Self {
            resolution_m,
            step_m: 1.0,
            next_m: 1.0,
            length_m: 0.0,
            at: start,
            points: vec![[0.0, known_free_cells as f64 * cell_m2]],
        }
    }

    /// The robot moved to the neighbouring cell `to` and has seen
    /// `known_free_cells` free cells in all.
    pub fn step(&mut self, to: CellPos, known_free_cells: usize) {
        self.length_m += path_length_m(&[self.at, to], self.resolution_m);
        self.at = to;
        if self.length_m >= self.next_m {
            self.points.push([self.length_m, known_free_cells as f64 * self.resolution_m * self.resolution_m]);
            self.next_m = self.length_m + self.step_m;
            if self.points.len() >= CURVE_POINTS {
                let kept: Vec<[f64; 2]> = self.points.iter().step_by(2).copied().collect();
                self.points = kept;
                self.step_m *= 2.0;
            }
        }
    }

    /// The samples, ending at the path's end with `known_free_cells` seen.
    pub fn finish(mut self, known_free_cells: usize) -> Vec<[f64; 2]> {
        let end = [self.length_m, known_free_cells as f64 * self.resolution_m * self.resolution_m];
        if self.points.last() != Some(&end) {
            if self.points.last().is_some_and(|p| p[0] == end[0]) {
                self.points.pop();
            }
            self.points.push(end);
        }
        self.points
    }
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
    let mut curve = ExploredCurve::new(res, robot, known);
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
            curve.step(robot, known);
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
        explored_curve: curve.finish(known),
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
    fn the_explored_curve_rises_along_the_path_to_what_was_seen() {
        let truth = office();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 2.0, rays: 360 }, ..Default::default() };
        let r = run_mission(&truth, CellPos::new(2, 2), &mut Nearest, &cfg, &mut |_| {});
        let c = &r.explored_curve;
        assert_eq!(c[0][0], 0.0);
        assert!((c[c.len() - 1][0] - r.path_length_m).abs() < 1e-6, "{c:?}");
        assert!(c.windows(2).all(|w| w[1][0] > w[0][0] && w[1][1] >= w[0][1]), "{c:?}");
        let seen_m2 = r.observed.count(Cell::Free) as f64 * 0.04;
        assert!((c[c.len() - 1][1] - seen_m2).abs() < 1e-9, "{} vs {seen_m2}", c[c.len() - 1][1]);
    }

    #[test]
    fn a_long_curve_keeps_at_most_its_sample_budget() {
        let mut c = ExploredCurve::new(1.0, CellPos::new(0, 0), 0);
        for k in 1..=5000u32 {
            c.step(CellPos::new(0, k), k as usize);
        }
        let points = c.finish(5000);
        assert!(points.len() <= CURVE_POINTS && points.len() >= CURVE_POINTS / 2, "{}", points.len());
        assert_eq!(points[points.len() - 1], [5000.0, 5000.0]);
        let gaps: Vec<f64> = points.windows(2).map(|w| w[1][0] - w[0][0]).collect();
        assert!(gaps.iter().all(|&g| g > 0.0 && g <= 16.0), "{gaps:?}");
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
