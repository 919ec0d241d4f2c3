//! The in-process mission runner: one robot, one strategy, one world.
//!
//! As in the paper: the robot scans, chooses a goal, moves cell by cell along
//! its shortest path on the known map and scans at every cell. It decides
//! again as soon as its goal stops being a frontier (which includes reaching
//! it). The mission ends when no reachable frontier is left. Goals that are
//! reached but stay frontiers are blacklisted with a radius, and a step cap
//! ends a run that still goes wrong (reported, never hidden).
//!
//! A strategy that plans beyond the frontier gives a [`Viewpoint`] plan
//! instead: the robot follows its route through cells *as they are observed
//! free* ([`follow_plan`]), and decides again when the viewpoint is reached,
//! when everything it was for has been seen, or at once when the next cell
//! of the route is still unknown or turns out blocked ([`Replans`] counts
//! each cause). A plan whose first step cannot be taken is driven as its
//! cluster goal instead, so every decision moves the robot or clears a goal.

use std::time::Instant;

use p2x_core::fleet::{plan_robot, PlanOutcome, PlanParams};
use p2x_core::frontier::is_frontier_with;
use p2x_core::nav::{path_length_m, reachable_mask};
use p2x_core::plan::{BlacklistDisc, FrontierParams, Strategy, Viewpoint};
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
    /// Why each decision's goal ended.
    pub replans: Replans,
}

/// Why goals ended, one count per decision that moved on: the reasons a
/// [`Viewpoint`] plan ends, and `cleared` for a cluster goal that stopped
/// being a frontier (or was reached).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Replans {
    /// The plan's viewpoint was reached.
    pub reached: u64,
    /// Everything the viewpoint was for had been seen on the way.
    pub seen: u64,
    /// The next cell of the route was observed not free.
    pub blocked: u64,
    /// The next cell of the route was still unknown.
    pub unknown: u64,
    /// A cluster goal stopped being a frontier.
    pub cleared: u64,
}

/// How following a [`Viewpoint`] plan ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanEnd {
    /// At the viewpoint.
    Reached,
    /// Every target observed on the way.
    Seen,
    /// The next cell is observed occupied.
    Blocked,
    /// The next cell is not observed yet.
    Unknown,
    /// The step budget ran out.
    Budget,
}

/// Whether a plan's targets are all observed (`p2x_core::plan::targets_seen`,
/// shared with the in-process fleet, the oracle, the agent and the coordinator).
pub use p2x_core::plan::targets_seen;

