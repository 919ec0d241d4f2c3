//! `p2-tour`: predictive planners that keep the tour.
//!
//! The paper's rule (`p2`) makes one greedy choice per decision; the
//! frontier TSP (`tsp`) optimises the whole remaining tour but knows nothing
//! of what lies behind a frontier. These planners tour *with* the predicted
//! floor plan (FPUNet around every frontier cluster, merged by Algorithm 1):
//!
//! - [`TourRule::Coverage`] (`p2-tour`): the oracle's viewpoint cover on the
//!   predicted map. Targets are the cells unknown in the observed map and
//!   predicted free, plus the unknown neighbours of every frontier cell (they
//!   must be seen for the frontier to clear). Candidate viewpoints are the
//!   cluster representatives and a lattice over the predicted-free unknown
//!   space; a greedy set cover picks those whose rays (cast on the predicted
//!   map) see the targets, and the open tour from the robot runs over them
//!   with path costs on the predicted map. The goal is the frontier cluster
//!   through which the tour's first viewpoint is entered.
//! - [`TourRule::Rooms`] (`p2-tour-rooms`): the paper's room order on the
//!   predicted map, then the open TSP over the clusters of the first room
//!   with frontiers, ending towards the next room in the order.
//! - [`TourRule::Value`] (`p2-tour-value`): the `tsp` tour over clusters,
//!   where leaving a cluster first costs the round trip into the predicted
//!   hidden space behind it, so the tour ends in the deepest predicted region
//!   and finishes predicted dead ends before it.
//!
//! Each rule falls back to the plain frontier tour when the prediction gives
//! it nothing to work with (no target, the robot in no room).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use crate::frontier::NEIGHBOURS_8;
use crate::grid::{Cell, CellPos, Grid};
use crate::nav::{distance_field, octile, pairwise_costs, COST_STRAIGHT, UNREACHABLE};
use crate::p2::RoomGuidance;
use crate::predict::Predictor;
use crate::predicted::Prediction;
use crate::rays::RayTable;
use crate::rooms::{room_of, RoomGraph};
use crate::segment::segment_rooms;
use crate::strategy::{Candidates, FrontierTsp, Strategy};
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

/// A large finite cost for pairs without a path.
const NO_PATH: f64 = 1e12;

/// How the tour uses the prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TourRule {
    /// Viewpoint cover of the predicted unknown space, toured (`p2-tour`).
    Coverage,
    /// Room order first, then the clusters of the first room (`p2-tour-rooms`).
    Rooms,
    /// Frontier tour with the predicted hidden space as service cost (`p2-tour-value`).
    Value,
}

impl TourRule {
    /// The strategy name of the rule.
    pub fn name(self) -> &'static str {
        match self {
            Self::Coverage => "p2-tour",
            Self::Rooms => "p2-tour-rooms",
            Self::Value => "p2-tour-value",
        }
    }
}

/// Settings of the predictive tours.
#[derive(Debug, Clone, PartialEq)]
pub struct TourParams {
    /// Sensor range (m) of the viewpoints' footprints.
    pub sensor_range_m: f64,
    /// Rays per footprint.
    pub rays: u32,
    /// Spacing (m) of the lattice of viewpoints in predicted space.
    pub viewpoint_spacing_m: f64,
    /// A viewpoint inside the predicted space is chosen only while it sees at
    /// least this many new targets (a frontier representative for any).
    pub min_gain_cells: usize,
    /// Keep heading for the last chosen viewpoint inside the predicted space
    /// while it still sees `min_gain_cells` targets.
    pub commit: bool,
    /// Predicted-free targets count only where a path on the predicted map reaches them.
    pub reachable_targets_only: bool,
    /// Tour costs on the observed map when every chosen viewpoint is a
    /// frontier representative (else on the predicted map).
    pub costs_on_observed: bool,
    /// Tour solver (the seed is mixed with each decision's seed).
    pub solver: SolverOptions,
}

impl Default for TourParams {
    fn default() -> Self {
        Self {
            sensor_range_m: 12.0,
            rays: 180,
            viewpoint_spacing_m: 2.0,
            min_gain_cells: 10,
            commit: true,
            reachable_targets_only: true,
            costs_on_observed: false,
            solver: SolverOptions { kicks: 50, kicks_per_node: 1, ..Default::default() },
        }
    }
}

