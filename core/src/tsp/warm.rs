//! Warm-started tours: a decision's tour starts again from the last one.
//!
//! Between two decisions the frontier moves a little: clusters shrink, a few
//! appear or vanish, their representatives shift. [`warm_order`] carries the
//! last tour over to this decision's nodes, and [`solve_open_path_from`]
//! searches from it as well as from scratch and keeps the shorter, so a warm
//! start never gives a longer path than a cold one on the same input.

use crate::grid::CellPos;
use crate::tsp::{iterated_local_search, open_costs, solve_open_path, CostMatrix, Solution, SolverOptions};

/// The last tour carried over to `nodes` (node 0 the fixed start; the order
/// returned starts with it).
///
/// A node takes the place in `previous` (the last tour's positions, in order,
/// without its start) of the position nearest to it, if one lies within
/// `reach_cells` (Chebyshev); nodes at the same place keep their index
/// order. Every other node goes where it lengthens the path least on
/// `costs` (cheapest insertion).
pub fn warm_order(previous: &[CellPos], nodes: &[CellPos], costs: &CostMatrix, reach_cells: u32) -> Vec<usize> {
    let n = nodes.len().min(costs.len());
    if n == 0 {
        return Vec::new();
    }
    let gap = |a: CellPos, b: CellPos| a.row.abs_diff(b.row).max(a.col.abs_diff(b.col));
    let mut placed: Vec<(usize, usize)> = Vec::new();
    let mut rest = Vec::new();
    for (k, &p) in nodes.iter().enumerate().take(n).skip(1) {
        let nearest = previous.iter().enumerate().map(|(i, &q)| (gap(p, q), i)).min();
        match nearest {
            Some((d, i)) if d <= reach_cells => placed.push((i, k)),
            _ => rest.push(k),
        }
    }
    placed.sort_unstable();
    let mut order: Vec<usize> = std::iter::once(0).chain(placed.into_iter().map(|(_, k)| k)).collect();
    for k in rest {
        // after position `at`: the extra cost of going order[at] → k → order[at + 1]
        let extra = |at: usize| match order.get(at + 1) {
            Some(&next) => costs.get(order[at], k) + costs.get(k, next) - costs.get(order[at], next),
            None => costs.get(order[at], k),
        };
        let best = (0..order.len()).map(|at| (extra(at), at)).min_by(|a, b| a.0.total_cmp(&b.0));
        let at = best.map_or(order.len() - 1, |(_, at)| at);
        order.insert(at + 1, k);
    }
    order
}

