//! `p2-tour`: a predictive planner that plans beyond the frontier and
//! keeps its tour.
//!
//! The paper's rule (`p2`) makes one greedy choice per decision; the
//! frontier TSP (`tsp`) optimises the whole remaining tour but knows nothing
//! of what lies behind a frontier. `p2-tour` runs the oracle's plan on the
//! predicted floor plan (by default the whole floor, tiled with windows:
//! [`Prediction::predict_floor`]). Targets are the cells unknown in the
//! observed map and predicted free, plus the unknown neighbours of every
//! frontier cell (they must be seen for the frontier to clear), but for
//! those predicted walls with P(occupied) ≥ `min_wall_probability` (a
//! model's probability; the ground truth's walls are sure, an argmax's
//! never): the LiDAR never sees into a wall, and the ground truth is what
//! the oracle drives by. Candidate
//! viewpoints are the cluster representatives and a lattice over the
//! reachable predicted-free space; a greedy set cover picks those whose
//! rays (cast on the predicted map) see the targets, and the open tour from
//! the robot runs over them with path costs on the predicted map. The
//! tour's first viewpoint then gives way to the cell that ends the plan for
//! what only it is for at the least cost from the robot and on to the next
//! (a viewpoint that sees it all, or the cell where the route's scans on
//! the way have seen it, as an executor ends a plan once its targets are
//! seen): the greedy cover's first pick sees the most, often from deep in
//! the unseen part.
//! Plans that are followed get the fine cover (a 1 m lattice, also on
//! observed cells, footprints of the LiDAR's 360 rays); plans that are not
//! the coarse one measured for them ([`TourParams::coarse`]).
//!
//! The tour is kept from decision to decision: viewpoints with nothing left
//! to show leave it, the kept ones cover first and new ones join where they
//! lengthen it least; a tour planned afresh replaces it only when shorter by
//! `replace_margin`. Each decision is a plan ([`Viewpoint`]): the tour's
//! first viewpoint, the predicted route to it and the targets it is for,
//! with the cluster through which the route leaves the observed map for
//! executors that drive to clusters (a predictor not sure of its walls, as
//! FPUNet's argmax, gives the cluster alone). It falls back to the plain
//! frontier tour when the prediction gives it nothing to cover.
//!
//! Other ways of touring with the prediction, measured and dropped, are in
//! docs/tried.md.

use crate::explore::FrontierTsp;
use crate::grid::rays::RayTable;
use crate::grid::{Cell, CellPos, Grid};
use crate::nav::{distance_field, distance_field_within, octile, UNREACHABLE};
use crate::plan::{Allotment, Candidates, Choice, Strategy, Viewpoint, NO_OWNER};
use crate::predict::{Prediction, Predictor};
use crate::tsp::warm::{solve_open_path_from, warm_order};
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

use super::cover::{candidate_viewpoints, drop_unreachable, exact_cost, footprint, sticky_cover, tour_costs};
pub use super::cover::{coverage_targets, greedy_cover, predicted_closed, sure_walls};
use super::on_the_way::{first_seen_all, route_sees_all, MAX_CHECKED_ENDS};

