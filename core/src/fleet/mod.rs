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
//!
//! A planning pass (a coordinator cycle) computes once what its decisions
//! share ([`SharedPass`], handed over as a [`PlanContext`]): the frontier,
//! path costs, one prediction and its rooms and, optionally, a division of
//! the open rooms among the robots ([`Allotment`]).

pub mod allocate;
pub mod crowd;
pub mod viewpoints;

use crate::frontier::clusters::{cluster_frontiers, FrontierCluster};
use crate::frontier::frontier_cells_with;
use crate::grid::{Cell, CellPos, Grid};
use crate::nav::paircost::PathCostCache;
use crate::plan::{
    in_blacklist, in_discs, retain_outside_discs, Allotment, BlacklistDisc, Candidates, FrontierParams, PassSpec,
    PlanContext, Strategy, Viewpoint,
};
use crate::predict::Prediction;
use crate::rooms::segment::SegmentParams;
use crate::rooms::shared::SharedRooms;
use crate::tsp::SolverOptions;
use allocate::{allocate_pass, RoomAllocation, SplitRule, TourSplit};
use viewpoints::ViewpointSplit;

/// Settings of a planning decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanParams {
    /// Frontier clustering.
    pub frontier: FrontierParams,
    /// Frontier cells this close (m) to another robot's goal are claimed by it.
    pub claim_radius_m: f64,
    /// Obstacles grown by this radius (m) for planning; 0 plans on the map itself.
    pub robot_radius_m: f64,
    /// Divide the rooms with frontiers among the robots at every pass
    /// ([`crate::fleet::allocate`]); each robot then picks among its own rooms'
    /// frontiers first, claims the fallback.
    pub allocate_rooms: bool,
    /// Split the frontier clusters among the robots by this rule at every
    /// pass ([`allocate::split_clusters`]); each robot then picks among its
    /// own clusters first, claims the fallback. With `allocate_rooms` as
    /// well, the rooms win.
    pub split_tours: Option<SplitRule>,
}