/// Strategy `p2-tour` (and its variants): a tour planned on the predicted map.
pub struct P2Tour {
    /// Which tour.
    pub rule: TourRule,
    /// Footprints, lattice, solver.
    pub params: TourParams,
    /// Room segmentation and order (for [`TourRule::Rooms`]).
    pub guidance: RoomGuidance,
    /// The floor-plan predictor.
    pub prediction: Prediction,
    rays: Option<(f64, RayTable)>,
    committed: Option<CellPos>,
}

impl P2Tour {
    /// A tour of `rule` with default settings on `predictor`.
    pub fn new(rule: TourRule, predictor: Box<dyn Predictor>) -> Self {
        Self {
            rule,
            params: TourParams::default(),
            guidance: RoomGuidance::default(),
            prediction: Prediction::new(predictor),
            rays: None,
            committed: None,
        }
    }
}

impl Strategy for P2Tour {
    fn name(&self) -> &'static str {
        self.rule.name()
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        match c.clusters.len() {
            0 => return None,
            1 => return Some(0),
            _ => {}
        }
        let predicted = self.prediction.predicted_map(c);
        let solver = SolverOptions { seed: self.params.solver.seed ^ c.seed, ..self.params.solver };
        let choice = match self.rule {
            TourRule::Coverage => {
                let res = c.map.resolution_m();
                if self.rays.as_ref().is_none_or(|(r, _)| *r != res) {
                    self.rays = Some((res, RayTable::new(self.params.sensor_range_m / res, self.params.rays)));
                }
                match &self.rays {
                    Some((_, rays)) => coverage_choice(c, &predicted, rays, &self.params, &solver, &mut self.committed),
                    None => None,
                }
            }
            TourRule::Rooms => rooms_choice(c, &predicted, &self.guidance, &solver),
            TourRule::Value => Some(value_choice(c, &predicted, &solver)),
        };
        choice.or_else(|| FrontierTsp { solver }.choose(c))
    }
}

/// Cells that must be seen: unknown in the observed map and predicted free,
/// and the unknown 8-neighbours of every frontier cell.
pub fn coverage_targets(c: &Candidates<'_>, predicted: &Grid) -> Vec<bool> {
    let (obs, pred) = (c.map.cells(), predicted.cells());
    let mut target: Vec<bool> = obs.iter().zip(pred).map(|(&o, &p)| o == Cell::Unknown && p == Cell::Free).collect();
    for cl in &c.clusters {
        for &i in &cl.cells {
            let p = c.map.pos(i);
            for (dr, dc) in NEIGHBOURS_8 {
                let (r, col) = (i64::from(p.row) + dr, i64::from(p.col) + dc);
                if c.map.contains(r, col) {
                    let j = r as usize * c.map.width() as usize + col as usize;
                    if obs[j] == Cell::Unknown {
                        target[j] = true;
                    }
                }
            }
        }
    }
    target
}

/// Greedy set cover (lazy gains): indices of the chosen `sets` in the order
/// chosen, set `j` only while it sees at least `min_gain(j)` (at least one)
/// targets not seen by earlier ones.
pub fn greedy_cover(sets: &[Vec<u32>], targets: usize, min_gain: impl Fn(usize) -> usize) -> Vec<usize> {
    let mut covered = vec![false; targets];
    let gain = |s: &[u32], covered: &[bool]| s.iter().filter(|&&i| !covered[i as usize]).count();
    let mut heap: BinaryHeap<(usize, Reverse<usize>)> =
        sets.iter().enumerate().map(|(j, s)| (gain(s, &covered), Reverse(j))).collect();
    let mut chosen = Vec::new();
    while let Some((g, Reverse(j))) = heap.pop() {
        if g == 0 {
            break;
        }
        let fresh = gain(&sets[j], &covered);
        if fresh < g {
            heap.push((fresh, Reverse(j)));
            continue;
        }
        if fresh < min_gain(j).max(1) {
            continue;
        }
        chosen.push(j);
        for &i in &sets[j] {
            covered[i as usize] = true;
        }
    }
    chosen
}

