//! Exploration strategies behind one trait. A strategy sees only the robot's
//! own map, its pose and a seed (through [`Candidates`]), never ground truth.

use crate::fleet::PlanContext;
use crate::frontier::{cluster_frontiers, frontier_cells_with, FrontierCluster};
use crate::grid::{Cell, CellPos, Grid};
use crate::nav::{cost_to_m, distance_field, distance_field_nearest, pairwise_costs, DistanceField, UNREACHABLE};
use crate::paircost::PathCostCache;
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

/// How frontier cells are grouped into goals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierParams {
    /// Frontier cells closer than this (Chebyshev, cells) join one cluster.
    pub link_cells: u32,
    /// Clusters wider than this many cells are split (0 = never).
    pub max_extent_cells: u32,
    /// Ignore unknown cells flanked by observed obstacles (holes a ray skipped
    /// in a wall face), see [`crate::frontier::is_wall_hole`].
    pub ignore_wall_holes: bool,
}

impl Default for FrontierParams {
    fn default() -> Self {
        // At 0.2 m: cells within 0.4 m link, and no goal region wider than 4 m.
        Self { link_cells: 2, max_extent_cells: 20, ignore_wall_holes: true }
    }
}

/// A region around a goal that proved unreachable or unresolvable; frontier
/// cells inside it are ignored from then on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlacklistDisc {
    /// Centre cell.
    pub centre: CellPos,
    /// Radius in cells.
    pub radius_cells: f64,
}

/// Whether `p` lies in a disc of `blacklist`.
pub fn in_blacklist(p: CellPos, blacklist: &[BlacklistDisc]) -> bool {
    blacklist.iter().any(|b| {
        let dr = f64::from(p.row) - f64::from(b.centre.row);
        let dc = f64::from(p.col) - f64::from(b.centre.col);
        dr * dr + dc * dc <= b.radius_cells * b.radius_cells
    })
}

/// Remove from `cells` (linear indices of `map`) every cell in a disc of
/// `discs`: the same as `retain(|&i| !in_blacklist(map.pos(i), discs))`.
/// Ascending `cells` (a frontier) are filtered disc by disc, each disc
/// looking only at the cells of its own rows (one binary search a row), so
/// a fleet's claims cost their area, not frontier × robots.
pub fn retain_outside_discs(map: &Grid, cells: &mut Vec<usize>, discs: &[BlacklistDisc]) {
    if discs.is_empty() {
        return;
    }
    if discs.len() < 4 || !cells.is_sorted() {
        cells.retain(|&i| !in_blacklist(map.pos(i), discs));
        return;
    }
    let removed = in_discs(map, cells, discs);
    let mut k = 0;
    cells.retain(|_| {
        k += 1;
        !removed[k - 1]
    });
}

/// Which of the ascending `cells` lie in a disc of `discs` (by position in
/// `cells`), each disc looking only at the cells of its own rows.
pub fn in_discs(map: &Grid, cells: &[usize], discs: &[BlacklistDisc]) -> Vec<bool> {
    debug_assert!(cells.is_sorted());
    let (w, h) = (i64::from(map.width()), i64::from(map.height()));
    let mut removed = vec![false; cells.len()];
    for d in discs {
        let reach = d.radius_cells.max(0.0).ceil() as i64;
        let (cr, cc) = (i64::from(d.centre.row), i64::from(d.centre.col));
        let (c0, c1) = ((cc - reach).max(0), (cc + reach).min(w - 1));
        if c0 > c1 {
            continue;
        }
        for row in (cr - reach).max(0)..=(cr + reach).min(h - 1) {
            let (lo, hi) = ((row * w + c0) as usize, (row * w + c1) as usize);
            let from = cells.partition_point(|&i| i < lo);
            for (k, &i) in cells[from..].iter().enumerate().take_while(|(_, &i)| i <= hi) {
                if !removed[from + k] && in_blacklist(map.pos(i), std::slice::from_ref(d)) {
                    removed[from + k] = true;
                }
            }
        }
    }
    removed
}

/// Everything a strategy may look at for one decision.
#[derive(Debug)]
pub struct Candidates<'a> {
    /// The robot's own map.
    pub map: &'a Grid,
    /// The robot's cell.
    pub robot: CellPos,
    /// Reachable frontier clusters (blacklisted cells removed).
    pub clusters: Vec<FrontierCluster>,
    /// Path cost (cost units) from the robot to each cluster's representative.
    pub robot_cost: Vec<u32>,
    /// Distance field from the robot over the known-free map.
    pub field: DistanceField,
    /// Frontier clusters (or parts of them) that cannot be reached from the robot.
    pub unreachable_clusters: usize,
    /// Seed for any randomness in this decision.
    pub seed: u64,
    /// What the other decisions made on `map` share with this one (a
    /// coordinator pass): frontier, path costs, prediction, rooms.
    pub shared: PlanContext<'a>,
}