/// Settings of `p2-tour`.
#[derive(Debug, Clone, PartialEq)]
pub struct TourParams {
    /// Sensor range (m) of the viewpoints' footprints.
    pub sensor_range_m: f64,
    /// Rays per footprint (the simulated LiDAR's 360: with the ground
    /// truth a footprint is what a scan from there sees).
    pub rays: u32,
    /// Spacing (m) of the lattice of viewpoints (0: no lattice, the
    /// representatives only).
    pub viewpoint_spacing_m: f64,
    /// Lattice viewpoints also on observed free cells (else only on unknown
    /// ones predicted free).
    pub lattice_on_observed: bool,
    /// Replace the tour's first viewpoint by the cell that ends the plan for
    /// what only it is for at the least cost from the robot and on to the
    /// next: a viewpoint that sees it all, or the cell where the route's
    /// scans on the way have seen it.
    pub nearer_first: bool,
    /// A lattice viewpoint is chosen only while it sees at least this many
    /// new targets (a frontier representative for any).
    pub min_gain_cells: usize,
    /// Predict the whole floor (else windows around the frontier clusters).
    pub whole_floor: bool,
    /// Keep the tour where its plans are followed: a tour planned afresh
    /// replaces the kept one only when shorter by this share (negative:
    /// plan afresh every decision).
    pub replace_margin: f64,
    /// Predicted-free targets count only where a path on the predicted map reaches them.
    pub reachable_targets_only: bool,
    /// Whether the predictor is sure enough of its walls for executors to
    /// follow its plans (set for each decision: its
    /// [`Prediction::wall_confidence`] at least `min_wall_confidence`); which
    /// predicted walls close frontiers is decided cell by cell
    /// (`min_wall_probability`).
    pub trust_walls: bool,
    /// The wall confidence from which predicted walls are trusted.
    pub min_wall_confidence: f64,
    /// A predicted wall cell closes a frontier when its P(occupied) is at
    /// least this ([`crate::predict::PredictedMap::wall_p`]: a model's
    /// probability, else its wall confidence, so the ground truth's walls
    /// always and an argmax's never).
    pub min_wall_probability: f64,
    /// Give executors the viewpoint plan (else only its entry cluster,
    /// decided again when that cluster clears) only when walls are trusted.
    pub plans_only_when_trusted: bool,
    /// Tour path costs are exact between viewpoints up to this far apart
    /// (m, on the predicted map); further pairs cost the cheapest chain of
    /// exact ones (infinite: every pair exact).
    pub exact_cost_radius_m: f64,
    /// Tour solver (the seed is mixed with each decision's seed).
    pub solver: SolverOptions,
}

impl Default for TourParams {
    fn default() -> Self {
        Self {
            sensor_range_m: 12.0,
            rays: 360,
            viewpoint_spacing_m: 1.0,
            lattice_on_observed: true,
            nearer_first: true,
            min_gain_cells: 5,
            whole_floor: true,
            replace_margin: 0.02,
            reachable_targets_only: true,
            trust_walls: false,
            min_wall_confidence: 0.95,
            min_wall_probability: 0.93,
            plans_only_when_trusted: true,
            exact_cost_radius_m: 24.0,
            solver: SolverOptions { kicks: 50, kicks_per_node: 1, ..Default::default() },
        }
    }
}

impl TourParams {
    /// The cover for plans that are not followed: an executor that drives
    /// to the entry cluster of each plan (a predictor not sure of its walls)
    /// and the fleet's split of the targets between robots. A 2 m lattice
    /// on unknown cells only, 180 rays a footprint, the greedy cover's
    /// first viewpoint as it is: with FPUNet on kth's test split the fine
    /// cover (a 1 m lattice on observed cells too, 360 rays, the nearer
    /// first viewpoint) gave 361.1 m against 350.8 (docs/tried.md), where
    /// with the ground truth it is shorter by 3–6 %.
    pub fn coarse(&self) -> Self {
        Self { rays: 180, viewpoint_spacing_m: 2.0, lattice_on_observed: false, nearer_first: false, ..self.clone() }
    }
}

/// Strategy `p2-tour`: the viewpoint cover of the predicted map, toured.
pub struct P2Tour {
    /// Footprints, lattice, solver.
    pub params: TourParams,
    /// The floor-plan predictor.
    pub prediction: Prediction,
    /// The footprints' rays, for a resolution (m) and a ray count.
    rays: Option<(f64, u32, RayTable)>,
    /// The kept tour: its viewpoints in order, the next one first.
    tour: Vec<CellPos>,
    /// The plain frontier tour, kept so that it starts from its last tour too.
    fallback: FrontierTsp,
}

impl P2Tour {
    /// `p2-tour` with default settings on `predictor`.
    pub fn new(predictor: Box<dyn Predictor>) -> Self {
        Self::with_params(predictor, TourParams::default())
    }

    /// `p2-tour` with `params` on `predictor`.
    pub fn with_params(predictor: Box<dyn Predictor>, params: TourParams) -> Self {
        let fallback = FrontierTsp::with_solver(params.solver);
        Self { params, prediction: Prediction::new(predictor), rays: None, tour: Vec::new(), fallback }
    }
}

