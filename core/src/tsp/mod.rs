//! Travelling-salesman solver for asymmetric costs: closed tours and open
//! paths from a fixed start.
//!
//! - `n <= exact_max_n` (default 12): Held–Karp dynamic programming, exact.
//! - larger: nearest-neighbour construction (or a given warm start,
//!   [`crate::tsp::warm`]), then iterated local search — the orientation-preserving
//!   3-opt segment swap ("or3opt", segments of any length, exact on
//!   asymmetric costs), Or-opt (segments of 1–3 nodes, kept or reversed) and
//!   2-opt (with the exact cost of the reversed segment) over 10-long
//!   candidate lists (out-edges, in-edges, round trips), first improvement,
//!   with don't-look bits and the gain criterion (a scan stops at the first
//!   new edge dearer than the one it replaces), all applied in place; kicked
//!   by local three-block exchanges (`A B C` → `C B A`), which no single
//!   move of the search undoes; the best tour is kept.
//!
//! With [`SolverOptions::merge_runs`], several such searches are merged on
//! the edges they all share (`crate::tsp::merge`).
//!
//! An open path from `start` is a closed tour on the same costs with every
//! edge back into `start` set to zero.

pub mod closure;
mod exact;
mod merge;
pub mod tsplib;
pub mod warm;

use crate::rng::SplitMix64;

/// A dense, possibly asymmetric cost matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct CostMatrix {
    n: usize,
    data: Vec<f64>,
}

impl CostMatrix {
    /// An `n × n` matrix from a function of (from, to).
    pub fn from_fn(n: usize, mut cost: impl FnMut(usize, usize) -> f64) -> Self {
        let mut data = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                data.push(if i == j { 0.0 } else { cost(i, j) });
            }
        }
        Self { n, data }
    }
    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.n
    }
    /// Whether the matrix has no nodes.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    /// Cost of the edge `from → to`.
    #[inline]
    pub fn get(&self, from: usize, to: usize) -> f64 {
        self.data[from * self.n + to]
    }
    /// Cost of a closed tour (returning to its first node).
    pub fn tour_cost(&self, tour: &[usize]) -> f64 {
        if tour.len() < 2 {
            return 0.0;
        }
        self.path_cost(tour) + self.get(tour[tour.len() - 1], tour[0])
    }
    /// Cost of an open path (no return).
    pub fn path_cost(&self, path: &[usize]) -> f64 {
        path.windows(2).map(|w| self.get(w[0], w[1])).sum()
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Largest instance solved exactly by Held–Karp.
    pub exact_max_n: usize,
    /// Iterated-local-search kicks after the first local optimum…
    pub kicks: usize,
    /// …plus this many × n²/100 (n nodes), so large instances get more.
    pub kicks_per_node: usize,
    /// Seed for the kicks.
    pub seed: u64,
    /// Searches merged on their backbone (`crate::tsp::merge`) within the
    /// same kick budget; 0 or 1: one search.
    pub merge_runs: usize,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self { exact_max_n: 12, kicks: 20, kicks_per_node: 5, seed: 1, merge_runs: 0 }
    }
}

/// A solution: node order and its cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Visiting order; a closed tour starts at node 0, an open path at its start.
    pub order: Vec<usize>,
    /// Total cost (closed tours include the edge back).
    pub cost: f64,
}

/// The shortest closed tour through all nodes, starting at node 0.
pub fn solve_tour(costs: &CostMatrix, opts: &SolverOptions) -> Solution {
    let n = costs.len();
    if n <= 3 {
        let order: Vec<usize> = (0..n).collect();
        let rev: Vec<usize> = std::iter::once(0).chain((1..n).rev()).collect();
        let (a, b) = (costs.tour_cost(&order), costs.tour_cost(&rev));
        return if b < a { Solution { order: rev, cost: b } } else { Solution { order, cost: a } };
    }
    let mut order = if n <= opts.exact_max_n {
        exact::held_karp(costs)
    } else if opts.merge_runs > 1 && n >= 16 {
        crate::tsp::merge::merged_search(costs, opts, None, opts.merge_runs)
    } else {
        iterated_local_search(costs, opts, None)
    };
    if let Some(k) = order.iter().position(|&v| v == 0) {
        order.rotate_left(k);
    }
    let cost = costs.tour_cost(&order);
    Solution { order, cost }
}