impl<'a> Candidates<'a> {
    /// Frontiers, clusters and path costs of one decision.
    pub fn prepare(
        map: &'a Grid,
        robot: CellPos,
        blacklist: &[BlacklistDisc],
        params: &FrontierParams,
        seed: u64,
    ) -> Self {
        let frontier = frontier_cells_with(map, params.ignore_wall_holes);
        Self::prepare_from(map, frontier, robot, blacklist, params, seed)
    }

    /// [`Candidates::prepare`] from the map's frontier cells, already known
    /// (a [`crate::frontier::FrontierSet`] kept with the map): ascending
    /// linear indices, equal to `frontier_cells_with(map, params.ignore_wall_holes)`.
    pub fn prepare_from(
        map: &'a Grid,
        mut frontier: Vec<usize>,
        robot: CellPos,
        blacklist: &[BlacklistDisc],
        params: &FrontierParams,
        seed: u64,
    ) -> Self {
        retain_outside_discs(map, &mut frontier, blacklist);
        let all = cluster_frontiers(map, &frontier, params.link_cells, params.max_extent_cells);
        Self::from_clusters(map, all, robot, seed)
    }

    /// The decision's candidates from its frontier clusters (blacklisted
    /// and claimed cells already left out), with the robot's whole
    /// distance field.
    pub fn from_clusters(map: &'a Grid, all: Vec<FrontierCluster>, robot: CellPos, seed: u64) -> Self {
        let field = distance_field(map, robot, &[]);
        let mut clusters = Vec::with_capacity(all.len());
        let mut robot_cost = Vec::with_capacity(all.len());
        let mut unreachable_clusters = 0;
        for c in all {
            // A cluster may straddle a wall: keep the reachable members only.
            let (near, far): (Vec<usize>, Vec<usize>) = c.cells.iter().partition(|&&i| field.cost(i) != UNREACHABLE);
            if !far.is_empty() {
                unreachable_clusters += 1;
            }
            if near.is_empty() {
                continue;
            }
            let c = if far.is_empty() { c } else { FrontierCluster::from_cells(map, near) };
            let rep = map.index(c.representative);
            robot_cost.push(field.cost(rep));
            clusters.push(c);
        }
        Self { map, robot, clusters, robot_cost, field, unreachable_clusters, seed, shared: PlanContext::default() }
    }

    /// [`Candidates::from_clusters`] for a strategy that looks only at the
    /// `nearest` clusters by path cost ([`Strategy::nearest_only`]): the
    /// clusters are those `nearest` (ties at the last one's cost included),
    /// in the order `from_clusters` gives them, with the same costs; the
    /// distance field is settled only that far (farther cells hold upper
    /// bounds). `components` labels `map`'s free cells
    /// ([`crate::nav::free_components`]): which clusters, or which of their
    /// cells, the robot can reach is read from it, not from a whole field.
    pub fn nearest_of(
        map: &'a Grid,
        all: Vec<FrontierCluster>,
        robot: CellPos,
        seed: u64,
        components: &[u32],
        nearest: usize,
    ) -> Self {
        let own = (map.get(robot) == Some(Cell::Free)).then(|| components[map.index(robot)]);
        let mut reachable = Vec::with_capacity(all.len());
        let mut unreachable_clusters = 0;
        for c in all {
            let (near, far): (Vec<usize>, Vec<usize>) = c.cells.iter().partition(|&&i| Some(components[i]) == own);
            if !far.is_empty() {
                unreachable_clusters += 1;
            }
            if near.is_empty() {
                continue;
            }
            reachable.push(if far.is_empty() { c } else { FrontierCluster::from_cells(map, near) });
        }
        let reps: Vec<usize> = reachable.iter().map(|c| map.index(c.representative)).collect();
        let (field, bound) = distance_field_nearest(map, robot, &reps, nearest);
        let mut clusters = Vec::with_capacity(nearest);
        let mut robot_cost = Vec::with_capacity(nearest);
        for (c, rep) in reachable.into_iter().zip(reps) {
            if field.cost(rep) <= bound && field.cost(rep) != UNREACHABLE {
                robot_cost.push(field.cost(rep));
                clusters.push(c);
            }
        }
        Self { map, robot, clusters, robot_cost, field, unreachable_clusters, seed, shared: PlanContext::default() }
    }