impl Strategy for P2Tour {
    fn name(&self) -> &'static str {
        "p2-tour"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        self.plan(c).map(|choice| choice.cluster)
    }
    fn plan(&mut self, c: &Candidates<'_>) -> Option<Choice> {
        if c.clusters.is_empty() {
            self.tour.clear();
            return None;
        }
        let (predicted, walls) = c.predicted_with_walls(&mut self.prediction, self.params.whole_floor);
        let sure = sure_walls(&predicted, &walls, self.params.min_wall_probability);
        self.params.trust_walls = self.prediction.wall_confidence() >= self.params.min_wall_confidence;
        let solver = SolverOptions { seed: self.params.solver.seed ^ c.seed, ..self.params.solver };
        let res = c.map.resolution_m();
        let followed = self.params.trust_walls || !self.params.plans_only_when_trusted;
        let cover = if followed { self.params.clone() } else { self.params.coarse() };
        if self.rays.as_ref().is_none_or(|(r, n, _)| (*r, *n) != (res, cover.rays)) {
            self.rays = Some((res, cover.rays, RayTable::new(cover.sensor_range_m / res, cover.rays)));
        }
        let choice = match &self.rays {
            Some((_, _, rays)) => coverage_plan(c, &predicted, &sure, rays, &cover, &solver, &mut self.tour),
            None => None,
        };
        let mut open_only = None;
        if choice.is_none() {
            self.tour.clear();
            // nothing left to see: the frontiers sure walls close need no visit
            let open: Vec<_> =
                c.clusters.iter().filter(|cl| !predicted_closed(c.map, &sure, &cl.cells)).cloned().collect();
            if open.is_empty() {
                return None;
            }
            if open.len() < c.clusters.len() {
                open_only = Some(Candidates::from_clusters(c.map, open, c.robot, c.seed));
            }
        }
        let choice = match choice {
            Some(ch) if self.params.plans_only_when_trusted && !self.params.trust_walls => {
                Some(Choice { viewpoint: None, ..ch })
            }
            other => other,
        };
        if choice.is_some() {
            return choice;
        }
        // (the fallback mixes in the decision's seed itself)
        self.fallback.solver = self.params.solver;
        match &open_only {
            // the frontier tour over the frontiers the prediction leaves open
            Some(open) => {
                let ch = self.fallback.plan(open)?;
                let rep = open.clusters.get(ch.cluster)?.representative;
                let cluster = c.clusters.iter().position(|cl| cl.representative == rep)?;
                Some(Choice { cluster, ..ch })
            }
            None => self.fallback.plan(c),
        }
    }
}

/// The open tour from `nodes[0]` over `nodes`: (order without the start,
/// cost). With `warm` (an order of every node from 0) the search starts
/// from it as well and keeps the shorter ([`solve_open_path_from`]).
fn open_tour(costs: &CostMatrix, warm: Option<&[usize]>, solver: &SolverOptions) -> (Vec<usize>, f64) {
    let s = match warm {
        Some(warm) => solve_open_path_from(costs, 0, warm, solver),
        None => solve_open_path(costs, 0, solver),
    };
    (s.order.into_iter().skip(1).collect(), s.cost)
}