impl Default for PlanParams {
    fn default() -> Self {
        Self {
            frontier: FrontierParams::default(),
            claim_radius_m: 6.0,
            robot_radius_m: 0.0,
            allocate_rooms: false,
            split_tours: None,
        }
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
    /// The strategy's plan beyond the frontier ([`Viewpoint`]), for
    /// executors that follow plans; `target` and `route` are the cluster
    /// through which it leaves the observed map, for those that do not.
    pub viewpoint: Option<Viewpoint>,
    /// The strategy's tour after this decision, the next stop first
    /// ([`crate::plan::Choice::tour`]).
    pub tour: Vec<CellPos>,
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

/// How many next-best clusters a goal names ([`GoalChoice::alternatives`]).
pub const ALTERNATIVES: usize = 3;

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

/// What a planning pass computes once for all its decisions: one
/// prediction, rooms, and the room allocation.
#[derive(Debug, Clone, Default)]
pub struct SharedPass {
    /// The predicted map; `None` without prediction, or when inference
    /// failed (counted in `Prediction::failures`): the decisions then
    /// predict for themselves.
    pub predicted: Option<Grid>,
    /// Each cell's P(occupied) on `predicted` as a byte (with `predicted`).
    pub predicted_walls: Option<Vec<u8>>,
    /// Rooms of the predicted map (when asked for), else of the map itself
    /// once [`SharedPass::allocate`] has built them.
    pub rooms: Option<SharedRooms>,
    /// The rooms with frontiers divided among the robots.
    pub allocation: Option<RoomAllocation>,
    /// The frontier clusters divided among the robots.
    pub split: Option<TourSplit>,
    /// The viewpoint cover of `predicted` divided among the robots
    /// ([`SplitRule::Viewpoints`]).
    pub targets: Option<ViewpointSplit>,
}

impl SharedPass {
    /// The pass's frontier clusters on `map` (blacklisted cells left out, as
    /// every decision leaves them out before its own claims), FPUNet's
    /// windows around each merged into `map` (Algorithm 1) or, with
    /// `spec.whole_floor`, the whole floor predicted, and with
    /// `spec.rooms` the rooms of that prediction (the clusters' rooms open).
    pub fn predict(
        map: &Grid,
        frontier: &[usize],
        blacklist: &[BlacklistDisc],
        params: &PlanParams,
        prediction: &mut Prediction,
        spec: &PassSpec,
    ) -> Self {
        let open: Vec<usize> = frontier.iter().copied().filter(|&i| !in_blacklist(map.pos(i), blacklist)).collect();
        let clusters = cluster_frontiers(map, &open, params.frontier.link_cells, params.frontier.max_extent_cells);
        let (predicted, predicted_walls) = match spec.whole_floor {
            true => prediction.predict_floor_walls(map),
            false => {
                let reps: Vec<CellPos> = clusters.iter().map(|c| c.representative).collect();
                prediction.predict_around_walls(map, &reps)
            }
        }
        .map(|p| (p.map, p.wall_p))
        .unzip();
        let rooms = spec.rooms.as_ref().zip(predicted.as_ref()).map(|(segment, p)| {
            let cells: Vec<usize> = clusters.iter().flat_map(|c| c.cells.iter().copied()).collect();
            SharedRooms::build(p, segment, &cells)
        });
        Self { predicted, predicted_walls, rooms, allocation: None, split: None, targets: None }
    }

    /// Divide the rooms with frontiers (blacklisted cells left out) among
    /// robots at `robots` ([`allocate_pass`]), on the pass's rooms, or on
    /// the rooms of `map` (segmented with `segment`) when it has none.
    pub fn allocate(
        &mut self,
        map: &Grid,
        frontier: &[usize],
        blacklist: &[BlacklistDisc],
        segment: &SegmentParams,
        robots: &[CellPos],
        solver: &SolverOptions,
    ) {
        let rooms = self.rooms.get_or_insert_with(|| {
            let open: Vec<usize> = frontier.iter().copied().filter(|&i| !in_blacklist(map.pos(i), blacklist)).collect();
            SharedRooms::build(map, segment, &open)
        });
        self.allocation = Some(allocate_pass(map, rooms, robots, solver));
    }

    /// The context of the pass's decisions: the frontier, the path costs
    /// (when the caller keeps them), the prediction and its rooms.
    pub fn context<'a>(&'a self, frontier: &'a [usize], costs: Option<&'a PathCostCache>) -> PlanContext<'a> {
        PlanContext {
            frontier: Some(frontier),
            costs,
            predicted: self.predicted.as_ref(),
            predicted_walls: self.predicted_walls.as_deref(),
            rooms: self.rooms.as_ref().filter(|_| self.predicted.is_some()),
            components: None,
            clusters: None,
            claimed: None,
            allotted: None,
        }
    }