    /// Path cost in metres from the robot to cluster `k`.
    pub fn robot_cost_m(&self, k: usize) -> f64 {
        cost_to_m(self.robot_cost[k], self.map.resolution_m())
    }
}

/// An exploration strategy: picks the next goal cluster, or `None` to stop.
pub trait Strategy: Send {
    /// Short name used on the command line and in reports.
    fn name(&self) -> &'static str;
    /// Index into `c.clusters` of the next goal, `None` when there is none.
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize>;
    /// `Some(n)` when the choice depends only on the `n` nearest clusters
    /// by path cost and their order (ties at the same cost kept): decisions
    /// may then give it those alone ([`Candidates::nearest_of`]).
    /// `None` (the default): it looks at every cluster.
    fn nearest_only(&self) -> Option<usize> {
        None
    }
}

/// The frontier cluster with the smallest path cost.
#[derive(Debug, Default, Clone)]
pub struct Nearest;

impl Strategy for Nearest {
    fn name(&self) -> &'static str {
        "nearest"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        (0..c.clusters.len()).min_by_key(|&k| (c.robot_cost[k], k))
    }
    fn nearest_only(&self) -> Option<usize> {
        Some(1)
    }
}

/// Next best view after Umari & Mukhopadhyay (2017), as P² Explore uses it.
///
/// `utility(f) = gain_weight_per_m2 · IG(f) − C_N(f)`, where `IG(f)` is the
/// unknown area (m²) within `sensor_range_m` of the frontier representative
/// (counted whether or not it is visible from there) and `C_N` the path
/// length (m) on the known map. The frontier with the highest utility wins.
#[derive(Debug, Clone)]
pub struct Nbv {
    /// Radius (m) of the disc in which unknown cells count as gain.
    pub sensor_range_m: f64,
    /// Metres of path one square metre of unknown area is worth.
    pub gain_weight_per_m2: f64,
}

impl Default for Nbv {
    fn default() -> Self {
        Self { sensor_range_m: 12.0, gain_weight_per_m2: 0.1 }
    }
}

/// Counts of unknown cells per row prefix, for fast disc sums.
pub struct UnknownCounter {
    width: usize,
    height: usize,
    prefix: Vec<u32>,
}

impl UnknownCounter {
    /// Build the per-row prefix sums of cells equal to `target` (one pass).
    pub fn new(grid: &Grid, target: Cell) -> Self {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let mut prefix = vec![0u32; (w + 1) * h];
        for r in 0..h {
            let row = &grid.cells()[r * w..(r + 1) * w];
            let out = &mut prefix[r * (w + 1)..(r + 1) * (w + 1)];
            for c in 0..w {
                out[c + 1] = out[c] + u32::from(row[c] == target);
            }
        }
        Self { width: w, height: h, prefix }
    }

    /// Target cells within `radius` cells of `centre` (cells outside the grid
    /// not counted).
    pub fn disc(&self, centre: CellPos, radius: f64) -> u64 {
        let r = radius.floor() as i64;
        let (cr, cc) = (centre.row as i64, centre.col as i64);
        let mut total = 0u64;
        for dr in -r..=r {
            let row = cr + dr;
            if row < 0 || row >= self.height as i64 {
                continue;
            }
            let half = (radius * radius - (dr * dr) as f64).max(0.0).sqrt().floor() as i64;
            let lo = (cc - half).max(0) as usize;
            let hi = ((cc + half + 1).min(self.width as i64)).max(0) as usize;
            if lo < hi {
                let base = row as usize * (self.width + 1);
                total += (self.prefix[base + hi] - self.prefix[base + lo]) as u64;
            }
        }
        total
    }
}

impl Nbv {
    /// Utility of every candidate cluster, in metres.
    pub fn utilities(&self, c: &Candidates<'_>, unknown: &UnknownCounter) -> Vec<f64> {
        let res = c.map.resolution_m();
        let radius_cells = self.sensor_range_m / res;
        (0..c.clusters.len())
            .map(|k| {
                let gain_m2 = unknown.disc(c.clusters[k].representative, radius_cells) as f64 * res * res;
                self.gain_weight_per_m2 * gain_m2 - c.robot_cost_m(k)
            })
            .collect()
    }
}