/// The plan `p2-tour` follows, `None` when no viewpoint sees enough (the
/// caller falls back to the frontier tour). `tour` is the kept tour, which
/// it replaces.
pub fn coverage_plan(
    c: &Candidates<'_>,
    predicted: &Grid,
    sure: &[bool],
    rays: &RayTable,
    params: &TourParams,
    solver: &SolverOptions,
    tour: &mut Vec<CellPos>,
) -> Option<Choice> {
    let mut target = coverage_targets(c.map, &c.clusters, predicted, sure);
    if let Some(Allotment::Targets { owner, me }) = c.shared.allotted {
        // a fleet's split of the pass's cover: the targets of other robots' tours are theirs
        for (t, &o) in target.iter_mut().zip(owner) {
            *t &= o == me || o == NO_OWNER;
        }
    }
    let field = distance_field(predicted, c.robot, &[]);
    if params.reachable_targets_only {
        drop_unreachable(&mut target, predicted, &field);
    }
    let min_gain = params.min_gain_cells.max(1);
    let n = c.clusters.len();
    // candidates: the representatives, the lattice, then the kept tour's viewpoints
    let mut viewpoints = candidate_viewpoints(c.map, &c.clusters, predicted, &field, params);
    let kept_from = viewpoints.len();
    viewpoints.extend(tour.iter().copied().filter(|&v| field.cost_at(v).is_some_and(|f| f != UNREACHABLE)));
    let mut stamp = vec![u32::MAX; predicted.len()];
    let sets: Vec<Vec<u32>> = viewpoints
        .iter()
        .enumerate()
        .map(|(v, &p)| footprint(predicted, rays, p, &target, &mut stamp, v as u32))
        .collect();
    // a frontier is worth its visit for any target; any other viewpoint only for `min_gain` of them
    let gain_of = |j: usize| if j < n { 1 } else { min_gain };
    let exact_cost = exact_cost(params, c.map.resolution_m());
    let plan_tour = |chosen: &[usize], kept: Option<usize>| {
        let nodes: Vec<CellPos> = std::iter::once(c.robot).chain(chosen.iter().map(|&j| viewpoints[j])).collect();
        let costs = tour_costs(predicted, &nodes, exact_cost);
        // the kept viewpoints (nodes 1..=kept) in their order, the others inserted
        let warm = kept.map(|kept| warm_order(&nodes[1..=kept.min(nodes.len() - 1)], &nodes, &costs, 0));
        let (order, cost) = open_tour(&costs, warm.as_deref(), solver);
        (order.into_iter().map(|o| chosen[o - 1]).collect::<Vec<usize>>(), cost)
    };
    // afresh: the greedy cover of the representatives and the lattice
    let fresh = greedy_cover(&sets[..kept_from], predicted.len(), gain_of);
    // kept: the kept viewpoints that still show enough first, in their order
    let kept_order: Vec<usize> = (kept_from..viewpoints.len()).collect();
    // the tour is kept only where it is followed (an executor that drives to
    // clusters decides again at each of them, and a fresh tour is shorter there)
    let followed = params.trust_walls || !params.plans_only_when_trusted;
    let keep = followed && params.replace_margin >= 0.0 && !kept_order.is_empty();
    let best = match (fresh.is_empty(), keep) {
        (true, false) => return None,
        (false, false) => plan_tour(&fresh, None),
        (_, true) => {
            let kept = sticky_cover(&sets, kept_from, predicted.len(), gain_of);
            let sticky = plan_tour(&kept.0, Some(kept.1));
            if fresh.is_empty() {
                sticky
            } else {
                let again = plan_tour(&fresh, None);
                if again.1 < sticky.1 * (1.0 - params.replace_margin) {
                    again
                } else {
                    sticky
                }
            }
        }
    };
    if best.0.is_empty() {
        return None;
    }
    let order = best.0;
    let (mut goal, mut targets) = (viewpoints[order[0]], sets[order[0]].clone());
    if params.nearer_first {
        if let Some((cell, unique)) = nearer_first(&order, &sets, &viewpoints, predicted, &field, rays) {
            (goal, targets) = (cell, unique);
        }
    }
    let cluster = (order[0] < n && goal == viewpoints[order[0]]).then_some(order[0]);
    let route = field.path_to(predicted, goal)?;
    *tour = std::iter::once(goal).chain(order[1..].iter().map(|&j| viewpoints[j])).collect();
    let cluster = cluster.unwrap_or_else(|| entry_cluster(c, &route));
    Some(Choice { cluster, viewpoint: Some(Viewpoint { cell: goal, route, targets }), tour: tour.clone() })
}

