//! `p2-tour`: a predictive planner that keeps the tour.
//!
//! The paper's rule (`p2`) makes one greedy choice per decision; the
//! frontier TSP (`tsp`) optimises the whole remaining tour but knows nothing
//! of what lies behind a frontier. `p2-tour` tours *with* the predicted
//! floor plan (FPUNet around every frontier cluster, merged by Algorithm 1):
//! it runs the oracle's viewpoint cover on the predicted map.
//! Targets are the cells unknown in the observed map and predicted free,
//! plus the unknown neighbours of every frontier cell (they must be seen for
//! the frontier to clear). Candidate viewpoints are the cluster
//! representatives and a lattice over the predicted-free unknown space; a
//! greedy set cover picks those whose rays (cast on the predicted map) see
//! the targets, and the open tour from the robot runs over them with path
//! costs on the predicted map. The goal is the frontier cluster through
//! which the tour's first viewpoint is entered. It falls back to the plain
//! frontier tour when the prediction gives it nothing to cover.
//!
//! Two other ways of touring with the prediction were measured on the 119
//! dev scenes and dropped because even with the ground truth as predictor
//! they were no shorter than `tsp` (README, "Prediction with the tour"): the
//! paper's room order followed by a tour of the first room's clusters
//! (1.24 × `tsp`), and the frontier tour with the predicted hidden depth
//! behind each cluster as a service cost (1.01 × `tsp`).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::explore::{warm_tour, FrontierTsp};
use crate::grid::rays::RayTable;
use crate::grid::{Cell, CellPos, Grid, NEIGHBOURS_8};
use crate::nav::{distance_field, octile, pairwise_costs_within, DistanceField, COST_STRAIGHT, UNREACHABLE};
use crate::plan::{Candidates, Strategy};
use crate::predict::{Prediction, Predictor};
use crate::tsp::{CostMatrix, SolverOptions};

/// A large finite cost for pairs without a path.
const NO_PATH: f64 = 1e12;

/// Settings of `p2-tour`.
#[derive(Debug, Clone, PartialEq)]
pub struct TourParams {
    /// Sensor range (m) of the viewpoints' footprints.
    pub sensor_range_m: f64,
    /// Rays per footprint.
    pub rays: u32,
    /// Spacing (m) of the lattice of viewpoints in predicted space (0: no
    /// lattice, the representatives only).
    pub viewpoint_spacing_m: f64,
    /// A viewpoint inside the predicted space is chosen only while it sees at
    /// least this many new targets (a frontier representative for any).
    pub min_gain_cells: usize,
    /// Keep heading for the last chosen viewpoint inside the predicted space
    /// while it still sees `min_gain_cells` targets.
    pub commit: bool,
    /// Predicted-free targets count only where a path on the predicted map reaches them.
    pub reachable_targets_only: bool,
    /// Tour path costs are exact between viewpoints up to this far apart
    /// (m, on the predicted map); further pairs are estimated (infinite:
    /// every pair exact).
    pub exact_cost_radius_m: f64,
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
            exact_cost_radius_m: 24.0,
            solver: SolverOptions { kicks: 50, kicks_per_node: 1, ..Default::default() },
        }
    }
}

/// Strategy `p2-tour`: the viewpoint cover of the predicted map, toured.
pub struct P2Tour {
    /// Footprints, lattice, solver.
    pub params: TourParams,
    /// The floor-plan predictor.
    pub prediction: Prediction,
    rays: Option<(f64, RayTable)>,
    committed: Option<CellPos>,
    /// The last viewpoint tour (without the robot), the next one's warm start.
    previous: Vec<CellPos>,
    /// The plain frontier tour, kept so that it starts from its last tour too.
    fallback: FrontierTsp,
}

impl P2Tour {
    /// `p2-tour` with default settings on `predictor`.
    pub fn new(predictor: Box<dyn Predictor>) -> Self {
        let params = TourParams::default();
        let fallback = FrontierTsp::with_solver(params.solver);
        Self {
            params,
            prediction: Prediction::new(predictor),
            rays: None,
            committed: None,
            previous: Vec::new(),
            fallback,
        }
    }
}

impl Strategy for P2Tour {
    fn name(&self) -> &'static str {
        "p2-tour"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        match c.clusters.len() {
            0 => return None,
            1 => return Some(0),
            _ => {}
        }
        let predicted = c.predicted_map(&mut self.prediction);
        let solver = SolverOptions { seed: self.params.solver.seed ^ c.seed, ..self.params.solver };
        let res = c.map.resolution_m();
        if self.rays.as_ref().is_none_or(|(r, _)| *r != res) {
            self.rays = Some((res, RayTable::new(self.params.sensor_range_m / res, self.params.rays)));
        }
        let choice = match &self.rays {
            Some((_, rays)) => {
                let keep = Kept { committed: &mut self.committed, previous: &mut self.previous };
                coverage_choice(c, &predicted, rays, &self.params, &solver, keep)
            }
            None => None,
        };
        // (the fallback mixes in the decision's seed itself)
        self.fallback.solver = self.params.solver;
        choice.or_else(|| self.fallback.choose(c))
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

/// The open tour from `nodes[0]` over `nodes` with path costs on `map`;
/// returns the order without the start. Path costs are exact up to
/// `exact_cost`; a pair further apart costs its octile distance × 1.4 (at
/// least `exact_cost`): a far pair's exact cost barely moves the first steps
/// of the tour, and the searches stay local.
///
/// The tour starts from `previous` (the last one) as well, which it
/// replaces ([`warm_tour`]).
fn open_tour(
    map: &Grid,
    nodes: &[CellPos],
    exact_cost: u32,
    solver: &SolverOptions,
    previous: &mut Vec<CellPos>,
) -> Vec<usize> {
    let n = nodes.len();
    let pair = pairwise_costs_within(map, nodes, exact_cost);
    let costs = CostMatrix::from_fn(n, |a, b| match (a, b) {
        (_, 0) => 0.0,
        _ if pair[a * n + b] == UNREACHABLE => {
            if exact_cost == u32::MAX {
                NO_PATH
            } else {
                (1.4 * f64::from(octile(nodes[a], nodes[b]))).max(f64::from(exact_cost))
            }
        }
        _ => f64::from(pair[a * n + b]),
    });
    warm_tour(&costs, nodes, map.resolution_m(), previous, solver).into_iter().skip(1).collect()
}

/// What `p2-tour` keeps from one decision to the next.
pub struct Kept<'a> {
    /// The viewpoint it heads for, while it still has enough to show.
    pub committed: &'a mut Option<CellPos>,
    /// The last viewpoint tour (without the robot), the next one's warm start.
    pub previous: &'a mut Vec<CellPos>,
}