impl Strategy for Nbv {
    fn name(&self) -> &'static str {
        "nbv"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        let unknown = UnknownCounter::new(c.map, Cell::Unknown);
        let u = self.utilities(c, &unknown);
        (0..u.len()).max_by(|&a, &b| u[a].total_cmp(&u[b]).then(b.cmp(&a)))
    }
}

/// Frontier TSP: the shortest open tour from the robot over all frontier
/// clusters (costs = path lengths on the known map); the first cluster of the
/// tour is the goal.
#[derive(Debug, Clone)]
pub struct FrontierTsp {
    /// Solver settings (the seed is mixed with each decision's seed).
    pub solver: SolverOptions,
    /// Path costs between representatives kept from the last decisions,
    /// where a coordinator pass does not share its own.
    costs: PathCostCache,
    /// The last decision's tour (its representatives in order), which the
    /// next one starts from as well ([`crate::warm`]).
    previous: Vec<CellPos>,
}

impl FrontierTsp {
    /// The strategy with these solver settings.
    pub fn with_solver(solver: SolverOptions) -> Self {
        Self { solver, costs: PathCostCache::default(), previous: Vec::new() }
    }

    /// This strategy with its path-cost searches (when it keeps its own
    /// costs) run on `threads` threads at once.
    pub fn with_search_threads(mut self, threads: usize) -> Self {
        self.costs = PathCostCache::with_threads(threads);
        self
    }
}

/// How far (m) a node may have moved since the last tour and keep its place
/// in the warm start.
pub const WARM_REACH_M: f64 = 2.0;

/// The open tour from node 0 on `costs` over `nodes` (node 0 the robot),
/// started from `previous` as well when there is one; `previous` becomes
/// this tour's nodes (without the robot), in order.
pub fn warm_tour(
    costs: &CostMatrix,
    nodes: &[CellPos],
    res_m: f64,
    previous: &mut Vec<CellPos>,
    opts: &SolverOptions,
) -> Vec<usize> {
    let s = if previous.is_empty() {
        solve_open_path(costs, 0, opts)
    } else {
        let reach_cells = (WARM_REACH_M / res_m).round().clamp(0.0, f64::from(u32::MAX)) as u32;
        let warm = crate::warm::warm_order(previous, nodes, costs, reach_cells);
        crate::warm::solve_open_path_from(costs, 0, &warm, opts)
    };
    *previous = s.order.iter().skip(1).filter_map(|&k| nodes.get(k).copied()).collect();
    s.order
}

impl Default for FrontierTsp {
    /// A light search per decision (50 kicks + 1 per n²/100): the tour is
    /// replanned at every decision, so its tail need not be polished.
    fn default() -> Self {
        Self::with_solver(SolverOptions { kicks: 50, kicks_per_node: 1, ..Default::default() })
    }
}

/// Pairwise path costs between cluster representatives (symmetric), plus the
/// robot as node 0. Unreachable pairs get a large finite cost.
pub fn cluster_cost_matrix(c: &Candidates<'_>) -> CostMatrix {
    let reps: Vec<CellPos> = c.clusters.iter().map(|k| k.representative).collect();
    let pair = match c.shared.costs {
        Some(cache) => cache.pairwise(c.map, &reps),
        None => pairwise_costs(c.map, &reps),
    };
    costs_with_robot(c, &pair)
}

/// [`cluster_cost_matrix`] from the representatives' pairwise costs `pair`.
fn costs_with_robot(c: &Candidates<'_>, pair: &[u32]) -> CostMatrix {
    let n = c.clusters.len();
    let big = 1e12;
    CostMatrix::from_fn(n + 1, |a, b| {
        let d = match (a, b) {
            (0, b) => c.robot_cost[b - 1],
            (_, 0) => 0,
            (a, b) => pair[(a - 1) * n + (b - 1)],
        };
        if d == UNREACHABLE {
            big
        } else {
            d as f64
        }
    })
}