/// A nearer stand-in for the tour's first viewpoint, for the targets only
/// it sees in `order`'s cover: the cell that ends the plan for them at the
/// least path cost from the robot (`field`) plus on to the second
/// viewpoint. A candidate viewpoint that sees them all, or the first cell
/// of a route whose scans on the way have seen them
/// ([`first_seen_all`]). The first viewpoint of a greedy cover is often
/// the one that sees the most, deep in the unseen part, while a viewpoint
/// on the way sees what the tour needs of it. `None` when the first one
/// sees nothing only it is for. Returns the cell, the first viewpoint where
/// nothing is nearer, and the targets only it is for: the plan ends once
/// they are seen, as the others are the tour's later viewpoints'.
fn nearer_first(
    order: &[usize],
    sets: &[Vec<u32>],
    viewpoints: &[CellPos],
    predicted: &Grid,
    field: &crate::nav::DistanceField,
    rays: &RayTable,
) -> Option<(CellPos, Vec<u32>)> {
    let first = order[0];
    let mut seen_by_others = vec![false; predicted.len()];
    for &j in &order[1..] {
        for &i in &sets[j] {
            seen_by_others[i as usize] = true;
        }
    }
    let mut unique: Vec<u32> = sets[first].iter().copied().filter(|&i| !seen_by_others[i as usize]).collect();
    unique.sort_unstable();
    if unique.is_empty() {
        return None;
    }
    let mut wanted = vec![false; predicted.len()];
    for &i in &unique {
        wanted[i as usize] = true;
    }
    let stand_ins: Vec<usize> = (0..sets.len())
        .filter(|&j| j != first && sets[j].iter().filter(|&&i| wanted[i as usize]).count() == unique.len())
        .collect();
    let second = order.get(1).map(|&j| viewpoints[j]);
    let cost = |from: u32, on: Option<u32>| match (from, on) {
        (UNREACHABLE, _) | (_, None) | (_, Some(UNREACHABLE)) => u64::MAX,
        (from, Some(on)) => u64::from(from) + u64::from(on),
    };
    // on to the second viewpoint: settled only as far as the viewpoints
    let settle: Vec<usize> = stand_ins.iter().chain([&first]).map(|&j| predicted.index(viewpoints[j])).collect();
    let onward = second.map(|v| distance_field(predicted, v, &settle));
    let at = |f: &Option<crate::nav::DistanceField>, p: CellPos| f.as_ref().map_or(Some(0), |f| f.cost_at(p));
    let of = |j: usize| cost(field.cost(predicted.index(viewpoints[j])), at(&onward, viewpoints[j]));
    let here = of(first);
    let best = stand_ins.into_iter().map(|j| (of(j), viewpoints[j])).min().filter(|b| b.0 < here);
    let bound = best.map_or(here, |b| b.0);
    let max_cost = bound.min(u64::from(UNREACHABLE - 1)) as u32;
    // the cells whose routes see them on the way, no dearer than the best viewpoint
    let ends = first_seen_all(predicted, rays, field, &unique, max_cost);
    let onward = second.map(|v| distance_field_within(predicted, v, &ends, max_cost));
    let mut on_the_way: Vec<(u64, CellPos)> = ends
        .into_iter()
        .map(|i| (cost(field.cost(i), at(&onward, predicted.pos(i))), predicted.pos(i)))
        .filter(|w| w.0 < bound)
        .collect();
    on_the_way.sort_unstable();
    // the targets were seen back from them: check the route's own scans, the nearest few
    let on_the_way = on_the_way.into_iter().take(MAX_CHECKED_ENDS).find(|&(_, p)| {
        field
            .path_to(predicted, p)
            .is_some_and(|route| route_sees_all(predicted, rays, &route[1..], &wanted, unique.len()))
    });
    let cell = on_the_way.or(best).filter(|b| b.0 < here).map_or(viewpoints[first], |b| b.1);
    Some((cell, unique))
}