/// The shortest open path through all nodes starting at `start` (no return).
pub fn solve_open_path(costs: &CostMatrix, start: usize, opts: &SolverOptions) -> Solution {
    let n = costs.len();
    if n == 0 {
        return Solution { order: vec![], cost: 0.0 };
    }
    let open = open_costs(costs, start);
    let mut order = solve_tour(&open, opts).order;
    if let Some(k) = order.iter().position(|&v| v == start) {
        order.rotate_left(k);
    }
    let cost = costs.path_cost(&order);
    Solution { order, cost }
}

/// `costs` with every edge back into `start` free: an open path from
/// `start` is a closed tour on these.
pub(crate) fn open_costs(costs: &CostMatrix, start: usize) -> CostMatrix {
    CostMatrix::from_fn(costs.len(), |i, j| if j == start { 0.0 } else { costs.get(i, j) })
}

fn nearest_neighbour(costs: &CostMatrix) -> Vec<usize> {
    nearest_neighbour_from(costs, 0)
}

/// The nearest-neighbour tour from node `start` (`< n`).
pub(crate) fn nearest_neighbour_from(costs: &CostMatrix, start: usize) -> Vec<usize> {
    let n = costs.len();
    let mut used = vec![false; n];
    let mut order = vec![start];
    used[start] = true;
    for _ in 1..n {
        let cur = order[order.len() - 1];
        let mut best = (f64::INFINITY, usize::MAX);
        for (j, &u) in used.iter().enumerate() {
            if !u && costs.get(cur, j) < best.0 {
                best = (costs.get(cur, j), j);
            }
        }
        if best.1 == usize::MAX {
            best.1 = used.iter().position(|&u| !u).unwrap_or(0);
        }
        used[best.1] = true;
        order.push(best.1);
    }
    order
}

const EPS: f64 = 1e-9;

/// Most nodes a kick spans.
const KICK_WINDOW: usize = 50;

/// Longest segment an Or-opt move relocates (the segment swap moves longer
/// ones, unreversed).
const OR_OPT_MAX_LEN: usize = 3;

/// Candidate lists of every node, 10 long (all others when `n` ≤ 11).
struct Neighbours {
    /// Nearest by round-trip cost, for moves that reverse or relocate.
    both: Vec<Vec<usize>>,
    /// Cheapest edges out of the node (`i → j`).
    out: Vec<Vec<usize>>,
    /// Cheapest edges into the node (`j → i`).
    into: Vec<Vec<usize>>,
}

fn neighbour_lists(costs: &CostMatrix) -> Neighbours {
    let n = costs.len();
    let k = (n - 1).min(NEIGHBOURS);
    let lists = |key: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<usize>> {
        (0..n)
            .map(|i| {
                let mut others: Vec<usize> = (0..n).filter(|&j| j != i).collect();
                others.sort_by(|&a, &b| key(i, a).total_cmp(&key(i, b)));
                others.truncate(k);
                others
            })
            .collect()
    };
    Neighbours {
        both: lists(&|i, j| costs.get(i, j) + costs.get(j, i)),
        out: lists(&|i, j| costs.get(i, j)),
        into: lists(&|i, j| costs.get(j, i)),
    }
}

/// Length of every candidate list.
const NEIGHBOURS: usize = 10;