    /// Robot `k`'s share of the room allocation or, without one, of the
    /// tour split (`k` as in [`SharedPass::allocate`], [`SharedPass::split`]).
    pub fn allotment(&self, k: usize) -> Option<Allotment<'_>> {
        if let (Some(rooms), Some(allocation)) = (self.rooms.as_ref(), self.allocation.as_ref()) {
            return Some(Allotment::Rooms { room_of_cell: &rooms.seg.room, rooms: allocation.rooms.get(k)? });
        }
        if let Some(targets) = self.targets.as_ref() {
            let me = u8::try_from(k).ok().filter(|&me| me != crate::plan::NO_OWNER)?;
            return Some(Allotment::Targets { owner: &targets.owner, me });
        }
        let split = self.split.as_ref()?;
        Some(Allotment::Clusters { mine: split.cells.get(k)?, split: &split.all })
    }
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
    let ctx = if inflated.is_none() { *ctx } else { PlanContext { allotted: ctx.allotted, ..Default::default() } };
    let frontier = match (ctx.clusters, ctx.frontier) {
        (Some(pass), _) => pass.frontier().to_vec(),
        (None, Some(cells)) => cells.to_vec(),
        (None, None) => frontier_cells_with(plan_map, params.frontier.ignore_wall_holes),
    };
    let mut shares_claim = false;
    // the clusters of the whole frontier (`None`) or of some of its cells,
    // less the discs: from the pass's clusters where it has them
    let clusters_of = |cells: Option<Vec<usize>>, with_claims: bool| {
        let discs = if with_claims { &claims[..] } else { blacklist };
        match (cells, ctx.clusters, ctx.claimed) {
            (None, _, Some(claimed)) if with_claims => claimed.all(),
            (None, Some(pass), _) => pass.without(plan_map, &in_discs(plan_map, pass.frontier(), discs)),
            (cells, _, _) => {
                let mut cells = cells.unwrap_or_else(|| frontier.clone());
                retain_outside_discs(plan_map, &mut cells, discs);
                cluster_frontiers(plan_map, &cells, params.frontier.link_cells, params.frontier.max_extent_cells)
            }
        }
    };
    // a strategy that looks at the nearest clusters only gets those (and
    // the alternatives), its field settled only that far
    let nearest = strategy.nearest_only().zip(ctx.components);
    let prepare = |all: Vec<FrontierCluster>| match nearest {
        Some((n, components)) => Candidates::nearest_of(plan_map, all, robot, seed, components, n + ALTERNATIVES),
        None => Candidates::from_clusters(plan_map, all, robot, seed),
    };
    // its own rooms first, when it has some and they hold a candidate
    let own = ctx.allotted.filter(|a| !a.is_empty()).and_then(|a| {
        let cells: Vec<usize> = frontier.iter().copied().filter(|&i| a.allows(i)).collect();
        let cand = prepare(clusters_of(Some(cells), true));
        (!cand.clusters.is_empty()).then_some(cand)
    });
    let mut cand = match own {
        Some(cand) => cand,
        None => prepare(clusters_of(None, true)),
    };
    if cand.clusters.is_empty() && !claimed.is_empty() {
        cand = prepare(clusters_of(None, false));
        shares_claim = true;
    }
    cand.shared = ctx;
    let Some(choice) = strategy.plan(&cand) else {
        return PlanOutcome::Done;
    };
    let k = choice.cluster;
    let Some(target) = cand.clusters.get(k).map(|cl| cl.representative) else {
        return PlanOutcome::Done;
    };
    let Some(route) = cand.field.path_to(plan_map, target) else {
        return PlanOutcome::NoPath(target);
    };
    let mut order: Vec<usize> = (0..cand.clusters.len()).filter(|&j| j != k).collect();
    order.sort_by_key(|&j| (cand.robot_cost[j], j));
    let alternatives =
        order.iter().take(ALTERNATIVES).map(|&j| (cand.clusters[j].representative, cand.robot_cost_m(j))).collect();
    PlanOutcome::Goal(GoalChoice {
        target,
        cost_m: cand.robot_cost_m(k),
        route,
        alternatives,
        shares_claim,
        viewpoint: choice.viewpoint,
        tour: choice.tour,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::Nearest;
    use crate::frontier::clusters::FrontierClusters;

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
            let ctx = PlanContext { frontier: Some(&frontier), costs: Some(&costs), ..Default::default() };
            let known = plan_robot_in(&map, &ctx, at, &claims, &[], &mut Nearest, &params, 1);
            assert_eq!(plain, known);
        }
    }

    proptest::proptest! {
        /// `nearest` with the pass's components (a field settled only to
        /// its nearest clusters), and with the pass's clusters, decides
        /// exactly as with a whole field and its own clustering: target,
        /// cost, route, alternatives and shared claim; so does `tsp` on the
        /// pass's clusters.
        #[test]
        fn nearest_on_components_decides_as_with_a_whole_field(
            seed in 0u64..100_000, w in 2u32..48, h in 2u32..48, claims in 0usize..8,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(5) as usize]).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let free: Vec<usize> = (0..map.len()).filter(|&i| map.cells()[i] == Cell::Free).collect();
            proptest::prop_assume!(!free.is_empty());
            let at = map.pos(free[rng.below(free.len() as u64) as usize]);
            let pick = |rng: &mut crate::rng::SplitMix64| map.pos(rng.below(map.len() as u64) as usize);
            let claimed: Vec<CellPos> = (0..claims).map(|_| pick(&mut rng)).collect();
            let blacklist = [BlacklistDisc { centre: pick(&mut rng), radius_cells: 2.5 }];
            let params = PlanParams { claim_radius_m: 0.2 * rng.below(8) as f64, ..Default::default() };
            let frontier = crate::frontier::FrontierSet::new(&map, true).cells();
            let components = crate::nav::free_components(&map).0;
            let (link, extent) = (params.frontier.link_cells, params.frontier.max_extent_cells);
            let clusters = FrontierClusters::new(&map, &frontier, link, extent);
            let whole = plan_robot(&map, at, &claimed, &blacklist, &mut Nearest, &params, 1);
            // the pass's clusters with these claims and the blacklist left out
            let res = map.resolution_m();
            let discs: Vec<BlacklistDisc> = blacklist
                .iter()
                .copied()
                .chain(claimed.iter().map(|&c| BlacklistDisc { centre: c, radius_cells: params.claim_radius_m / res }))
                .collect();
            let mut left_out = clusters.clone();
            left_out.leave_out(&map, &in_discs(&map, &frontier, &discs));
            for (pass_clusters, claimed_clusters) in [(None, None), (Some(&clusters), None), (Some(&clusters), Some(&left_out))] {
                let ctx = PlanContext {
                    frontier: Some(&frontier),
                    components: Some(&components),
                    clusters: pass_clusters,
                    claimed: claimed_clusters,
                    ..Default::default()
                };
                let near = plan_robot_in(&map, &ctx, at, &claimed, &blacklist, &mut Nearest, &params, 1);
                proptest::prop_assert_eq!(&near, &whole);
            }
            // a strategy that looks at every cluster, on the pass's clusters
            let ctx = PlanContext { frontier: Some(&frontier), clusters: Some(&clusters), ..Default::default() };
            let mut tsp = crate::explore::FrontierTsp::default();
            let alone = plan_robot(&map, at, &claimed, &blacklist, &mut tsp.clone(), &params, 1);
            proptest::prop_assert_eq!(plan_robot_in(&map, &ctx, at, &claimed, &blacklist, &mut tsp, &params, 1), alone);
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
        let ctx = PlanContext { frontier: Some(&frontier), costs: Some(&costs), ..Default::default() };
        let params = PlanParams { claim_radius_m: 0.5, ..Default::default() };
        let mut goals: Vec<CellPos> = Vec::new();
        for (k, at) in [CellPos::new(2, 2), CellPos::new(2, 12), CellPos::new(2, 24)].into_iter().enumerate() {
            let mut tsp = crate::explore::FrontierTsp::default();
            let alone = plan_robot(&map, at, &goals, &[], &mut tsp.clone(), &params, k as u64);
            let shared = plan_robot_in(&map, &ctx, at, &goals, &[], &mut tsp, &params, k as u64);
            assert_eq!(alone, shared, "robot {k}");
            if let PlanOutcome::Goal(g) = shared {
                goals.push(g.target);
            }
        }
        assert_eq!(goals.len(), 3);
    }

    /// The three-room floor (truth) and a map of it with the robot's room
    /// seen but for a pocket, and everything right of column 25 unknown.
    fn half_seen() -> (Grid, Grid) {
        let truth = crate::rooms::segment::tests::three_room_floor(|_, _| {});
        let mut seen = truth.clone();
        for i in 0..seen.len() {
            let p = seen.pos(i);
            if p.col > 25 || (p.row < 4 && (2..6).contains(&p.col)) {
                seen.set(p, Cell::Unknown);
            }
        }
        (truth, seen)
    }

    #[test]
    fn one_shared_prediction_gives_each_robot_the_decision_it_takes_alone() {
        use crate::explore::tour::P2Tour;
        use crate::explore::{Prebased, RoomGuidance, P2};
        use crate::predict::{GroundTruth, Predictor};
        let (truth, map) = half_seen();
        let frontier = crate::frontier::FrontierSet::new(&map, true).cells();
        let params = PlanParams::default();
        let gt = || Box::new(GroundTruth::new(truth.clone(), 32)) as Box<dyn Predictor>;
        let mut prediction = Prediction::new(gt());
        let spec = PassSpec { rooms: Some(RoomGuidance::default().segment), whole_floor: false };
        let pass = SharedPass::predict(&map, &frontier, &[], &params, &mut prediction, &spec);
        let predicted = pass.predicted.clone().unwrap();
        assert!(predicted.count(Cell::Unknown) < map.count(Cell::Unknown), "the pass predicted nothing");
        assert!(pass.rooms.as_ref().unwrap().seg.rooms >= 2);
        let costs = PathCostCache::default();
        let ctx = pass.context(&frontier, Some(&costs));
        for at in [CellPos::new(10, 5), CellPos::new(18, 22)] {
            // nothing claimed and every frontier reachable: the robot alone
            // predicts around the same clusters
            let c = Candidates::prepare(&map, at, &[], &params.frontier, 3);
            assert_eq!(*c.predicted_map(&mut Prediction::new(gt())), predicted, "at {at:?}");
            let decide = |s: &mut dyn Strategy, shared: bool| match shared {
                true => plan_robot_in(&map, &ctx, at, &[], &[], s, &params, 3),
                false => plan_robot(&map, at, &[], &[], s, &params, 3),
            };
            let (mut alone, mut shared) =
                (P2::new(RoomGuidance::default(), gt()), P2::new(RoomGuidance::default(), gt()));
            assert_eq!(decide(&mut alone, false), decide(&mut shared, true), "p2 at {at:?}");
            assert_eq!((alone.prediction.windows > 0, shared.prediction.windows), (true, 0));
            let (mut alone, mut shared) = (Prebased::new(gt()), Prebased::new(gt()));
            assert_eq!(decide(&mut alone, false), decide(&mut shared, true), "prebased at {at:?}");
            assert_eq!(shared.prediction.windows, 0);
            // (the pass predicts around the clusters: p2-tour alone the same, not the whole floor)
            let windows = crate::explore::tour::TourParams { whole_floor: false, ..Default::default() };
            let (mut alone, mut shared) =
                (P2Tour::with_params(gt(), windows.clone()), P2Tour::with_params(gt(), windows));
            assert_eq!(decide(&mut alone, false), decide(&mut shared, true), "p2-tour at {at:?}");
            assert_eq!(shared.prediction.windows, 0);
        }
        // a pass that predicts the whole floor: p2-tour (whole floor by default) decides as alone
        let spec = PassSpec { rooms: None, whole_floor: true };
        let pass = SharedPass::predict(&map, &frontier, &[], &params, &mut Prediction::new(gt()), &spec);
        assert_eq!(
            pass.predicted.as_ref(),
            Some(
                &*Candidates::prepare(&map, CellPos::new(10, 5), &[], &params.frontier, 3)
                    .predicted_floor(&mut Prediction::new(gt()))
            )
        );
        let ctx = pass.context(&frontier, Some(&costs));
        for at in [CellPos::new(10, 5), CellPos::new(18, 22)] {
            let (mut alone, mut shared) = (P2Tour::new(gt()), P2Tour::new(gt()));
            let alone_plan = plan_robot(&map, at, &[], &[], &mut alone, &params, 3);
            assert_eq!(
                alone_plan,
                plan_robot_in(&map, &ctx, at, &[], &[], &mut shared, &params, 3),
                "p2-tour at {at:?}"
            );
            assert_eq!((alone.prediction.windows > 0, shared.prediction.windows), (true, 0));
        }
    }

    #[test]
    fn a_robot_takes_its_own_rooms_first_and_the_rest_when_they_are_done() {
        use crate::rooms::graph::room_of;
        use crate::rooms::segment::segment_rooms;
        // unknown pockets in the left and the right room
        let map = crate::rooms::segment::tests::three_room_floor(|r, row| {
            if r < 2 {
                row[2..5].fill('?');
                row[55..58].fill('?');
            }
        });
        let seg = segment_rooms(&map, &SegmentParams::default());
        let at = CellPos::new(10, 25); // in the middle room, nearer the left pocket
        let (left, middle, right) = [3, 30, 56].map(|col| room_of(&seg, &map, CellPos::new(10, col)).unwrap()).into();
        let params = PlanParams::default();
        let goal_col = |rooms: &[u32]| {
            let ctx = PlanContext {
                allotted: Some(Allotment::Rooms { room_of_cell: &seg.room, rooms }),
                ..Default::default()
            };
            match plan_robot_in(&map, &ctx, at, &[], &[], &mut Nearest, &params, 1) {
                PlanOutcome::Goal(g) => g.target.col,
                other => panic!("{other:?}"),
            }
        };
        assert!(goal_col(&[]) < 20, "no rooms: the nearest pocket");
        assert!(goal_col(&[right]) > 40, "its own room, though farther");
        assert!(goal_col(&[left, right]) < 20, "the nearest of its own");
        assert!(goal_col(&[middle]) < 20, "nothing left in its own rooms: the nearest again");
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