/// The cluster through which `route` (from the robot, on the predicted
/// map) leaves the observed map: the one holding the last observed cell on
/// it, else the nearest to that cell.
fn entry_cluster(c: &Candidates<'_>, route: &[CellPos]) -> usize {
    let obs = c.map.cells();
    let entry = route.iter().take_while(|&&p| obs[c.map.index(p)] != Cell::Unknown).last().copied().unwrap_or(c.robot);
    let i = c.map.index(entry);
    if let Some(k) = c.clusters.iter().position(|cl| cl.cells.binary_search(&i).is_ok()) {
        return k;
    }
    (0..c.clusters.len()).min_by_key(|&k| (octile(c.clusters[k].representative, entry), k)).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::FrontierParams;
    use crate::predict::{GroundTruth, WINDOW_CELLS};

    /// The three-room floor; the robot has seen the left room but a pocket in
    /// its far corner, and the middle room through the door.
    fn floor_and_partial() -> (Grid, Grid, CellPos) {
        let truth = crate::rooms::segment::tests::three_room_floor(|_, _| {});
        let mut partial = truth.clone();
        for r in 0..truth.height() {
            for c in 0..truth.width() {
                let pocket = r <= 4 && c <= 4; // the left room's top-left corner
                if c > 24 || pocket {
                    partial.set(CellPos::new(r, c), Cell::Unknown);
                }
            }
        }
        (truth, partial, CellPos::new(15, 17))
    }

    #[test]
    fn ground_truth_changes_only_unknown_cells() {
        let (truth, partial, robot) = floor_and_partial();
        let c = Candidates::prepare(&partial, robot, &[], &FrontierParams::default(), 0);
        let mut p = Prediction::new(Box::new(GroundTruth::new(truth.clone(), WINDOW_CELLS)));
        assert!(p.is_ground_truth());
        let predicted = c.predicted_map(&mut p);
        assert_eq!(p.failures, 0);
        let mut filled = 0;
        for (i, (&o, &q)) in partial.cells().iter().zip(predicted.cells()).enumerate() {
            if o != Cell::Unknown {
                assert_eq!(o, q, "observed cell {i} changed");
            } else if q != Cell::Unknown {
                filled += 1;
                let t = if truth.cells()[i] == Cell::Free { Cell::Free } else { Cell::Occupied };
                assert_eq!(q, t, "cell {i} is not the truth");
            }
        }
        assert!(filled > 100, "the windows filled the unknown part: {filled}");
    }

    #[test]
    fn p2_tour_finishes_the_robots_room_before_crossing() {
        let (truth, partial, robot) = floor_and_partial();
        let c = Candidates::prepare(&partial, robot, &[], &FrontierParams::default(), 0);
        assert_eq!(c.clusters.len(), 2, "{:?}", c.clusters);
        // without prediction, the door to the middle room is nearer and first on the frontier tour
        let door = FrontierTsp::default().choose(&c).unwrap();
        assert!(c.clusters[door].representative.col > 20, "{:?}", c.clusters[door]);
        let mut s = P2Tour::new(Box::new(GroundTruth::new(truth, WINDOW_CELLS)));
        let v = s.plan(&c).unwrap().viewpoint.expect("a plan");
        assert!(v.cell.col < 24, "a viewpoint in the robot's own room first, got {:?}", v.cell);
        let in_pocket = |t: &u32| {
            let p = partial.pos(*t as usize);
            p.row <= 4 && p.col <= 4
        };
        assert!(v.targets.iter().any(in_pocket), "the pocket among its targets: {:?}", v.targets);
        assert_eq!(s.plan(&c).unwrap().viewpoint, Some(v), "the same plan for the same input");
    }

    #[test]
    fn p2_tour_plans_a_viewpoint_with_its_route_and_targets_and_keeps_it() {
        let (truth, partial, robot) = floor_and_partial();
        let c = Candidates::prepare(&partial, robot, &[], &FrontierParams::default(), 0);
        let mut s = P2Tour::new(Box::new(GroundTruth::new(truth, WINDOW_CELLS)));
        let choice = s.plan(&c).unwrap();
        let v = choice.viewpoint.clone().expect("a plan beyond the frontier");
        assert_eq!(v.route.first(), Some(&robot));
        assert_eq!(v.route.last(), Some(&v.cell));
        assert!(v.route.windows(2).all(|w| crate::nav::adjacent(w[0], w[1])));
        assert!(!v.targets.is_empty());
        assert!(v.targets.iter().all(|&t| partial.cells()[t as usize] == Cell::Unknown), "targets are unseen cells");
        assert_eq!(s.plan(&c), Some(choice), "the same input keeps the same plan");
    }

    /// The ground truth, but as unsure of its walls as a model's argmax.
    struct Unsure(GroundTruth);
    impl Predictor for Unsure {
        fn describe(&self) -> String {
            "unsure".into()
        }
        fn predict(&mut self, w: &[u8], n: usize) -> Result<Vec<u8>, crate::predict::PredictError> {
            self.0.predict(w, n)
        }
        fn predict_at(&mut self, w: &[u8], at: &[CellPos]) -> Result<Vec<u8>, crate::predict::PredictError> {
            self.0.predict_at(w, at)
        }
    }

    #[test]
    fn a_predictor_not_sure_of_its_walls_gives_clusters_not_plans() {
        let (truth, partial, robot) = floor_and_partial();
        let c = Candidates::prepare(&partial, robot, &[], &FrontierParams::default(), 0);
        let mut unsure = P2Tour::new(Box::new(Unsure(GroundTruth::new(truth.clone(), WINDOW_CELLS))));
        let choice = unsure.plan(&c).unwrap();
        assert!(choice.viewpoint.is_none());
        assert!(!unsure.params.trust_walls);
        let mut sure = P2Tour::new(Box::new(GroundTruth::new(truth, WINDOW_CELLS)));
        assert!(sure.plan(&c).unwrap().viewpoint.is_some());
        assert!(sure.params.trust_walls);
    }

    #[test]
    fn only_walls_sure_enough_close_a_frontier() {
        // a frontier at column 2, predicted walls behind it: sure in rows 0–2, unsure below
        let map = Grid::from_ascii("##??\n..??\n..??\n..??\n##??\n", 0.2).unwrap();
        let predicted = Grid::from_ascii("####\n..##\n..##\n..##\n####\n", 0.2).unwrap();
        let walls: Vec<u8> = (0..20).map(|i| if i < 12 { 240 } else { 200 }).collect();
        let sure = sure_walls(&predicted, &walls, 0.9);
        assert!(sure[2] && sure[10] && !sure[14] && !sure[19] && !sure[5], "{sure:?}");
        assert!(predicted_closed(&map, &sure, &[5]), "row 1's frontier sees sure walls only");
        assert!(!predicted_closed(&map, &sure, &[5, 13]), "row 3's sees unsure ones");
        assert!(predicted_closed(&map, &sure_walls(&predicted, &walls, 0.75), &[5, 13]));
    }

    #[test]
    fn the_first_viewpoint_gives_way_to_a_nearer_one_that_sees_what_only_it_is_for() {
        // an open corridor; the robot at column 0, the tour's second stop
        // (a representative) at column 2, its first at column 15
        let map = Grid::from_ascii(&[".".repeat(20), ".".repeat(20), ".".repeat(20)].join("\n"), 0.2).unwrap();
        let robot = CellPos::new(1, 0);
        let field = distance_field(&map, robot, &[]);
        let at = |col| CellPos::new(1, col);
        // 0: the representative; 1: the first; 2 sees all the first alone is
        // for; 3 is nearer still but misses target 44
        let viewpoints = vec![at(2), at(15), at(5), at(3)];
        let sets: Vec<Vec<u32>> =
            vec![vec![10, 11], vec![10, 40, 41, 42, 43, 44], vec![40, 41, 42, 43, 44], vec![40, 41]];
        // rays of no length: no route sees all the targets on the way
        let rays = RayTable::new(0.0, 8);
        let (cell, targets) = nearer_first(&[1, 0], &sets, &viewpoints, &map, &field, &rays).expect("a nearer first");
        assert_eq!((cell, targets), (at(5), vec![40, 41, 42, 43, 44]), "target 10 is the representative's too");
        // a first viewpoint nothing nearer replaces stays, for what only it sees
        assert_eq!(
            nearer_first(&[2, 0], &sets, &viewpoints, &map, &field, &rays),
            Some((at(5), vec![40, 41, 42, 43, 44]))
        );
        assert_eq!(nearer_first(&[0, 1], &sets, &viewpoints, &map, &field, &rays), Some((at(2), vec![11])));
    }

    #[test]
    fn the_first_viewpoint_gives_way_to_the_cell_whose_route_has_seen_its_targets() {
        // a pocket above the corridor at column 5; the tour's first
        // viewpoint at the corridor's far end looks into it, and so does the
        // route there as it passes below it
        let map = Grid::from_ascii(
            "
            #####.##############
            #####.##############
            ....................
            ....................",
            0.2,
        )
        .unwrap();
        let robot = CellPos::new(3, 0);
        let field = distance_field(&map, robot, &[]);
        let rays = RayTable::new(30.0, 360);
        let pocket: Vec<u32> = [CellPos::new(0, 5), CellPos::new(1, 5)].iter().map(|&p| map.index(p) as u32).collect();
        let viewpoints = vec![CellPos::new(2, 19)];
        let sets = vec![pocket.clone()];
        let (cell, targets) = nearer_first(&[0], &sets, &viewpoints, &map, &field, &rays).expect("on the way");
        assert_eq!(targets, pocket);
        assert!((4..=6).contains(&cell.col), "the plan ends below the pocket, not at {cell:?}");
        let route = field.path_to(&map, cell).unwrap();
        assert_eq!(route[0], robot);
    }

    #[test]
    fn cover_picks_the_fewest_sets_greedily() {
        let sets = vec![vec![0, 1], vec![1, 2, 3, 4], vec![4, 5], vec![0]];
        assert_eq!(greedy_cover(&sets, 6, |_| 1), vec![1, 0, 2]);
        assert_eq!(greedy_cover(&sets, 6, |_| 3), vec![1], "sets that see too little are left out");
        assert_eq!(greedy_cover(&sets, 6, |j| if j == 2 { 1 } else { 3 }), vec![1, 2]);
    }
}