/// The open tour from `nodes[0]` over `nodes` with path costs on `map`
/// (`extra[k]` added to every edge leaving node `k`); returns the order
/// without the start.
fn open_tour(map: &Grid, nodes: &[CellPos], extra: &[f64], solver: &SolverOptions) -> Vec<usize> {
    let n = nodes.len();
    let pair = pairwise_costs(map, nodes);
    let costs = CostMatrix::from_fn(n, |a, b| match (a, b) {
        (_, 0) => 0.0,
        _ if pair[a * n + b] == UNREACHABLE => NO_PATH,
        _ => f64::from(pair[a * n + b]) + extra.get(a).copied().unwrap_or(0.0),
    });
    solve_open_path(&costs, 0, solver).order.into_iter().skip(1).collect()
}

/// [`TourRule::Coverage`]: the cluster to head for, `None` when no viewpoint
/// sees enough (the caller falls back to the frontier tour).
pub fn coverage_choice(
    c: &Candidates<'_>,
    predicted: &Grid,
    rays: &RayTable,
    params: &TourParams,
    solver: &SolverOptions,
    committed: &mut Option<CellPos>,
) -> Option<usize> {
    let mut target = coverage_targets(c, predicted);
    let field = distance_field(predicted, c.robot, &[]);
    if params.reachable_targets_only {
        // predicted-free cells no predicted path reaches are noise, not rooms
        for (i, t) in target.iter_mut().enumerate() {
            if *t && predicted.cells()[i] == Cell::Free && field.cost[i] == UNREACHABLE {
                *t = false;
            }
        }
    }
    let obs = c.map.cells();
    let min_gain = params.min_gain_cells;
    // keep heading for the viewpoint chosen last time while it still has
    // enough to show (no replanning churn between near-equal tours)
    if let Some(v) = committed.take() {
        let i = predicted.index(v);
        if params.commit && obs[i] == Cell::Unknown && field.cost[i] != UNREACHABLE {
            let mut gain = 0;
            let mut stamp = vec![false; predicted.len()];
            rays.cast(predicted, v, |i| {
                if target[i] && !stamp[i] {
                    stamp[i] = true;
                    gain += 1;
                }
            });
            if gain >= min_gain.max(1) {
                *committed = Some(v);
                return Some(entry_cluster(c, predicted, &field, v));
            }
        }
    }
    let k = ((params.viewpoint_spacing_m / c.map.resolution_m()).round() as u32).max(1);
    let mut viewpoints: Vec<CellPos> = c.clusters.iter().map(|cl| cl.representative).collect();
    viewpoints.extend((0..predicted.len()).filter_map(|i| {
        let p = predicted.pos(i);
        let on_lattice = p.row.is_multiple_of(k) && p.col.is_multiple_of(k);
        (params.viewpoint_spacing_m > 0.0 && on_lattice && obs[i] == Cell::Unknown && field.cost[i] != UNREACHABLE)
            .then_some(p)
    }));
    let mut stamp = vec![u32::MAX; predicted.len()];
    let sets: Vec<Vec<u32>> = viewpoints
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            let mut seen = Vec::new();
            rays.cast(predicted, p, |i| {
                if target[i] && stamp[i] != v as u32 {
                    stamp[i] = v as u32;
                    seen.push(i as u32);
                }
            });
            seen
        })
        .collect();
    // a frontier is worth its visit for any target; a viewpoint inside the
    // predicted space only for `min_gain` of them
    let n = c.clusters.len();
    let chosen = greedy_cover(&sets, predicted.len(), |j| if j < n { 1 } else { min_gain });
    if chosen.is_empty() {
        return None;
    }
    let nodes: Vec<CellPos> = std::iter::once(c.robot).chain(chosen.iter().map(|&j| viewpoints[j])).collect();
    let cost_map = if params.costs_on_observed && chosen.iter().all(|&j| j < n) { c.map } else { predicted };
    let first = chosen[*open_tour(cost_map, &nodes, &[], solver).first()? - 1];
    if first < c.clusters.len() {
        return Some(first);
    }
    *committed = Some(viewpoints[first]);
    Some(entry_cluster(c, predicted, &field, viewpoints[first]))
}

