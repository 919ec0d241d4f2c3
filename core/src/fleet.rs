//! One planning decision for one robot of a fleet, shared by the in-process
//! missions (one robot or many) and the coordinator daemon.
//!
//! Fleet assignment: robots are planned one at a time, each on the merged
//! map from its own pose with its own strategy. The goals the other robots
//! hold are *claimed*: frontier cells within `claim_radius_m` of another
//! robot's goal are left out of this robot's candidates, so robots spread
//! over different parts of the building instead of chasing one frontier.
//! When every frontier is claimed the robot plans without claims (it helps
//! rather than idles). Unresolvable goals are blacklisted with a radius.

use crate::frontier::frontier_cells_with;
use crate::grid::{Cell, CellPos, Grid};
use crate::paircost::PathCostCache;
use crate::strategy::{BlacklistDisc, Candidates, FrontierParams, Strategy};

/// Settings of a planning decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanParams {
    /// Frontier clustering.
    pub frontier: FrontierParams,
    /// Frontier cells this close (m) to another robot's goal are claimed by it.
    pub claim_radius_m: f64,
    /// Obstacles grown by this radius (m) for planning; 0 plans on the map itself.
    pub robot_radius_m: f64,
}

impl Default for PlanParams {
    fn default() -> Self {
        Self { frontier: FrontierParams::default(), claim_radius_m: 6.0, robot_radius_m: 0.0 }
    }
}

/// A chosen goal.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalChoice {
    /// The target frontier cell (a cluster representative).
    pub target: CellPos,
    /// Path cost (m) from the robot.
    pub cost_m: f64,
    /// The shortest path on the planning map, robot and target included.
    pub route: Vec<CellPos>,
    /// The next-best clusters by path cost (m), best first, at most 3.
    pub alternatives: Vec<(CellPos, f64)>,
    /// Whether it was chosen ignoring other robots' claims (all were claimed).
    pub shares_claim: bool,
}

/// What one decision gives.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanOutcome {
    /// Go there.
    Goal(GoalChoice),
    /// The strategy chose this target but no path leads there: blacklist it
    /// and decide again.
    NoPath(CellPos),
    /// No reachable frontier is left for this robot.
    Done,
}

/// Decide the next goal of a robot at `robot` on `map`, keeping off `claimed`
/// (the other robots' goals) and the blacklist.
pub fn plan_robot(
    map: &Grid,
    robot: CellPos,
    claimed: &[CellPos],
    blacklist: &[BlacklistDisc],
    strategy: &mut dyn Strategy,
    params: &PlanParams,
    seed: u64,
) -> PlanOutcome {
    plan_robot_in(map, &PlanContext::default(), robot, claimed, blacklist, strategy, params, seed)
}

/// What the decisions made on one map can share (a coordinator cycle).
#[derive(Debug, Default, Clone, Copy)]
pub struct PlanContext<'a> {
    /// The map's frontier cells, ascending, as `frontier_cells_with(map,
    /// params.frontier.ignore_wall_holes)` (e.g. from a
    /// [`crate::frontier::FrontierSet`] kept with the map), so no decision
    /// scans the whole map.
    pub frontier: Option<&'a [usize]>,
    /// Path costs between frontier representatives that earlier decisions
    /// on this map have found.
    pub costs: Option<&'a PathCostCache>,
}