/// Follow `plan`'s route from its first cell (the robot's), stepping onto a
/// cell only when `observed` shows it free, calling `step` after every move
/// (which moves the robot and updates `observed`) until the plan ends, at
/// most `budget` moves. Returns how it ended and the moves made.
pub fn follow_plan(
    plan: &Viewpoint,
    observed: &mut Grid,
    budget: usize,
    step: &mut dyn FnMut(CellPos, &mut Grid),
) -> (PlanEnd, usize) {
    let mut moves = 0;
    for &next in plan.route.iter().skip(1) {
        if moves >= budget {
            return (PlanEnd::Budget, moves);
        }
        match observed.get(next) {
            Some(Cell::Free) => {}
            Some(Cell::Unknown) => return (PlanEnd::Unknown, moves),
            _ => return (PlanEnd::Blocked, moves),
        }
        step(next, observed);
        moves += 1;
        if targets_seen(observed, &plan.targets) {
            return (PlanEnd::Seen, moves);
        }
    }
    (PlanEnd::Reached, moves)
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
    let mut replans = Replans::default();
    let outcome = loop {
        if path.len() > step_cap {
            break Outcome::StepCap;
        }
        let tp = Instant::now();
        let seed = p2x_core::rng::mix_seed(&[config.seed, decisions as u64]);
        let outcome = plan_robot(&observed, robot, &[], &blacklist, strategy, &config.plan_params(), seed);
        plan_times_s.push(tp.elapsed().as_secs_f64());
        decisions += 1;
        let (goal, route, viewpoint) = match outcome {
            PlanOutcome::Goal(choice) => (choice.target, choice.route, choice.viewpoint),
            PlanOutcome::NoPath(target) => {
                // chosen but no path: should not happen, never loop on it
                blacklist.push(BlacklistDisc { centre: target, radius_cells: config.blacklist_radius_m / res });
                continue;
            }
            PlanOutcome::Done => break Outcome::Complete,
        };
        // a plan beyond the frontier, through cells as they are observed free
        // (on the map itself: a grown map is not what the plan was made on)
        let followed = viewpoint.filter(|_| config.robot_radius_m <= 0.0).map(|plan| {
            let budget = (step_cap + 1).saturating_sub(path.len());
            follow_plan(&plan, &mut observed, budget, &mut |next, observed| {
                robot = next;
                path.push(next);
                known += lidar.scan(truth, observed, robot);
                curve.step(robot, known);
            })
        });
        *match followed.map(|(end, _)| end) {
            Some(PlanEnd::Reached) => &mut replans.reached,
            Some(PlanEnd::Seen) => &mut replans.seen,
            Some(PlanEnd::Blocked) => &mut replans.blocked,
            Some(PlanEnd::Unknown) => &mut replans.unknown,
            Some(PlanEnd::Budget) | None => &mut replans.cleared,
        } += 1;
        if followed.is_none_or(|(_, moves)| moves == 0) {
            // a cluster goal, or a plan that could not take one step: drive to the cluster
            let mut state = DriveState {
                robot: &mut robot,
                path: &mut path,
                known: &mut known,
                curve: &mut curve,
                observed: &mut observed,
                blacklist: &mut blacklist,
            };
            drive_to_cluster(&mut state, truth, &lidar, goal, &route, config, step_cap);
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
        replans,
    }
}

/// What driving to a goal moves and updates.
struct DriveState<'a> {
    robot: &'a mut CellPos,
    path: &'a mut Vec<CellPos>,
    known: &'a mut usize,
    curve: &'a mut ExploredCurve,
    observed: &'a mut Grid,
    blacklist: &'a mut Vec<BlacklistDisc>,
}