/// The cluster through which the shortest path on the predicted map from
/// the robot to `goal` leaves the observed map (the nearest cluster to the
/// last observed cell on that path).
fn entry_cluster(c: &Candidates<'_>, predicted: &Grid, field: &crate::nav::DistanceField, goal: CellPos) -> usize {
    let path = field.path_to(predicted, goal).unwrap_or_default();
    let obs = c.map.cells();
    let entry = path.iter().take_while(|&&p| obs[c.map.index(p)] != Cell::Unknown).last().copied().unwrap_or(c.robot);
    let i = c.map.index(entry);
    if let Some(k) = c.clusters.iter().position(|cl| cl.cells.binary_search(&i).is_ok()) {
        return k;
    }
    (0..c.clusters.len()).min_by_key(|&k| (octile(c.clusters[k].representative, entry), k)).unwrap_or(0)
}

/// [`TourRule::Rooms`]: the tour over the clusters of the first room in the
/// room order (on the predicted map), ending towards the next room; `None`
/// when the robot stands in no room or no cluster lies in an ordered room.
pub fn rooms_choice(
    c: &Candidates<'_>,
    predicted: &Grid,
    guidance: &RoomGuidance,
    solver: &SolverOptions,
) -> Option<usize> {
    let seg = segment_rooms(predicted, &guidance.segment);
    let frontier: Vec<usize> = c.clusters.iter().flat_map(|k| k.cells.iter().copied()).collect();
    let graph = RoomGraph::build(predicted, &seg, &frontier);
    let start = room_of(&seg, predicted, c.robot)?;
    let order = graph.visit_order(start, &guidance.solver);
    let room_of_cluster: Vec<u32> = c.clusters.iter().map(|cl| seg.room[c.map.index(cl.representative)]).collect();
    let (pos, members) = order.iter().enumerate().find_map(|(k, &room)| {
        let members: Vec<usize> = (0..c.clusters.len()).filter(|&j| room_of_cluster[j] == room).collect();
        (!members.is_empty()).then_some((k, members))
    })?;
    if members.len() == 1 {
        return Some(members[0]);
    }
    let mut nodes: Vec<CellPos> =
        std::iter::once(c.robot).chain(members.iter().map(|&j| c.clusters[j].representative)).collect();
    let next_centre = order.get(pos + 1).and_then(|&room| {
        let (r, col) = graph.graph[petgraph::graph::NodeIndex::new(room as usize)].centre;
        let p = CellPos::new(r.round().max(0.0) as u32, col.round().max(0.0) as u32);
        (predicted.get(p) == Some(Cell::Free)).then_some(p)
    });
    let Some(end) = next_centre else {
        let first = *open_tour(c.map, &nodes, &[], solver).first()?;
        return Some(members[first - 1]);
    };
    // the next room's centre as a fixed last node: nothing may follow it
    nodes.push(end);
    let n = nodes.len();
    let pair = pairwise_costs(predicted, &nodes);
    let costs = CostMatrix::from_fn(n, |a, b| match (a, b) {
        (_, 0) => 0.0,
        (a, _) if a == n - 1 => NO_PATH,
        _ if pair[a * n + b] == UNREACHABLE => NO_PATH,
        _ => f64::from(pair[a * n + b]),
    });
    let order = solve_open_path(&costs, 0, solver).order;
    let first = *order.get(1).filter(|&&k| k < n - 1)?;
    Some(members[first - 1])
}

