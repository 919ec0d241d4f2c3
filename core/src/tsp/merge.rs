//! Tour merging on the backbone: several iterated local searches, the
//! edges every one of them chose fixed, and a last search on what is left.
//!
//! One long iterated local search on a few hundred asymmetric nodes stops
//! improving long before its kicks run out: it has found its basin. Tours
//! from independent searches mostly agree, and the edges they all share
//! (the backbone) are nearly always in the best tour, while the edges they
//! disagree on are where the search is stuck. Contracting every backbone
//! path into one node leaves a smaller instance (`c(chain a → chain b)` is
//! the cost from the last node of `a` to the first of `b`; a chain's inner
//! cost is the same in every tour), on which the same kicks search far
//! more of the disagreement.
//!
//! The second search starts from the same tour as the first (with another
//! seed), the others from the nearest-neighbour tours of other start
//! nodes: searches from one start can share a basin that hides a better
//! tour (TSPLIB's kro124p: 1.91 % with one start, 0.14 % with these).
//!
//! With `T = kicks + kicks_per_node · n²/100`, the kicks of one search,
//! the first search makes 60 % of `T`, the other `runs − 1` searches 40 %
//! together and the contracted search 40 % (1.4 `T` in all, on a smaller
//! instance at the end). The result is never longer than the first
//! search's tour.

use crate::tsp::{iterated_local_search, nearest_neighbour_from, CostMatrix, SolverOptions};

/// Shares of the kick budget, in percent: first search, the other searches, the contracted search.
const FIRST_PERCENT: usize = 60;
const OTHERS_PERCENT: usize = 40;
const CONTRACTED_PERCENT: usize = 40;

/// Fewer chains than this and the contracted search is not worth making.
const MIN_CHAINS: usize = 8;