impl Strategy for FrontierTsp {
    fn name(&self) -> &'static str {
        "tsp"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        match c.clusters.len() {
            0 => None,
            1 => Some(0),
            _ => {
                let m = match c.shared.costs {
                    Some(_) => cluster_cost_matrix(c),
                    None => {
                        let reps: Vec<CellPos> = c.clusters.iter().map(|k| k.representative).collect();
                        self.costs.refresh(c.map, Some(&reps));
                        costs_with_robot(c, &self.costs.pairwise(c.map, &reps))
                    }
                };
                let opts = SolverOptions { seed: self.solver.seed ^ c.seed, ..self.solver };
                let nodes: Vec<CellPos> =
                    std::iter::once(c.robot).chain(c.clusters.iter().map(|k| k.representative)).collect();
                let order = warm_tour(&m, &nodes, c.map.resolution_m(), &mut self.previous, &opts);
                order.get(1).map(|&k| k - 1)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// Filtering a frontier disc by disc removes exactly the cells in a disc.
        #[test]
        fn discs_remove_what_in_blacklist_says(
            seed in 0u64..100_000, w in 1u32..60, h in 1u32..60, n in 0usize..12, sorted: bool,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let cells: Vec<Cell> = (0..w * h).map(|_| if rng.below(3) == 0 { Cell::Unknown } else { Cell::Free }).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let mut frontier = crate::frontier::frontier_cells(&map);
            if !sorted {
                frontier.reverse();
            }
            let discs: Vec<BlacklistDisc> = (0..n)
                .map(|_| BlacklistDisc {
                    centre: CellPos::new(rng.below(u64::from(h) + 10) as u32, rng.below(u64::from(w) + 10) as u32),
                    radius_cells: rng.below(200) as f64 / 10.0,
                })
                .collect();
            let mut plain = frontier.clone();
            plain.retain(|&i| !in_blacklist(map.pos(i), &discs));
            retain_outside_discs(&map, &mut frontier, &discs);
            proptest::prop_assert_eq!(frontier, plain);
        }
    }

    // Robot at (3,1). Two frontiers: a near dead-end pocket on the left
    // column top, and a wide-open unknown area on the far right.
    const MAP: &str = "
        #??#########
        #.........??
        #.........??
        #.........??
        ############";

    #[test]
    fn nearest_picks_the_cheapest() {
        let g = Grid::from_ascii(MAP, 0.2).unwrap();
        let c = Candidates::prepare(&g, CellPos::new(3, 1), &[], &FrontierParams::default(), 0);
        assert_eq!(c.clusters.len(), 2);
        let k = Nearest.choose(&c).unwrap();
        let rep = c.clusters[k].representative;
        assert!(rep.row == 1 && rep.col <= 3, "the pocket at the top left, got {rep:?}");
    }

    #[test]
    fn nbv_prefers_gain() {
        let g = Grid::from_ascii(MAP, 0.2).unwrap();
        let c = Candidates::prepare(&g, CellPos::new(3, 1), &[], &FrontierParams::default(), 0);
        let mut nbv = Nbv { sensor_range_m: 1.0, gain_weight_per_m2: 100.0 };
        let k = nbv.choose(&c).unwrap();
        assert!(c.clusters[k].representative.col >= 8, "{:?}", c.clusters[k]);
    }

    #[test]
    fn tsp_visits_the_near_one_first_on_a_line() {
        let g = Grid::from_ascii(
            "
            ###############
            ?.............?
            ?.............?
            ###############",
            0.2,
        )
        .unwrap();
        let c = Candidates::prepare(&g, CellPos::new(1, 4), &[], &FrontierParams::default(), 0);
        assert_eq!(c.clusters.len(), 2);
        let k = FrontierTsp::default().choose(&c).unwrap();
        assert_eq!(c.clusters[k].representative.col, 1, "left end is closer: do it first, then sweep right");
    }

    #[test]
    fn blacklist_and_unreachable_are_excluded() {
        let g = Grid::from_ascii("?..#..?\n", 0.2).unwrap();
        let c = Candidates::prepare(&g, CellPos::new(0, 1), &[], &FrontierParams::default(), 0);
        assert_eq!((c.clusters.len(), c.unreachable_clusters), (1, 1));
        let bl = [BlacklistDisc { centre: CellPos::new(0, 1), radius_cells: 1.5 }];
        let c = Candidates::prepare(&g, CellPos::new(0, 1), &bl, &FrontierParams::default(), 0);
        assert_eq!(c.clusters.len(), 0);
        assert!(Nearest.choose(&c).is_none());
    }

    #[test]
    fn unknown_disc_counts() {
        let g = Grid::from_ascii("???\n???\n???\n", 1.0).unwrap();
        let u = UnknownCounter::new(&g, Cell::Unknown);
        assert_eq!(u.disc(CellPos::new(1, 1), 1.0), 5);
        assert_eq!(u.disc(CellPos::new(1, 1), 1.5), 9);
        assert_eq!(u.disc(CellPos::new(0, 0), 0.0), 1);
    }
}