/// Depth (path cost units) of the predicted hidden space behind each
/// cluster: a breadth-first flood from all cluster cells at once through
/// cells unknown in the observed map and predicted free, each cell going to
/// the cluster that reaches it first.
pub fn hidden_depths(c: &Candidates<'_>, predicted: &Grid) -> Vec<u32> {
    let (obs, pred) = (c.map.cells(), predicted.cells());
    let (w, h) = (i64::from(c.map.width()), i64::from(c.map.height()));
    let mut owner = vec![u32::MAX; obs.len()];
    let mut depth = vec![0u32; c.clusters.len()];
    let mut queue = VecDeque::new();
    for (k, cl) in c.clusters.iter().enumerate() {
        for &i in &cl.cells {
            if owner[i] == u32::MAX {
                owner[i] = k as u32;
                queue.push_back((i, 0u32));
            }
        }
    }
    while let Some((i, d)) = queue.pop_front() {
        let k = owner[i] as usize;
        depth[k] = depth[k].max(d);
        let (r, col) = ((i as i64) / w, (i as i64) % w);
        for (dr, dc) in NEIGHBOURS_8 {
            let (rr, cc) = (r + dr, col + dc);
            if rr < 0 || cc < 0 || rr >= h || cc >= w {
                continue;
            }
            let j = (rr * w + cc) as usize;
            if owner[j] == u32::MAX && obs[j] == Cell::Unknown && pred[j] == Cell::Free {
                owner[j] = k as u32;
                queue.push_back((j, d + 1));
            }
        }
    }
    depth.into_iter().map(|d| d * COST_STRAIGHT).collect()
}

/// [`TourRule::Value`]: the first cluster of the frontier tour in which
/// leaving cluster `k` first costs twice its predicted hidden depth.
pub fn value_choice(c: &Candidates<'_>, predicted: &Grid, solver: &SolverOptions) -> usize {
    let depth = hidden_depths(c, predicted);
    let nodes: Vec<CellPos> = std::iter::once(c.robot).chain(c.clusters.iter().map(|cl| cl.representative)).collect();
    let extra: Vec<f64> = std::iter::once(0.0).chain(depth.iter().map(|&d| 2.0 * f64::from(d))).collect();
    open_tour(c.map, &nodes, &extra, solver).first().map_or(0, |&k| k - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predict::{GroundTruth, WINDOW_CELLS};
    use crate::strategy::FrontierParams;

    /// The three-room floor; the robot has seen the left room but a pocket in
    /// its far corner, and the middle room through the door.
    fn floor_and_partial() -> (Grid, Grid, CellPos) {
        let truth = crate::segment::tests::three_room_floor(|_, _| {});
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
        let predicted = p.predicted_map(&c);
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
    fn every_rule_finishes_the_robots_room_before_crossing() {
        let (truth, partial, robot) = floor_and_partial();
        let c = Candidates::prepare(&partial, robot, &[], &FrontierParams::default(), 0);
        assert!(c.clusters.len() >= 2, "{:?}", c.clusters);
        for rule in [TourRule::Coverage, TourRule::Rooms, TourRule::Value] {
            let mut s = P2Tour::new(rule, Box::new(GroundTruth::new(truth.clone(), WINDOW_CELLS)));
            let k = s.choose(&c).unwrap();
            let rep = c.clusters[k].representative;
            assert!(rep.col < 20, "{}: the pocket in the robot's own room first, got {rep:?}", rule.name());
            assert_eq!(s.choose(&c), Some(k), "{}: the same choice for the same input", rule.name());
        }
    }

    #[test]
    fn cover_picks_the_fewest_sets_greedily() {
        let sets = vec![vec![0, 1], vec![1, 2, 3, 4], vec![4, 5], vec![0]];
        assert_eq!(greedy_cover(&sets, 6, |_| 1), vec![1, 0, 2]);
        assert_eq!(greedy_cover(&sets, 6, |_| 3), vec![1], "sets that see too little are left out");
        assert_eq!(greedy_cover(&sets, 6, |j| if j == 2 { 1 } else { 3 }), vec![1, 2]);
    }

    #[test]
    fn hidden_depth_is_the_predicted_space_behind_a_cluster() {
        let observed = Grid::from_ascii("#?????#\n#.....#\n#######", 0.2).unwrap();
        let predicted = Grid::from_ascii("#.....#\n#.....#\n#######", 0.2).unwrap();
        let c = Candidates::prepare(&observed, CellPos::new(1, 1), &[], &FrontierParams::default(), 0);
        let depth = hidden_depths(&c, &predicted);
        assert_eq!(depth.len(), c.clusters.len());
        assert!(depth.iter().all(|&d| d == COST_STRAIGHT), "{depth:?}");
    }
}