/// 2-opt (with the exact cost of the reversed segment) and Or-opt (segments of
/// 1–[`OR_OPT_MAX_LEN`] nodes moved next to a neighbour, either direction) over
/// neighbour lists, first improvement, until no move improves. Don't-look
/// bits: only nodes in `active`, and the ends of every edge a move changes,
/// are examined; with every node active, sweeps repeat until none moves.
fn local_search(costs: &CostMatrix, near: &Neighbours, tour: &mut Vec<usize>, active: &[usize]) {
    let n = tour.len();
    let mut fwd = vec![0.0; n + 1];
    let mut bwd = vec![0.0; n + 1];
    let mut pos = vec![0usize; n];
    let mut queued = vec![false; n];
    let mut queue = std::collections::VecDeque::with_capacity(n);
    for &v in active {
        if !queued[v] {
            queued[v] = true;
            queue.push_back(v);
        }
    }
    // positions are kept current over the span a move changed; the prefix
    // sums only 2-opt needs are brought up to date when it runs after a move
    for (k, &v) in tour.iter().enumerate() {
        pos[v] = k;
    }
    let mut sums_stale_from: Option<usize> = Some(0);
    // a search over every node ends at a true local optimum: it sweeps all
    // nodes again until a sweep changes nothing (a move can open one at a
    // node it did not touch)
    let sweep = active.len() >= n;
    let mut moved = false;
    loop {
        while let Some(a) = queue.pop_front() {
            queued[a] = false;
            let mut touched =
                or_opt_at(costs, near, tour, &pos, a).or_else(|| segment_swap_at(costs, near, tour, &pos, a));
            if touched.is_none() {
                if let Some(from) = sums_stale_from.take() {
                    // the edge into position `from` changed too
                    for k in from.saturating_sub(1)..n {
                        let (x, y) = (tour[k], tour[(k + 1) % n]);
                        fwd[k + 1] = fwd[k] + costs.get(x, y);
                        bwd[k + 1] = bwd[k] + costs.get(y, x);
                    }
                }
                touched = two_opt_at(costs, &near.both, tour, &pos, &fwd, &bwd, pos[a]);
            }
            if let Some(Applied { nodes, span: (lo, hi) }) = touched {
                moved = true;
                for (k, &v) in tour.iter().enumerate().take(hi + 1).skip(lo) {
                    pos[v] = k;
                }
                sums_stale_from = Some(sums_stale_from.map_or(lo, |f| f.min(lo)));
                for v in nodes.into_iter().chain([a]) {
                    if !queued[v] {
                        queued[v] = true;
                        queue.push_back(v);
                    }
                }
            }
        }
        if !(sweep && moved) {
            return;
        }
        moved = false;
        queued.fill(true);
        queue.extend(0..n);
    }
}

/// An applied move: the ends of the edges it changed, and the span of
/// positions (inclusive) whose nodes it moved.
struct Applied {
    nodes: Vec<usize>,
    span: (usize, usize),
}

/// Reverse `tour[lo+1..=hi]` if that shortens the tour; the ends of the
/// changed edges when applied.
fn try_reverse(
    costs: &CostMatrix,
    tour: &mut [usize],
    fwd: &[f64],
    bwd: &[f64],
    lo: usize,
    hi: usize,
) -> Option<Applied> {
    let n = tour.len();
    if hi < lo + 2 || (lo == 0 && hi == n - 1) {
        return None;
    }
    let (a, b, c, d) = (tour[lo], tour[lo + 1], tour[hi], tour[(hi + 1) % n]);
    let inner = (bwd[hi] - bwd[lo + 1]) - (fwd[hi] - fwd[lo + 1]);
    let delta = costs.get(a, c) + costs.get(b, d) - costs.get(a, b) - costs.get(c, d) + inner;
    if delta < -EPS {
        tour[lo + 1..=hi].reverse();
        return Some(Applied { nodes: vec![a, b, c, d], span: (lo + 1, hi) });
    }
    None
}

/// An improving 2-opt move that gives the node at position `i` a new edge to one of its neighbours.
fn two_opt_at(
    costs: &CostMatrix,
    near: &[Vec<usize>],
    tour: &mut [usize],
    pos: &[usize],
    fwd: &[f64],
    bwd: &[f64],
    i: usize,
) -> Option<Applied> {
    let n = tour.len();
    let a = tour[i];
    let round_trip = |u: usize, v: usize| costs.get(u, v) + costs.get(v, u);
    // gain criterion: the new edge must be shorter (both ways) than one of a's tour edges
    let bound = round_trip(a, tour[(i + 1) % n]).max(round_trip(a, tour[(i + n - 1) % n]));
    for &c in &near[a] {
        if round_trip(a, c) >= bound {
            break;
        }
        let j = pos[c];
        // new edge a→c: reverse the part between them (either side of i)
        let (lo, hi) = if j > i { (i, j) } else { (j, i) };
        let applied = try_reverse(costs, tour, fwd, bwd, lo, hi)
            .or_else(|| if j + 1 < i { try_reverse(costs, tour, fwd, bwd, j, i - 1) } else { None })
            .or_else(|| if i + 1 < j { try_reverse(costs, tour, fwd, bwd, i, j - 1) } else { None });
        if applied.is_some() {
            return applied;
        }
    }
    None
}

