//! Strategy `tsp`: the shortest open tour from the robot over every
//! frontier cluster, warm-started from the last decision's tour.

use crate::grid::CellPos;
use crate::nav::paircost::PathCostCache;
use crate::nav::{pairwise_costs, UNREACHABLE};
use crate::plan::{Candidates, Choice, Strategy};
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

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
    /// next one starts from as well ([`crate::tsp::warm`]).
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
        let warm = crate::tsp::warm::warm_order(previous, nodes, costs, reach_cells);
        crate::tsp::warm::solve_open_path_from(costs, 0, &warm, opts)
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
    fn plan(&mut self, c: &Candidates<'_>) -> Option<Choice> {
        let k = self.choose(c)?;
        // (one cluster is no tour, and leaves the last one for the warm start)
        let tour = match c.clusters.as_slice() {
            [one] => vec![one.representative],
            _ => self.previous.clone(),
        };
        Some(Choice::cluster(k).with_tour(tour))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::plan::FrontierParams;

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
}