/// The cluster `p2-tour` heads for, `None` when no viewpoint
/// sees enough (the caller falls back to the frontier tour).
pub fn coverage_choice(
    c: &Candidates<'_>,
    predicted: &Grid,
    rays: &RayTable,
    params: &TourParams,
    solver: &SolverOptions,
    kept: Kept<'_>,
) -> Option<usize> {
    let Kept { committed, previous } = kept;
    let mut target = coverage_targets(c, predicted);
    let field = distance_field(predicted, c.robot, &[]);
    if params.reachable_targets_only {
        // predicted-free cells no predicted path reaches are noise, not rooms
        for (i, t) in target.iter_mut().enumerate() {
            if *t && predicted.cells()[i] == Cell::Free && field.cost(i) == UNREACHABLE {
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
        if params.commit && obs[i] == Cell::Unknown && field.cost(i) != UNREACHABLE {
            let mut stamp = vec![u32::MAX; predicted.len()];
            if footprint(predicted, rays, v, &target, &mut stamp, 0).len() >= min_gain.max(1) {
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
        (params.viewpoint_spacing_m > 0.0 && on_lattice && obs[i] == Cell::Unknown && field.cost(i) != UNREACHABLE)
            .then_some(p)
    }));
    let mut stamp = vec![u32::MAX; predicted.len()];
    let sets: Vec<Vec<u32>> = viewpoints
        .iter()
        .enumerate()
        .map(|(v, &p)| footprint(predicted, rays, p, &target, &mut stamp, v as u32))
        .collect();
    // a frontier is worth its visit for any target; a viewpoint inside the
    // predicted space only for `min_gain` of them
    let n = c.clusters.len();
    let chosen = greedy_cover(&sets, predicted.len(), |j| if j < n { 1 } else { min_gain });
    if chosen.is_empty() {
        return None;
    }
    let nodes: Vec<CellPos> = std::iter::once(c.robot).chain(chosen.iter().map(|&j| viewpoints[j])).collect();
    let exact_cost = match params.exact_cost_radius_m {
        r if r.is_finite() => (r / c.map.resolution_m() * f64::from(COST_STRAIGHT)).min(f64::from(u32::MAX - 1)) as u32,
        _ => u32::MAX,
    };
    let first = chosen[*open_tour(predicted, &nodes, exact_cost, solver, previous).first()? - 1];
    if first < c.clusters.len() {
        return Some(first);
    }
    *committed = Some(viewpoints[first]);
    Some(entry_cluster(c, predicted, &field, viewpoints[first]))
}

/// The targets a scan from `pos` on the predicted map sees, each once
/// (`stamp[i] == mark` marks those already listed).
fn footprint(
    predicted: &Grid,
    rays: &RayTable,
    pos: CellPos,
    target: &[bool],
    stamp: &mut [u32],
    mark: u32,
) -> Vec<u32> {
    let mut seen = Vec::new();
    rays.cast(predicted, pos, |i| {
        if target[i] && stamp[i] != mark {
            stamp[i] = mark;
            seen.push(i as u32);
        }
    });
    seen
}

/// The cluster through which the shortest path on the predicted map from
/// the robot to `goal` leaves the observed map (the nearest cluster to the
/// last observed cell on that path).
fn entry_cluster(c: &Candidates<'_>, predicted: &Grid, field: &DistanceField, goal: CellPos) -> usize {
    let path = field.path_to(predicted, goal).unwrap_or_default();
    let obs = c.map.cells();
    let entry = path.iter().take_while(|&&p| obs[c.map.index(p)] != Cell::Unknown).last().copied().unwrap_or(c.robot);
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
        let k = s.choose(&c).unwrap();
        let rep = c.clusters[k].representative;
        assert!(rep.col < 20, "the pocket in the robot's own room first, got {rep:?}");
        assert_eq!(s.choose(&c), Some(k), "the same choice for the same input");
    }

    #[test]
    fn cover_picks_the_fewest_sets_greedily() {
        let sets = vec![vec![0, 1], vec![1, 2, 3, 4], vec![4, 5], vec![0]];
        assert_eq!(greedy_cover(&sets, 6, |_| 1), vec![1, 0, 2]);
        assert_eq!(greedy_cover(&sets, 6, |_| 3), vec![1], "sets that see too little are left out");
        assert_eq!(greedy_cover(&sets, 6, |j| if j == 2 { 1 } else { 3 }), vec![1, 2]);
    }
}