/// The best closed tour (every node once) found by `runs` searches from
/// `initial` (or the nearest-neighbour tour) merged on their backbone.
pub(crate) fn merged_search(
    costs: &CostMatrix,
    opts: &SolverOptions,
    initial: Option<Vec<usize>>,
    runs: usize,
) -> Vec<usize> {
    let n = costs.len();
    let total = opts.kicks.saturating_add(opts.kicks_per_node.saturating_mul(n * n) / 100);
    let with_kicks = |kicks: usize, seed: u64| SolverOptions { kicks, kicks_per_node: 0, seed, ..*opts };
    let first = iterated_local_search(costs, &with_kicks(total * FIRST_PERCENT / 100, opts.seed), initial.clone());
    let others = runs.saturating_sub(1);
    if others == 0 {
        return first;
    }
    let mut tours = vec![first];
    for r in 1..=others {
        // seeds far apart from the first search's and from each other
        let seed = opts.seed.wrapping_add((r as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let o = with_kicks(total * OTHERS_PERCENT / 100 / others, seed);
        // the second search starts where the first did; the others from
        // the nearest-neighbour tours of other nodes, another basin each
        let from = match &initial {
            None if r >= 2 => Some(nearest_neighbour_from(costs, r * n / runs)),
            _ => initial.clone(),
        };
        tours.push(iterated_local_search(costs, &o, from));
    }
    let best =
        tours.iter().min_by(|a, b| costs.tour_cost(a).total_cmp(&costs.tour_cost(b))).cloned().unwrap_or_default();
    let chains = backbone_chains(&tours, &best);
    if chains.len() < MIN_CHAINS {
        return best;
    }
    let last_of = |c: &Vec<usize>| c.last().copied().unwrap_or(0);
    let contracted =
        CostMatrix::from_fn(
            chains.len(),
            |a, b| {
                if a == b {
                    0.0
                } else {
                    costs.get(last_of(&chains[a]), chains[b][0])
                }
            },
        );
    // from the best tour, which is the chains in their order
    let o = with_kicks(total * CONTRACTED_PERCENT / 100, opts.seed ^ 0x5EED);
    let order = iterated_local_search(&contracted, &o, Some((0..chains.len()).collect()));
    let merged: Vec<usize> = order.iter().flat_map(|&c| chains[c].iter().copied()).collect();
    if costs.tour_cost(&merged) < costs.tour_cost(&best) {
        merged
    } else {
        best
    }
}

/// `best` cut into chains after every edge that not all `tours` share, in
/// its order: each chain a path of backbone edges. One chain (the whole
/// tour) when every edge is shared.
fn backbone_chains(tours: &[Vec<usize>], best: &[usize]) -> Vec<Vec<usize>> {
    let n = best.len();
    let succ: Vec<Vec<usize>> = tours
        .iter()
        .map(|t| {
            let mut s = vec![0usize; n];
            for k in 0..t.len() {
                s[t[k]] = t[(k + 1) % t.len()];
            }
            s
        })
        .collect();
    let shared = |v: usize| succ.iter().all(|s| s[v] == succ[0][v]);
    // start just after an edge that is not shared, so no chain wraps round
    let Some(start) = (0..n).find(|&k| !shared(best[k])).map(|k| (k + 1) % n) else {
        return vec![best.to_vec()];
    };
    let mut chains = Vec::new();
    let mut chain = Vec::new();
    for k in 0..n {
        let v = best[(start + k) % n];
        chain.push(v);
        if !shared(v) {
            chains.push(std::mem::take(&mut chain));
        }
    }
    if !chain.is_empty() {
        chains.push(chain);
    }
    chains
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// Points in a 1000 × 1000 square, each edge 0–300 dearer than the
    /// distance (the asymmetric instances of `bench/tsp_vs_lkh.py`).
    fn asymmetric(n: usize, seed: u64) -> CostMatrix {
        let mut rng = SplitMix64::new(seed);
        let pts: Vec<(f64, f64)> = (0..n).map(|_| (rng.unit_f64() * 1000.0, rng.unit_f64() * 1000.0)).collect();
        let noise: Vec<f64> = (0..n * n).map(|_| (rng.unit_f64() * 300.0).round()).collect();
        CostMatrix::from_fn(n, |i, j| (pts[i].0 - pts[j].0).hypot(pts[i].1 - pts[j].1) + noise[i * n + j])
    }

    fn is_tour(t: &[usize], n: usize) -> bool {
        let mut seen = vec![false; n];
        t.len() == n && t.iter().all(|&v| v < n && !std::mem::replace(&mut seen[v], true))
    }

    #[test]
    fn chains_cut_the_tour_after_every_edge_not_shared() {
        // 0→1→2→3→4→5→0 and 0→1→2→4→3→5→0 share 0→1, 1→2 and 5→0
        let a = vec![0, 1, 2, 3, 4, 5];
        let b = vec![0, 1, 2, 4, 3, 5];
        let chains = backbone_chains(&[a.clone(), b], &a);
        assert_eq!(chains, vec![vec![3], vec![4], vec![5, 0, 1, 2]]);
        assert_eq!(backbone_chains(&[a.clone(), a.clone()], &a), vec![a]);
    }

    /// Every node once, and never longer than the first search alone.
    #[test]
    fn merged_tours_visit_every_node_once_and_beat_their_first_search() {
        for seed in 0..12 {
            let n = 16 + (seed as usize * 13) % 70;
            let m = asymmetric(n, seed);
            let opts = SolverOptions { kicks: 30, kicks_per_node: 10, seed, ..Default::default() };
            let merged = merged_search(&m, &opts, None, 4);
            assert!(is_tour(&merged, n), "seed {seed}");
            let total = opts.kicks + opts.kicks_per_node * n * n / 100;
            let first_opts = SolverOptions { kicks: total * FIRST_PERCENT / 100, kicks_per_node: 0, ..opts };
            let first = iterated_local_search(&m, &first_opts, None);
            assert!(m.tour_cost(&merged) <= m.tour_cost(&first) + 1e-9, "seed {seed}");
        }
    }

    /// On open paths of 300 nodes (the room orders' kind) with `p2x tsp`'s
    /// kicks the merge pays: shorter on average than one search given as
    /// many kicks (1.4 × the budget), by 0.1 % at least.
    #[test]
    fn merging_beats_one_search_given_as_many_kicks_on_average() {
        let (mut merged_sum, mut single_sum) = (0.0, 0.0);
        for seed in 0..3 {
            let m = crate::tsp::open_costs(&asymmetric(300, 100 + seed), 0);
            let opts = SolverOptions { kicks: 20, kicks_per_node: 20, seed, ..Default::default() };
            merged_sum += m.tour_cost(&merged_search(&m, &opts, None, 4));
            let longer = SolverOptions { kicks: 28, kicks_per_node: 28, ..opts };
            single_sum += m.tour_cost(&iterated_local_search(&m, &longer, None));
        }
        assert!(merged_sum < single_sum * 0.999, "merged {merged_sum} vs single {single_sum}");
    }
}