/// [`plan_robot`] with what other decisions on the same map have found
/// (`ctx`): the decision is the same as without it. Where obstacles are
/// grown for planning (`robot_radius_m` > 0) the map planned on is another
/// one, and `ctx` is not used.
#[allow(clippy::too_many_arguments)]
pub fn plan_robot_in(
    map: &Grid,
    ctx: &PlanContext<'_>,
    robot: CellPos,
    claimed: &[CellPos],
    blacklist: &[BlacklistDisc],
    strategy: &mut dyn Strategy,
    params: &PlanParams,
    seed: u64,
) -> PlanOutcome {
    let res = map.resolution_m();
    let inflated = (params.robot_radius_m > 0.0).then(|| {
        let mut m = map.inflated(params.robot_radius_m);
        m.set(robot, Cell::Free);
        m
    });
    let plan_map = inflated.as_ref().unwrap_or(map);
    let claims: Vec<BlacklistDisc> = blacklist
        .iter()
        .copied()
        .chain(claimed.iter().map(|&c| BlacklistDisc { centre: c, radius_cells: params.claim_radius_m / res }))
        .collect();
    let ctx = if inflated.is_none() { *ctx } else { PlanContext::default() };
    let frontier = match ctx.frontier {
        Some(cells) => cells.to_vec(),
        None => frontier_cells_with(plan_map, params.frontier.ignore_wall_holes),
    };
    let mut shares_claim = false;
    let mut cand = Candidates::prepare_from(plan_map, frontier.clone(), robot, &claims, &params.frontier, seed);
    if cand.clusters.is_empty() && !claimed.is_empty() {
        cand = Candidates::prepare_from(plan_map, frontier, robot, blacklist, &params.frontier, seed);
        shares_claim = true;
    }
    cand.shared_costs = ctx.costs;
    let Some(k) = strategy.choose(&cand) else {
        return PlanOutcome::Done;
    };
    let target = cand.clusters[k].representative;
    let Some(route) = cand.field.path_to(plan_map, target) else {
        return PlanOutcome::NoPath(target);
    };
    let mut order: Vec<usize> = (0..cand.clusters.len()).filter(|&j| j != k).collect();
    order.sort_by_key(|&j| (cand.robot_cost[j], j));
    let alternatives = order.iter().take(3).map(|&j| (cand.clusters[j].representative, cand.robot_cost_m(j))).collect();
    PlanOutcome::Goal(GoalChoice { target, cost_m: cand.robot_cost_m(k), route, alternatives, shares_claim })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::strategy::Nearest;

    /// A corridor with unexplored ends left and right.
    fn corridor() -> Grid {
        Grid::from_ascii(
            "
            ##############################
            ?............................?
            ?............................?
            ##############################",
            0.2,
        )
        .unwrap()
    }

    #[test]
    fn a_claimed_side_sends_the_next_robot_the_other_way() {
        let map = corridor();
        let params = PlanParams { claim_radius_m: 2.0, ..Default::default() };
        let at = CellPos::new(1, 10);
        let PlanOutcome::Goal(first) = plan_robot(&map, at, &[], &[], &mut Nearest, &params, 1) else {
            panic!("no goal")
        };
        assert_eq!(first.target.col, 1, "nearest end first");
        let PlanOutcome::Goal(second) = plan_robot(&map, at, &[first.target], &[], &mut Nearest, &params, 1) else {
            panic!("no goal")
        };
        assert_eq!(second.target.col, 28, "the claimed end is left to the first robot");
        assert!(!second.shares_claim);
        assert_eq!(second.route.first(), Some(&at));
        assert_eq!(second.route.last(), Some(&second.target));
        assert_eq!(second.alternatives.len(), 0, "the claimed cluster is no alternative");
    }

    #[test]
    fn when_everything_is_claimed_the_robot_helps() {
        let map = corridor();
        let params = PlanParams { claim_radius_m: 100.0, ..Default::default() };
        let at = CellPos::new(1, 10);
        let out = plan_robot(&map, at, &[CellPos::new(1, 1)], &[], &mut Nearest, &params, 1);
        assert!(matches!(out, PlanOutcome::Goal(g) if g.shares_claim));
    }

    #[test]
    fn a_known_frontier_gives_the_same_decision() {
        let map = corridor();
        let at = CellPos::new(1, 10);
        let frontier = crate::frontier::FrontierSet::new(&map, true).cells();
        for (claims, radius) in [(vec![], 0.0), (vec![CellPos::new(1, 1)], 0.0), (vec![], 0.3)] {
            let params = PlanParams { claim_radius_m: 2.0, robot_radius_m: radius, ..Default::default() };
            let plain = plan_robot(&map, at, &claims, &[], &mut Nearest, &params, 1);
            let costs = PathCostCache::default();
            let ctx = PlanContext { frontier: Some(&frontier), costs: Some(&costs) };
            let known = plan_robot_in(&map, &ctx, at, &claims, &[], &mut Nearest, &params, 1);
            assert_eq!(plain, known);
        }
    }

    #[test]
    fn robots_sharing_one_context_decide_as_alone() {
        // many frontier clusters: rooms off a hall, unknown beyond the doors
        let map = Grid::from_ascii(
            "
            ###??###??###??###??###??##
            #.........................#
            #.........................#
            #.........................#
            ###??###??###??###??###??##",
            0.2,
        )
        .unwrap();
        let frontier = crate::frontier::FrontierSet::new(&map, true).cells();
        let costs = PathCostCache::default();
        let ctx = PlanContext { frontier: Some(&frontier), costs: Some(&costs) };
        let params = PlanParams { claim_radius_m: 0.5, ..Default::default() };
        let mut goals: Vec<CellPos> = Vec::new();
        for (k, at) in [CellPos::new(2, 2), CellPos::new(2, 12), CellPos::new(2, 24)].into_iter().enumerate() {
            let mut tsp = crate::strategy::FrontierTsp::default();
            let alone = plan_robot(&map, at, &goals, &[], &mut tsp.clone(), &params, k as u64);
            let shared = plan_robot_in(&map, &ctx, at, &goals, &[], &mut tsp, &params, k as u64);
            assert_eq!(alone, shared, "robot {k}");
            if let PlanOutcome::Goal(g) = shared {
                goals.push(g.target);
            }
        }
        assert_eq!(goals.len(), 3);
    }

    #[test]
    fn nothing_left_is_done() {
        let map = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
        assert_eq!(
            plan_robot(&map, CellPos::new(1, 2), &[], &[], &mut Nearest, &PlanParams::default(), 0),
            PlanOutcome::Done
        );
    }
}