/// An improving Or-opt move of a segment that starts or ends at node `a`.
///
/// Gain criterion: a new edge next to the segment is only tried while it is
/// cheaper than what removing the segment saves (the lists are sorted, so
/// the scan stops there).
fn or_opt_at(costs: &CostMatrix, near: &Neighbours, tour: &mut [usize], pos: &[usize], a: usize) -> Option<Applied> {
    let n = tour.len();
    let at = pos[a];
    let max_len = OR_OPT_MAX_LEN.min(n.saturating_sub(3));
    for forward in [true, false] {
        // the segment grows from `a` forwards (a is its first node) or backwards (its last)
        let (mut inner_fwd, mut inner_bwd) = (0.0, 0.0);
        for len in 1..=max_len {
            if !forward && len == 1 {
                continue;
            }
            let s = if forward {
                at
            } else {
                match (at + 1).checked_sub(len) {
                    Some(s) => s,
                    None => break,
                }
            };
            if s + len > n {
                break;
            }
            if len > 1 {
                let (u, v) = if forward { (tour[s + len - 2], tour[s + len - 1]) } else { (tour[s], tour[s + 1]) };
                inner_fwd += costs.get(u, v);
                inner_bwd += costs.get(v, u);
            }
            let (first, last) = (tour[s], tour[s + len - 1]);
            let p = tour[(s + n - 1) % n];
            let q = tour[(s + len) % n];
            let saved = costs.get(p, first) + costs.get(last, q) - costs.get(p, q);
            let saved_flipped = saved + inner_fwd - inner_bwd;
            if saved.max(saved_flipped) <= EPS {
                continue;
            }
            let outside = |m: usize| !(m + 1 >= s && m < s + len) && (m + 1) % n != s;
            // whether the segment, put in after position m (flipped or not), shortens the tour
            let improves = |m: usize, flipped: bool| -> bool {
                if !outside(m) {
                    return false;
                }
                let (x, y) = (tour[m], tour[(m + 1) % n]);
                let add = if flipped {
                    costs.get(x, last) + costs.get(first, y) - costs.get(x, y) - saved_flipped
                } else {
                    costs.get(x, first) + costs.get(last, y) - costs.get(x, y) - saved
                };
                add < -EPS
            };
            // the scans, in order: (nodes coming into `end`, or else going out
            // of it; the segment end; whether the segment goes in flipped)
            let scans = [(true, first, false), (false, last, false), (true, last, true), (false, first, true)];
            // the first improving edge found: its start m, and whether the segment goes in flipped
            let found = scans.into_iter().take(if len > 1 { 4 } else { 2 }).find_map(|(into, end, flipped)| {
                let bound = if flipped { saved_flipped } else { saved };
                let list = if into { &near.into[end] } else { &near.out[end] };
                list.iter()
                    .take_while(|&&v| (if into { costs.get(v, end) } else { costs.get(end, v) }) < bound)
                    .map(|&v| if into { pos[v] } else { (pos[v] + n - 1) % n })
                    .find(|&m| improves(m, flipped))
                    .map(|m| (m, flipped))
            });
            if let Some((m, flipped)) = found {
                let (x, y) = (tour[m], tour[(m + 1) % n]);
                // the segment goes right after position m, in place
                let (lo, hi) = if m > s {
                    tour[s..=m].rotate_left(len);
                    (s, m)
                } else {
                    tour[m + 1..s + len].rotate_right(len);
                    (m + 1, s + len - 1)
                };
                if flipped {
                    let at = if m > s { m + 1 - len } else { m + 1 };
                    tour[at..at + len].reverse();
                }
                return Some(Applied { nodes: vec![p, first, last, q, x, y], span: (lo, hi) });
            }
        }
    }
    None
}

