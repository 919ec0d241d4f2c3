//! The in-process fleet mission: several robots on one shared map, moving in
//! lockstep (one cell per robot per tick), each planned with
//! [`p2x_core::fleet::plan_robot`] while the others' goals are claimed — the
//! same decision the coordinator daemon takes, without the transport. A
//! plan beyond the frontier (`p2-tour` on a sure predictor) is followed as
//! the mission runner follows it ([`crate::mission::follow_plan`]): onto a
//! cell only once the shared map shows it free, until its viewpoint or its
//! targets are seen. Used to measure the fleet gain (makespan with N robots
//! against one).

use std::collections::VecDeque;

use p2x_core::explore::tour::TourParams;
use p2x_core::fleet::allocate::SplitRule;
use p2x_core::fleet::{plan_robot_in, PlanOutcome, PlanParams, SharedPass};
use p2x_core::frontier::clusters::cluster_frontiers;
use p2x_core::frontier::{frontier_cells_with, is_frontier_with};
use p2x_core::nav::{path_length_m, reachable_mask};
use p2x_core::plan::{in_blacklist, BlacklistDisc, PassSpec, PlanContext, Strategy};
use p2x_core::predict::Prediction;
use p2x_core::rooms::segment::SegmentParams;
use p2x_core::tsp::SolverOptions;
use p2x_core::{Cell, CellPos, Grid};

use crate::lidar::Lidar;
use crate::mission::{blank_like, coverage, targets_seen, MissionConfig, Outcome};

/// The outcome of a fleet mission.
#[derive(Debug, Clone)]
pub struct FleetResult {
    /// How it ended.
    pub outcome: Outcome,
    /// Path length (m) of each robot.
    pub path_m: Vec<f64>,
    /// The longest robot path (m): the fleet's makespan in distance.
    pub makespan_m: f64,
    /// Observed share of the reachable free ground truth.
    pub coverage: f64,
    /// Decisions of all robots.
    pub decisions: usize,
    /// Cells each robot occupied, in order.
    pub paths: Vec<Vec<CellPos>>,
    /// The shared map at the end.
    pub observed: Grid,
}

/// `n` distinct free cells nearest to `start` (breadth-first), `start` first:
/// where a fleet released at one spot stands.
pub fn spread_starts(truth: &Grid, start: CellPos, n: usize) -> Vec<CellPos> {
    let mut seen = vec![false; truth.len()];
    let mut queue = VecDeque::from([start]);
    seen[truth.index(start)] = true;
    let mut out = Vec::new();
    while let Some(p) = queue.pop_front() {
        out.push(p);
        if out.len() == n {
            break;
        }
        for (dr, dc) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (r, c) = (p.row as i64 + dr, p.col as i64 + dc);
            if r < 0 || c < 0 {
                continue;
            }
            let q = CellPos::new(r as u32, c as u32);
            if truth.get(q) == Some(Cell::Free) && !seen[truth.index(q)] {
                seen[truth.index(q)] = true;
                queue.push_back(q);
            }
        }
    }
    out
}

/// How a fleet divides the work.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetRules {
    /// Frontiers this close (m) to another robot's goal are left to it.
    pub claim_radius_m: f64,
    /// Divide the rooms with frontiers among the robots at every pass.
    pub allocate_rooms: bool,
    /// Split the frontier clusters among the robots by this rule at every pass.
    pub split_tours: Option<SplitRule>,
}

impl FleetRules {
    /// Claims of `claim_radius_m` only.
    pub fn claims(claim_radius_m: f64) -> Self {
        Self { claim_radius_m, allocate_rooms: false, split_tours: None }
    }
}

/// The fleet's one prediction per planning pass, for predictive strategies
/// (made with [`p2x_core::explore::registry::StrategyOptions::for_fleet`]).
pub struct FleetPrediction<'a> {
    /// The pass's predictor (the fleet's one model session).
    pub prediction: &'a mut Prediction,
    /// What the pass predicts for the strategy (rooms for `p2`, the whole
    /// floor for `p2-tour`).
    pub spec: PassSpec,
}

struct Robot {
    at: CellPos,
    path: Vec<CellPos>,
    goal: Option<CellPos>,
    route: VecDeque<CellPos>,
    /// The targets of the plan being followed (`route` then leads to its
    /// viewpoint, through cells as they are observed free); `None` for a
    /// cluster goal.
    targets: Option<Vec<u32>>,
    done: bool,
    decisions: u64,
}