/// Drive along `route` to the cluster goal `goal` until it stops being a
/// frontier (or the step cap); a goal reached that stays a frontier is
/// blacklisted.
fn drive_to_cluster(
    s: &mut DriveState<'_>,
    truth: &Grid,
    lidar: &Lidar,
    goal: CellPos,
    route: &[CellPos],
    config: &MissionConfig,
    step_cap: usize,
) {
    let ignore = config.frontier.ignore_wall_holes;
    for &next in route.iter().skip(1) {
        *s.robot = next;
        s.path.push(next);
        *s.known += lidar.scan(truth, s.observed, next);
        s.curve.step(next, *s.known);
        if !is_frontier_with(s.observed, goal, ignore) || s.path.len() > step_cap {
            break;
        }
    }
    if is_frontier_with(s.observed, goal, ignore) && *s.robot == goal {
        s.blacklist
            .push(BlacklistDisc { centre: goal, radius_cells: config.blacklist_radius_m / truth.resolution_m() });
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

    proptest::proptest! {
        /// On random worlds with random plans (routes through any cells,
        /// random targets), the robot steps only onto neighbouring cells its
        /// map shows free at that moment, and the plan ends for the reason
        /// it gives.
        #[test]
        fn a_plan_is_followed_only_through_cells_observed_free(seed in 0u64..1_000_000) {
            let mut rng = p2x_core::rng::SplitMix64::new(seed);
            let (w, h) = (24u32, 18u32);
            let cells = (0..w * h).map(|_| if rng.below(4) == 0 { Cell::Occupied } else { Cell::Free }).collect();
            let mut truth = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let start = CellPos::new(9, 12);
            truth.set(start, Cell::Free);
            let lidar = Lidar::new(LidarConfig { range_m: 1.0 + rng.unit_f64() * 2.0, rays: 90 }, 0.2);
            let mut observed = blank_like(&truth);
            lidar.scan(&truth, &mut observed, start);
            let mut route = vec![start];
            for _ in 0..rng.below(40) {
                let p = route[route.len() - 1];
                let (dr, dc) = p2x_core::grid::NEIGHBOURS_8[rng.below(8) as usize];
                let (r, c) = (i64::from(p.row) + dr, i64::from(p.col) + dc);
                if truth.contains(r, c) {
                    route.push(CellPos::new(r as u32, c as u32));
                }
            }
            let targets = (0..rng.below(5)).map(|_| rng.below(u64::from(w * h)) as u32).collect();
            let plan = Viewpoint { cell: route[route.len() - 1], route: route.clone(), targets };
            let mut at = start;
            let (end, moves) = follow_plan(&plan, &mut observed, 1000, &mut |next, observed| {
                assert_eq!(observed.get(next), Some(Cell::Free), "stepped onto {next:?}, not observed free");
                assert!(p2x_core::nav::adjacent(at, next));
                at = next;
                lidar.scan(&truth, observed, next);
            });
            proptest::prop_assert_eq!(at, route[moves]);
            match end {
                PlanEnd::Reached => proptest::prop_assert_eq!(moves, route.len() - 1),
                PlanEnd::Blocked => proptest::prop_assert!(matches!(observed.get(route[moves + 1]), Some(Cell::Occupied))),
                PlanEnd::Unknown => proptest::prop_assert_eq!(observed.get(route[moves + 1]), Some(Cell::Unknown)),
                PlanEnd::Seen => proptest::prop_assert!(plan.targets.iter().all(|&i| observed.cells()[i as usize] != Cell::Unknown)),
                PlanEnd::Budget => proptest::prop_assert!(false, "a budget of 1000 moves"),
            }
        }
    }

    /// The mission runner as it was before plans (every goal a cluster,
    /// driven until it stops being a frontier): the reference today's
    /// strategies are checked against. Returns the path.
    fn cluster_only_mission(
        truth: &Grid,
        start: CellPos,
        strategy: &mut dyn Strategy,
        config: &MissionConfig,
    ) -> Vec<CellPos> {
        let lidar = Lidar::new(config.lidar, truth.resolution_m());
        let mut observed = blank_like(truth);
        let mut path = vec![start];
        let mut robot = start;
        lidar.scan(truth, &mut observed, robot);
        let mut blacklist: Vec<BlacklistDisc> = Vec::new();
        let ignore = config.frontier.ignore_wall_holes;
        for decisions in 0u64.. {
            assert!(path.len() < 100_000, "runaway reference mission");
            let seed = p2x_core::rng::mix_seed(&[config.seed, decisions]);
            let (goal, route) =
                match plan_robot(&observed, robot, &[], &blacklist, strategy, &config.plan_params(), seed) {
                    PlanOutcome::Goal(choice) => (choice.target, choice.route),
                    PlanOutcome::NoPath(target) => {
                        blacklist.push(BlacklistDisc { centre: target, radius_cells: config.blacklist_radius_m / 0.2 });
                        continue;
                    }
                    PlanOutcome::Done => break,
                };
            for &next in &route[1..] {
                robot = next;
                path.push(next);
                lidar.scan(truth, &mut observed, robot);
                if !is_frontier_with(&observed, goal, ignore) {
                    break;
                }
            }
            if is_frontier_with(&observed, goal, ignore) && robot == goal {
                blacklist.push(BlacklistDisc { centre: goal, radius_cells: config.blacklist_radius_m / 0.2 });
            }
        }
        path
    }

    #[test]
    fn strategies_that_pick_clusters_drive_as_before_plans() {
        let building = crate::generate::generate_building(&crate::generate::BuildingParams::sized(30.0, 20.0), 3);
        let start =
            (0..building.len()).map(|i| building.pos(i)).find(|&p| building.get(p) == Some(Cell::Free)).unwrap();
        let worlds = [(office(), CellPos::new(2, 2)), (building, start)];
        for (truth, start) in &worlds {
            let cfg = MissionConfig { lidar: LidarConfig { range_m: 4.0, rays: 180 }, seed: 5, ..Default::default() };
            let strategies: Vec<fn() -> Box<dyn Strategy>> =
                vec![|| Box::new(Nearest), || Box::new(Nbv::default()), || Box::new(FrontierTsp::default())];
            for make in strategies {
                let now = run_mission(truth, *start, make().as_mut(), &cfg, &mut |_| {});
                let before = cluster_only_mission(truth, *start, make().as_mut(), &cfg);
                assert_eq!(now.path, before, "{}", make().name());
                assert_eq!(now.replans.cleared as usize, now.decisions - 1, "every goal a cluster");
            }
        }
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