/// An improving orientation-preserving 3-opt move ("or3opt") at node `a`:
/// `a b…d c…e f` becomes `a c…e b…d f`, the two segments swapped with no
/// reversal, so it is exact on asymmetric costs and, unlike Or-opt, moves
/// segments of any length. New edges `a→c` (`c` a neighbour of `a`) and
/// `e→b` (`e` a neighbour of `b`); the ends of the changed edges when applied.
fn segment_swap_at(
    costs: &CostMatrix,
    near: &Neighbours,
    tour: &mut Vec<usize>,
    pos: &[usize],
    a: usize,
) -> Option<Applied> {
    let n = tour.len();
    if n < 4 {
        return None;
    }
    let i = pos[a];
    let rel = |v: usize| (pos[v] + n - i) % n;
    let at = |r: usize| tour[(i + r) % n];
    let b = at(1);
    let ab = costs.get(a, b);
    for &c in &near.out[a] {
        let g1 = ab - costs.get(a, c);
        if g1 <= EPS {
            break;
        }
        let rc = rel(c);
        if rc < 2 {
            continue;
        }
        let d = at(rc - 1);
        let base = g1 + costs.get(d, c);
        for &e in &near.into[b] {
            if base - costs.get(e, b) <= EPS {
                break;
            }
            let re = rel(e);
            if re < rc {
                continue;
            }
            let f = at((re + 1) % n);
            let gain = base + costs.get(e, f) - costs.get(e, b) - costs.get(d, f);
            if gain > EPS {
                let nodes = vec![a, b, c, d, e, f];
                if i + re < n {
                    // the two segments lie at i+1..=i+re: swap them in place
                    tour[i + 1..=i + re].rotate_left(rc - 1);
                    return Some(Applied { nodes, span: (i + 1, i + re) });
                }
                let mut out = Vec::with_capacity(n);
                out.push(a);
                out.extend((rc..=re).map(at));
                out.extend((1..rc).map(at));
                out.extend((re + 1..n).map(at));
                *tour = out;
                return Some(Applied { nodes, span: (0, n - 1) });
            }
        }
    }
    None
}

/// Iterated local search from `initial` (every node once), or from the
/// nearest-neighbour tour; the best closed tour found.
pub(crate) fn iterated_local_search(
    costs: &CostMatrix,
    opts: &SolverOptions,
    initial: Option<Vec<usize>>,
) -> Vec<usize> {
    let n = costs.len();
    let near = neighbour_lists(costs);
    let mut best = initial.unwrap_or_else(|| nearest_neighbour(costs));
    let everyone: Vec<usize> = (0..n).collect();
    local_search(costs, &near, &mut best, &everyone);
    let mut best_cost = costs.tour_cost(&best);
    let mut rng = SplitMix64::new(opts.seed);
    let mut current = best.clone();
    let mut current_cost = best_cost;
    for _ in 0..opts.kicks + opts.kicks_per_node * n * n / 100 {
        let (mut cand, active) = if n < 16 {
            // too small for a local kick to explore: restart from a shuffle
            let mut t = current.clone();
            for i in (2..n).rev() {
                t.swap(i, 1 + rng.below(i as u64) as usize);
            }
            (t, everyone.clone())
        } else {
            // three adjacent blocks A B C, close together (a window of at
            // most 50 nodes) so the kick stays local, put back as C B A:
            // orientation kept, and unlike a double bridge (A B → B A) no
            // single segment swap of the local search undoes it
            let window = (n - 1).min(KICK_WINDOW);
            let w0 = 1 + rng.below((n - window) as u64) as usize;
            let mut cuts = [0usize; 4];
            loop {
                for x in cuts.iter_mut() {
                    *x = w0 + rng.below(window as u64) as usize;
                }
                cuts.sort_unstable();
                if cuts[0] < cuts[1] && cuts[1] < cuts[2] && cuts[2] < cuts[3] {
                    break;
                }
            }
            let [a, b, c, d] = cuts;
            let mut t = Vec::with_capacity(n);
            t.extend_from_slice(&current[..a]);
            t.extend_from_slice(&current[c..d]);
            t.extend_from_slice(&current[b..c]);
            t.extend_from_slice(&current[a..b]);
            t.extend_from_slice(&current[d..]);
            let ends = [a, b, c, d].iter().flat_map(|&k| [current[k - 1], current[k % n]]).collect();
            (t, ends)
        };
        local_search(costs, &near, &mut cand, &active);
        let cost = costs.tour_cost(&cand);
        // accept improvements and, rarely, a slightly worse tour (0.5 %) to
        // leave a basin; the best tour is kept apart
        let worse_ok = rng.below(20) == 0 && cost < current_cost * 1.005;
        if cost <= current_cost + EPS || worse_ok {
            current = cand;
            current_cost = cost;
            if cost < best_cost - EPS {
                best = current.clone();
                best_cost = cost;
            }
        }
    }
    best
}

#[cfg(test)]
mod tests;