/// Run a fleet mission: robot k starts at `starts[k]` with `strategies[k]`.
pub fn run_fleet(
    truth: &Grid,
    starts: &[CellPos],
    strategies: &mut [Box<dyn Strategy>],
    config: &MissionConfig,
    rules: &FleetRules,
    mut shared: Option<FleetPrediction<'_>>,
) -> FleetResult {
    let res = truth.resolution_m();
    let lidar = Lidar::new(config.lidar, res);
    let params = PlanParams {
        claim_radius_m: rules.claim_radius_m,
        allocate_rooms: rules.allocate_rooms,
        split_tours: rules.split_tours,
        ..config.plan_params()
    };
    let mut observed = blank_like(truth);
    let reachable = reachable_mask(truth, starts[0]);
    let step_cap = ((truth.count(Cell::Free) as f64 * config.step_cap_per_free_cell) as usize).max(10_000);
    let mut robots: Vec<Robot> = starts
        .iter()
        .map(|&at| Robot {
            at,
            path: vec![at],
            goal: None,
            route: VecDeque::new(),
            targets: None,
            done: false,
            decisions: 0,
        })
        .collect();
    for r in &robots {
        lidar.scan(truth, &mut observed, r.at);
    }
    let mut blacklist: Vec<BlacklistDisc> = Vec::new();
    let mut ticks = 0usize;
    let mut changed = true; // a goal ended since the done robots last looked
    let mut last_owner: Option<Vec<u8>> = None; // the last viewpoint split's shares
    let outcome = loop {
        ticks += 1;
        if ticks > step_cap {
            break Outcome::StepCap;
        }
        let needs = |r: &Robot| r.goal.is_none() && (!r.done || changed);
        let planning = robots.iter().any(needs);
        let split = params.split_tours.filter(|_| !params.allocate_rooms && robots.len() > 1);
        let pass_work = planning && (params.allocate_rooms || split.is_some() || shared.is_some());
        let frontier =
            if pass_work { frontier_cells_with(&observed, params.frontier.ignore_wall_holes) } else { Vec::new() };
        let mut pass = match shared.as_mut().filter(|_| pass_work) {
            // one prediction of the shared map for every robot planned now
            Some(s) => SharedPass::predict(&observed, &frontier, &blacklist, &params, s.prediction, &s.spec),
            None => SharedPass::default(),
        };
        if pass_work && params.allocate_rooms {
            // the open rooms of the shared map divided among every robot,
            // each tour starting where the robot will be: its goal, if busy
            let at: Vec<CellPos> = robots.iter().map(|r| r.goal.unwrap_or(r.at)).collect();
            let segment = SegmentParams::default();
            pass.allocate(&observed, &frontier, &blacklist, &segment, &at, &SolverOptions::default());
        }
        if let Some(rule) = split.filter(|_| pass_work) {
            // the open clusters split into one tour per robot, each starting
            // where the robot will be: its goal, if busy
            let open: Vec<usize> =
                frontier.iter().copied().filter(|&i| !in_blacklist(observed.pos(i), &blacklist)).collect();
            let fp = &params.frontier;
            let clusters = cluster_frontiers(&observed, &open, fp.link_cells, fp.max_extent_cells);
            let starts: Vec<(CellPos, f64)> = robots
                .iter()
                .map(|r| match r.goal {
                    // a plan starts the next tour at its viewpoint, a cluster goal at the cluster
                    Some(g) => (
                        r.route.back().copied().filter(|_| r.targets.is_some()).unwrap_or(g),
                        r.route.len() as f64 * res,
                    ),
                    None => (r.at, 0.0),
                })
                .collect();
            pass.split(&observed, &clusters, &starts, rule, None, &TourParams::default(), last_owner.as_deref());
            if let Some(t) = pass.targets.as_ref() {
                last_owner = Some(t.owner.clone());
            }
        }
        let base = if pass_work { pass.context(&frontier, None) } else { PlanContext::default() };
        for k in 0..robots.len() {
            if !needs(&robots[k]) {
                continue;
            }
            let ctx = PlanContext { allotted: pass.allotment(k), ..base };
            let claimed: Vec<CellPos> =
                robots.iter().enumerate().filter(|&(j, _)| j != k).filter_map(|(_, r)| r.goal).collect();
            loop {
                let r = &mut robots[k];
                let seed = p2x_core::rng::mix_seed(&[config.seed ^ ((k as u64) << 32), r.decisions]);
                r.decisions += 1;
                match plan_robot_in(&observed, &ctx, r.at, &claimed, &blacklist, strategies[k].as_mut(), &params, seed)
                {
                    PlanOutcome::Goal(choice) => {
                        r.goal = Some(choice.target);
                        // a plan beyond the frontier, as the mission runner follows it; a
                        // plan that cannot take its first step drives to the cluster
                        let first_free = |v: &p2x_core::plan::Viewpoint| {
                            v.route.get(1).is_some_and(|&n| observed.get(n) == Some(Cell::Free))
                        };
                        match choice.viewpoint.filter(|v| config.robot_radius_m <= 0.0 && first_free(v)) {
                            Some(v) => {
                                r.route = v.route.into_iter().skip(1).collect();
                                r.targets = Some(v.targets);
                            }
                            None => {
                                r.route = choice.route.into_iter().skip(1).collect();
                                r.targets = None;
                            }
                        }
                        r.done = false;
                    }
                    PlanOutcome::NoPath(target) => {
                        blacklist.push(BlacklistDisc { centre: target, radius_cells: config.blacklist_radius_m / res });
                        continue;
                    }
                    PlanOutcome::Done => r.done = true,
                }
                break;
            }
        }
        changed = false;
        if robots.iter().all(|r| r.goal.is_none()) {
            break Outcome::Complete;
        }
        for r in robots.iter_mut() {
            let Some(goal) = r.goal else { continue };
            if let Some(targets) = &r.targets {
                // a plan: onto the next cell only once it is observed free; it
                // ends at its viewpoint, when its targets are seen, or at a
                // cell not (yet) observed free
                let next = r.route.pop_front().filter(|&n| observed.get(n) == Some(Cell::Free));
                if let Some(next) = next {
                    r.at = next;
                    r.path.push(next);
                    lidar.scan(truth, &mut observed, next);
                }
                if next.is_none() || r.route.is_empty() || targets_seen(&observed, targets) {
                    r.goal = None;
                    r.targets = None;
                    changed = true;
                }
                continue;
            }
            if let Some(next) = r.route.pop_front() {
                r.at = next;
                r.path.push(next);
                lidar.scan(truth, &mut observed, next);
            }
            if !is_frontier_with(&observed, goal, config.frontier.ignore_wall_holes) {
                r.goal = None;
                changed = true;
            } else if r.route.is_empty() {
                // standing on a goal that stays a frontier: never again
                blacklist.push(BlacklistDisc { centre: goal, radius_cells: config.blacklist_radius_m / res });
                r.goal = None;
                changed = true;
            }
        }
        // another robot may have cleared a goal on its way
        for r in robots.iter_mut() {
            let ended = match &r.targets {
                Some(targets) => targets_seen(&observed, targets),
                None => r.goal.is_some_and(|g| !is_frontier_with(&observed, g, config.frontier.ignore_wall_holes)),
            };
            if ended {
                r.goal = None;
                r.targets = None;
                changed = true;
            }
        }
    };
    let path_m: Vec<f64> = robots.iter().map(|r| path_length_m(&r.path, res)).collect();
    FleetResult {
        outcome,
        makespan_m: path_m.iter().copied().fold(0.0, f64::max),
        path_m,
        coverage: coverage(truth, &observed, &reachable),
        decisions: robots.iter().map(|r| r.decisions as usize).sum(),
        paths: robots.into_iter().map(|r| r.path).collect(),
        observed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::LidarConfig;
    use p2x_core::explore::{FrontierTsp, Nearest};

    /// Two wings off a central hall.
    fn wings() -> Grid {
        let mut rows = vec!["#".repeat(81)];
        for r in 0..15 {
            let mut row: Vec<char> = ".".repeat(81).chars().collect();
            row[0] = '#';
            row[80] = '#';
            for wall in [30, 50] {
                if !(6..9).contains(&r) {
                    row[wall] = '#';
                }
            }
            rows.push(row.into_iter().collect());
        }
        rows.push("#".repeat(81));
        Grid::from_ascii(&rows.join("\n"), 0.2).unwrap()
    }

    #[test]
    fn two_robots_split_the_wings_and_finish_sooner() {
        let truth = wings();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 3.0, rays: 360 }, ..Default::default() };
        let start = CellPos::new(8, 40);
        let one = run_fleet(
            &truth,
            &[start],
            &mut [Box::new(Nearest) as Box<dyn Strategy>],
            &cfg,
            &FleetRules::claims(2.0),
            None,
        );
        let starts = spread_starts(&truth, start, 2);
        assert_eq!(starts.len(), 2);
        assert_eq!(one.outcome, Outcome::Complete);
        // by claims alone, and with the rooms divided between them
        for rules in [
            FleetRules::claims(2.0),
            FleetRules { claim_radius_m: 2.0, allocate_rooms: true, split_tours: None },
            FleetRules { claim_radius_m: 2.0, allocate_rooms: false, split_tours: Some(SplitRule::Makespan) },
            FleetRules { claim_radius_m: 2.0, allocate_rooms: false, split_tours: Some(SplitRule::Nearest) },
        ] {
            let mut two_strategies: Vec<Box<dyn Strategy>> = vec![Box::new(Nearest), Box::new(Nearest)];
            let two = run_fleet(&truth, &starts, &mut two_strategies, &cfg, &rules, None);
            for r in [&one, &two] {
                assert!(r.coverage > 0.999, "coverage {} ({rules:?})", r.coverage);
            }
            assert_eq!(two.outcome, Outcome::Complete);
            assert!(two.makespan_m < 0.75 * one.makespan_m, "{} vs {} ({rules:?})", two.makespan_m, one.makespan_m);
            // the robots went to different wings
            let side = |p: &Vec<CellPos>| p.iter().map(|c| c.col as i64 - 40).sum::<i64>().signum();
            assert_ne!(side(&two.paths[0]), side(&two.paths[1]), "{rules:?}");
        }
    }

    #[test]
    fn one_robot_fleet_matches_the_mission_runner() {
        let truth = wings();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 3.0, rays: 360 }, ..Default::default() };
        let start = CellPos::new(8, 40);
        let solo = crate::mission::run_mission(&truth, start, &mut FrontierTsp::default(), &cfg, &mut |_| {});
        let fleet = run_fleet(
            &truth,
            &[start],
            &mut [Box::new(FrontierTsp::default()) as Box<dyn Strategy>],
            &cfg,
            &FleetRules::claims(2.0),
            None,
        );
        assert!((fleet.makespan_m - solo.path_length_m).abs() < 1e-9, "{} vs {}", fleet.makespan_m, solo.path_length_m);
    }

    #[test]
    fn one_robot_fleet_follows_p2_tour_s_plans_as_the_mission_runner_does() {
        use p2x_core::explore::tour::P2Tour;
        use p2x_core::predict::{GroundTruth, WINDOW_CELLS};
        let truth = wings();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 3.0, rays: 360 }, ..Default::default() };
        let start = CellPos::new(8, 40);
        let tour = || P2Tour::new(Box::new(GroundTruth::new(truth.clone(), WINDOW_CELLS)));
        let solo = crate::mission::run_mission(&truth, start, &mut tour(), &cfg, &mut |_| {});
        assert!(solo.replans.seen + solo.replans.reached > 0, "the mission followed plans: {:?}", solo.replans);
        let mut strategies = [Box::new(tour()) as Box<dyn Strategy>];
        let fleet = run_fleet(&truth, &[start], &mut strategies, &cfg, &FleetRules::claims(2.0), None);
        assert_eq!(fleet.outcome, Outcome::Complete);
        assert_eq!(fleet.paths[0], solo.path, "the same path");
    }

    #[test]
    fn a_p2_fleet_plans_on_one_prediction_per_pass() {
        use p2x_core::explore::registry::{PredictorSource, StrategyKind, StrategyOptions};
        let truth = wings();
        let cfg = MissionConfig { lidar: LidarConfig { range_m: 3.0, rays: 360 }, ..Default::default() };
        let starts = spread_starts(&truth, CellPos::new(8, 40), 2);
        let options = StrategyOptions { predictor: Some(PredictorSource::GroundTruth), ..Default::default() };
        let (fleet, prediction) = options.for_fleet(Some(&truth)).unwrap();
        let mut prediction = prediction.unwrap();
        let mut strategies: Vec<Box<dyn Strategy>> =
            (0..2).map(|_| StrategyKind::P2.make(&fleet, Some(&truth)).unwrap().unwrap()).collect();
        let shared = FleetPrediction {
            prediction: &mut prediction,
            spec: PassSpec { rooms: Some(SegmentParams::default()), whole_floor: false },
        };
        let r = run_fleet(&truth, &starts, &mut strategies, &cfg, &FleetRules::claims(2.0), Some(shared));
        assert_eq!(r.outcome, Outcome::Complete);
        assert!(r.coverage > 0.999, "coverage {}", r.coverage);
        assert!(prediction.windows > 0 && prediction.failures == 0, "{} windows", prediction.windows);
    }
}