/// The shorter of [`solve_open_path`] and an iterated local search from
/// `warm` (an order of every node from `start`; anything else is ignored)
/// with half the kicks and none per node. Ties keep the warm path, so an
/// unchanged tour stays as it was.
pub fn solve_open_path_from(costs: &CostMatrix, start: usize, warm: &[usize], opts: &SolverOptions) -> Solution {
    let cold = solve_open_path(costs, start, opts);
    let n = costs.len();
    let mut seen = vec![false; n];
    let valid = warm.len() == n
        && warm.first() == Some(&start)
        && warm.iter().all(|&v| v < n && !std::mem::replace(&mut seen[v], true));
    if !valid || n <= opts.exact_max_n.max(3) {
        // Held–Karp (or trying every order) is exact already
        return cold;
    }
    let warm_opts = SolverOptions { kicks: opts.kicks / 2, kicks_per_node: 0, ..*opts };
    let mut order = iterated_local_search(&open_costs(costs, start), &warm_opts, Some(warm.to_vec()));
    if let Some(k) = order.iter().position(|&v| v == start) {
        order.rotate_left(k);
    }
    let cost = costs.path_cost(&order);
    if cost <= cold.cost {
        Solution { order, cost }
    } else {
        cold
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn random_matrix(n: usize, seed: u64) -> (Vec<CellPos>, CostMatrix) {
        let mut rng = SplitMix64::new(seed);
        let pts: Vec<CellPos> = (0..n).map(|_| CellPos::new(rng.below(200) as u32, rng.below(200) as u32)).collect();
        let noise: Vec<f64> = (0..n * n).map(|_| rng.unit_f64() * 20.0).collect();
        let costs = CostMatrix::from_fn(n, |i, j| {
            let (a, b) = (pts[i], pts[j]);
            f64::from(a.row.abs_diff(b.row) + a.col.abs_diff(b.col)) + noise[i * n + j]
        });
        (pts, costs)
    }

    proptest::proptest! {
        /// A warm start, from any order, never gives a longer path than the
        /// cold solve of the same input, and it is a path over every node
        /// from the start.
        #[test]
        fn warm_started_paths_are_never_longer_than_cold(
            seed in 0u64..100_000, n in 1usize..70, shuffle in proptest::bool::ANY, kicks in 0usize..30,
        ) {
            let (pts, costs) = random_matrix(n, seed);
            let opts = SolverOptions { kicks, kicks_per_node: 1, seed, ..Default::default() };
            let cold = solve_open_path(&costs, 0, &opts);
            // last decision's tour: the same nodes moved a little, or shuffled
            let mut rng = SplitMix64::new(seed ^ 7);
            let previous: Vec<CellPos> = if shuffle {
                let mut p = pts[1..].to_vec();
                for i in (1..p.len()).rev() {
                    p.swap(i, rng.below(i as u64 + 1) as usize);
                }
                p
            } else {
                let last = solve_open_path(&costs, 0, &SolverOptions { seed: seed + 1, ..opts });
                last.order[1..].iter().map(|&k| CellPos::new(pts[k].row + rng.below(3) as u32, pts[k].col)).collect()
            };
            let warm = warm_order(&previous, &pts, &costs, 2);
            let mut sorted = warm.clone();
            sorted.sort_unstable();
            proptest::prop_assert_eq!(sorted, (0..n).collect::<Vec<_>>());
            proptest::prop_assert_eq!(warm.first().copied(), (n > 0).then_some(0));
            let from = solve_open_path_from(&costs, 0, &warm, &opts);
            proptest::prop_assert!(from.cost <= cold.cost, "warm {} > cold {}", from.cost, cold.cost);
            proptest::prop_assert_eq!(from.order.first().copied(), (n > 0).then_some(0));
            proptest::prop_assert!((costs.path_cost(&from.order) - from.cost).abs() < 1e-6);
            let mut sorted = from.order.clone();
            sorted.sort_unstable();
            proptest::prop_assert_eq!(sorted, (0..n).collect::<Vec<_>>());
        }
    }

    /// The last tour, unchanged, is carried over as it was, and a node
    /// nowhere near it goes where it costs least.
    #[test]
    fn the_last_tour_is_carried_over_and_new_nodes_inserted_cheapest() {
        // a line of nodes 0..6 at columns 0, 10, …, 50; costs are distances
        let pts: Vec<CellPos> = (0..6).map(|k| CellPos::new(0, 10 * k)).collect();
        let costs = CostMatrix::from_fn(6, |i, j| f64::from(pts[i].col.abs_diff(pts[j].col)));
        // the last tour went 3, 1, 2, 4, 5 (odd, but it is what it was)
        let previous = [pts[3], pts[1], pts[2], pts[4], pts[5]];
        assert_eq!(warm_order(&previous, &pts, &costs, 0), vec![0, 3, 1, 2, 4, 5]);
        // node 5 is new (nothing near it before): it goes last, where it costs 10
        assert_eq!(warm_order(&previous[..4], &pts, &costs, 0), vec![0, 3, 1, 2, 4, 5]);
        // node 2 is new: it lies on the way from 0 to 3, where it costs
        // nothing (between 1 and 4 it would cost 10 + 20 − 30 = 0 as well,
        // but the first cheapest place is taken)
        let prev = [pts[3], pts[1], pts[4], pts[5]];
        assert_eq!(warm_order(&prev, &pts, &costs, 0), vec![0, 2, 3, 1, 4, 5]);
        // with a reach, a shifted position still holds its place
        let shifted = [CellPos::new(1, 31), pts[1], pts[2], pts[4], pts[5]];
        assert_eq!(warm_order(&shifted, &pts, &costs, 1), vec![0, 3, 1, 2, 4, 5]);
        assert_eq!(warm_order(&shifted, &pts, &costs, 0), vec![0, 1, 2, 3, 4, 5]);
    }
}
