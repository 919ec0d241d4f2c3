//! Exact path costs between many pairs of cells, for the tour strategies:
//! searches on a padded copy of the free cells with shared buffers, and a
//! cache of pair costs that serves every decision on one map and survives
//! from one map to the next while the map only gains free cells.

use std::cell::RefCell;
use std::collections::{HashMap, HashSet};

use crate::grid::{Cell, CellPos, Grid};
use crate::nav::{BucketQueue, COST_DIAGONAL, COST_STRAIGHT, UNREACHABLE};

/// More cached pairs than this and the cache starts again.
const MAX_CACHED_PAIRS: usize = 1 << 20;

/// Exact path costs between cells, shared by the decisions made on one map
/// (the robots planned one after another in a coordinator pass share their
/// frontier representatives, so each pair is searched once) and kept from
/// one map to the next by [`PathCostCache::refresh`]. Path costs are
/// symmetric: a pair found from either end serves both.
///
/// Refreshing: a cost found on an earlier map stays exact unless a shorter
/// path now exists, and any such path passes through a cell that became
/// free or takes a diagonal step that one of those cells opened. With `d_X`
/// the cost to the nearest new free cell, such a path from `a` to `b` costs
/// at least `d_X(a) + d_X(b) − (2 · COST_STRAIGHT − COST_DIAGONAL)`; a kept
/// cost no larger than that is still exact, and every other pair is
/// searched again. A free cell that stops being free (a merged map) clears
/// the cache, as does a map of another size.
#[derive(Debug, Default)]
pub struct PathCostCache {
    pairs: RefCell<HashMap<(usize, usize), u32>>,
    map: Vec<Cell>,
    width: u32,
    /// The padded free cells of `map` and search buffers, kept up to date
    /// by `refresh` (no full-map allocation per search on a large map).
    searcher: RefCell<Option<(PaddedFree, PaddedSearch)>>,
}

impl Clone for PathCostCache {
    /// The costs and the map; the search buffers are built again when needed.
    fn clone(&self) -> Self {
        Self { pairs: self.pairs.clone(), map: self.map.clone(), width: self.width, searcher: RefCell::new(None) }
    }
}

impl PathCostCache {
    /// [`crate::nav::pairwise_costs`] of `cells` on `grid`, searching only the
    /// pairs not yet known (the same values, cell for cell). `grid` must be
    /// the map of the last [`PathCostCache::refresh`] (or the only map this
    /// cache has seen).
    pub fn pairwise(&self, grid: &Grid, cells: &[CellPos]) -> Vec<u32> {
        let refreshed = self.map.len() == grid.len() && self.width == grid.width();
        if refreshed {
            fill_pairs(&mut self.pairs.borrow_mut(), &mut self.searcher.borrow_mut(), grid, cells)
        } else {
            // never refreshed (one map only): buffers for this call alone
            fill_pairs(&mut self.pairs.borrow_mut(), &mut None, grid, cells)
        }
    }

    /// Bring the cache to `grid`: drop the pairs its changes since the last
    /// refresh may have shortened, and, with `keep_only`, every pair not
    /// between those cells.
    pub fn refresh(&mut self, grid: &Grid, keep_only: Option<&[CellPos]>) {
        let now = grid.cells();
        let pairs = self.pairs.get_mut();
        let searcher = self.searcher.get_mut();
        if let Some(cells) = keep_only {
            let wanted: HashSet<usize> = cells.iter().map(|&p| grid.index(p)).collect();
            pairs.retain(|(a, b), _| wanted.contains(a) && wanted.contains(b));
        }
        if self.map.len() != now.len() || self.width != grid.width() {
            pairs.clear();
            *searcher = None;
        } else {
            let mut gained = Vec::new();
            let mut lost = false;
            let w = grid.width() as usize;
            for (i, (&old, &new)) in self.map.iter().zip(now).enumerate() {
                if old != new {
                    lost |= old == Cell::Free;
                    if new == Cell::Free {
                        gained.push(i);
                    }
                    if let Some((padded, _)) = searcher.as_mut() {
                        let at = padded.index(CellPos::new((i / w) as u32, (i % w) as u32));
                        padded.free[at] = new == Cell::Free;
                    }
                }
            }
            if lost || pairs.len() > MAX_CACHED_PAIRS {
                pairs.clear();
            } else if !gained.is_empty() && !pairs.is_empty() {
                let (padded, search) = searcher.get_or_insert_with(|| searcher_for(grid));
                forget_shortened(pairs, padded, search, grid, &gained);
            }
        }
        self.map.clear();
        self.map.extend_from_slice(now);
        self.width = grid.width();
    }
}

/// Drop from `pairs` every cost that a path through the cells of `gained`
/// (linear indices, now free) may have shortened on `grid`.
fn forget_shortened(
    pairs: &mut HashMap<(usize, usize), u32>,
    padded: &PaddedFree,
    search: &mut PaddedSearch,
    grid: &Grid,
    gained: &[usize],
) {
    // a pair with no path may have one now: searched again
    pairs.retain(|_, d| *d != UNREACHABLE);
    let slack = 2 * COST_STRAIGHT - COST_DIAGONAL;
    // a cell further than this from every new cell keeps all its costs
    let bound = pairs.values().max().map_or(0, |&d| d.saturating_add(slack));
    let w = grid.width() as usize;
    let to_pad = |i: usize| padded.index(CellPos::new((i / w) as u32, (i % w) as u32));
    let sources: Vec<usize> = gained.iter().map(|&i| to_pad(i)).collect();
    let ends: HashSet<usize> = pairs.keys().flat_map(|&(a, b)| [a, b]).collect();
    let targets: Vec<usize> = ends.into_iter().map(to_pad).collect();
    // the search ends when every end is settled or beyond `bound`
    search.run_from(padded, &sources, &targets, bound);
    // settled costs up to `bound` are exact; beyond it, far enough
    let near_new = |i: usize| {
        let d = search.cost[to_pad(i)];
        if d <= bound {
            u64::from(d)
        } else {
            u64::MAX / 4
        }
    };
    pairs.retain(|&(a, b), d| u64::from(*d) + u64::from(slack) <= near_new(a) + near_new(b));
}

/// The `n × n` costs of `cells` from `pairs`, searching the pairs it lacks
/// (keys: the two linear indices, smaller first) and keeping them.
///
/// `searcher` holds the padded map of `grid` and search buffers when the
/// caller keeps them (built here when `None`).
fn fill_pairs(
    pairs: &mut HashMap<(usize, usize), u32>,
    searcher: &mut Option<(PaddedFree, PaddedSearch)>,
    grid: &Grid,
    cells: &[CellPos],
) -> Vec<u32> {
    let n = cells.len();
    let idx: Vec<usize> = cells.iter().map(|&p| grid.index(p)).collect();
    let key = |a: usize, b: usize| (a.min(b), a.max(b));
    for i in 0..n.saturating_sub(1) {
        let missing: Vec<usize> = (i + 1..n).filter(|&j| !pairs.contains_key(&key(idx[i], idx[j]))).collect();
        if missing.is_empty() {
            continue;
        }
        let (padded, search) = searcher.get_or_insert_with(|| searcher_for(grid));
        let targets: Vec<usize> = missing.iter().map(|&j| padded.index(cells[j])).collect();
        search.run(padded, padded.index(cells[i]), &targets, u32::MAX);
        for (&j, &t) in missing.iter().zip(&targets) {
            pairs.insert(key(idx[i], idx[j]), search.cost[t]);
        }
    }
    let mut out = vec![0u32; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let d = pairs.get(&key(idx[i], idx[j])).copied().unwrap_or(UNREACHABLE);
            out[i * n + j] = d;
            out[j * n + i] = d;
        }
    }
    out
}

/// The padded free cells of `grid` and search buffers of its size.
fn searcher_for(grid: &Grid) -> (PaddedFree, PaddedSearch) {
    let padded = PaddedFree::new(grid);
    let len = padded.free.len();
    (padded, PaddedSearch::new(len))
}

/// Lower the cost of cell `j` to `nd` if that is shorter, and queue it.
#[inline(always)]
fn relax(cost: &mut [u32], touched: &mut Vec<usize>, queue: &mut BucketQueue, j: usize, nd: u32) {
    if nd < cost[j] {
        if cost[j] == UNREACHABLE {
            touched.push(j);
        }
        cost[j] = nd;
        queue.push(nd, j as u32);
    }
}

/// Which cells are free, with a one-cell non-free border around the grid.
#[derive(Debug)]
pub(crate) struct PaddedFree {
    pub(crate) free: Vec<bool>,
    width: usize,
}

impl PaddedFree {
    pub(crate) fn new(grid: &Grid) -> Self {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let width = w + 2;
        let mut free = vec![false; width * (h + 2)];
        for (r, row) in grid.cells().chunks_exact(w.max(1)).enumerate().take(h) {
            let out = &mut free[(r + 1) * width + 1..(r + 1) * width + 1 + w];
            for (o, &c) in out.iter_mut().zip(row) {
                *o = c == Cell::Free;
            }
        }
        Self { free, width }
    }
    pub(crate) fn index(&self, p: CellPos) -> usize {
        (p.row as usize + 1) * self.width + p.col as usize + 1
    }
}

/// Dijkstra buffers reused from one search to the next.
#[derive(Debug)]
pub(crate) struct PaddedSearch {
    pub(crate) cost: Vec<u32>,
    target: Vec<bool>,
    touched: Vec<usize>,
    queue: BucketQueue,
}

impl PaddedSearch {
    pub(crate) fn new(len: usize) -> Self {
        Self { cost: vec![UNREACHABLE; len], target: vec![false; len], touched: Vec::new(), queue: BucketQueue::new() }
    }

    /// [`crate::nav::distance_field_within`] from `source` on `pad` (padded indices),
    /// into `self.cost`: the same steps in the same order, so the same costs.
    pub(crate) fn run(&mut self, pad: &PaddedFree, source: usize, stop_after: &[usize], max_cost: u32) {
        self.run_from(pad, &[source], stop_after, max_cost);
    }

    /// [`PaddedSearch::run`] from every free cell of `sources` at once (cost
    /// to the nearest of them).
    pub(crate) fn run_from(&mut self, pad: &PaddedFree, sources: &[usize], stop_after: &[usize], max_cost: u32) {
        for &t in &self.touched {
            self.cost[t] = UNREACHABLE;
        }
        self.touched.clear();
        self.queue.clear();
        let sources: Vec<usize> = sources.iter().copied().filter(|&s| pad.free[s]).collect();
        if sources.is_empty() {
            return;
        }
        let mut pending = 0usize;
        for &t in stop_after {
            if pad.free[t] && !self.target[t] {
                self.target[t] = true;
                pending += 1;
            }
        }
        let (free, w) = (&pad.free, pad.width);
        let (cost, touched, queue) = (&mut self.cost, &mut self.touched, &mut self.queue);
        for &source in &sources {
            if cost[source] != 0 {
                cost[source] = 0;
                touched.push(source);
                queue.push(0, source as u32);
            }
        }
        while let Some((d, i)) = queue.pop() {
            let i = i as usize;
            if d > max_cost {
                break;
            }
            if d > cost[i] {
                continue;
            }
            if self.target[i] {
                self.target[i] = false;
                pending -= 1;
                if pending == 0 {
                    break;
                }
            }
            let (up, down, left, right) = (free[i - w], free[i + w], free[i - 1], free[i + 1]);
            if up {
                relax(cost, touched, queue, i - w, d + COST_STRAIGHT);
            }
            if down {
                relax(cost, touched, queue, i + w, d + COST_STRAIGHT);
            }
            if left {
                relax(cost, touched, queue, i - 1, d + COST_STRAIGHT);
            }
            if right {
                relax(cost, touched, queue, i + 1, d + COST_STRAIGHT);
            }
            if up && left && free[i - w - 1] {
                relax(cost, touched, queue, i - w - 1, d + COST_DIAGONAL);
            }
            if up && right && free[i - w + 1] {
                relax(cost, touched, queue, i - w + 1, d + COST_DIAGONAL);
            }
            if down && left && free[i + w - 1] {
                relax(cost, touched, queue, i + w - 1, d + COST_DIAGONAL);
            }
            if down && right && free[i + w + 1] {
                relax(cost, touched, queue, i + w + 1, d + COST_DIAGONAL);
            }
        }
        // targets left unsettled (an early end) are cleared for the next search
        for &t in stop_after {
            self.target[t] = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::pairwise_costs;

    /// A static world revealed step by step (cells only turn from unknown to
    /// their true state), and sometimes a free cell walled in (as a merged
    /// map may): the incremental costs equal a fresh search at every step.
    #[test]
    fn incremental_costs_equal_fresh_ones_while_the_map_is_revealed() {
        let mut rng = crate::rng::SplitMix64::new(11);
        for round in 0..300 {
            let (w, h) = (6 + round % 11, 5 + round % 8);
            let truth: Vec<Cell> =
                (0..w * h).map(|_| if rng.below(3) == 0 { Cell::Occupied } else { Cell::Free }).collect();
            let mut seen = vec![Cell::Unknown; (w * h) as usize];
            let mut costs = PathCostCache::default();
            // the same cells asked for at every step (frontier representatives
            // persist), plus one that changes
            let pool: Vec<CellPos> =
                (0..8).map(|_| CellPos::new(rng.below(h as u64) as u32, rng.below(w as u64) as u32)).collect();
            for step in 0..12 {
                // reveal a random block; now and then wall in a free cell
                let (r0, c0) = (rng.below(h as u64) as u32, rng.below(w as u64) as u32);
                for r in r0..(r0 + 2).min(h) {
                    for c in c0..(c0 + 2).min(w) {
                        let i = (r * w + c) as usize;
                        seen[i] = truth[i];
                    }
                }
                if round % 5 == 0 && step == 6 {
                    if let Some(i) = seen.iter().position(|&c| c == Cell::Free) {
                        seen[i] = Cell::Occupied;
                    }
                }
                let g = Grid::from_cells(w, h, 0.2, seen.clone()).unwrap();
                let mut pick = pool.clone();
                pick.push(CellPos::new(rng.below(h as u64) as u32, rng.below(w as u64) as u32));
                pick.sort_by_key(|p| (p.row, p.col));
                pick.dedup();
                if step % 2 == 0 {
                    costs.refresh(&g, Some(&pick));
                } else {
                    costs.refresh(&g, None);
                }
                assert_eq!(costs.pairwise(&g, &pick), pairwise_costs(&g, &pick), "round {round} step {step}");
            }
        }
    }

    #[test]
    fn a_shared_cache_gives_the_pairwise_costs_of_every_subset() {
        let mut rng = crate::rng::SplitMix64::new(3);
        for round in 0..30 {
            let (w, h) = (8 + round % 9, 6 + round % 7);
            let cells: Vec<Cell> =
                (0..w * h).map(|_| if rng.below(4) == 0 { Cell::Occupied } else { Cell::Free }).collect();
            let g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let pool: Vec<CellPos> =
                (0..10).map(|_| CellPos::new(rng.below(h as u64) as u32, rng.below(w as u64) as u32)).collect();
            let cache = PathCostCache::default();
            for _ in 0..4 {
                // overlapping subsets in any order, as robots' clusters are
                let mut pick: Vec<CellPos> = pool.iter().copied().filter(|_| rng.below(3) > 0).collect();
                pick.dedup();
                if rng.below(2) == 0 {
                    pick.reverse();
                }
                assert_eq!(cache.pairwise(&g, &pick), pairwise_costs(&g, &pick), "round {round}");
            }
        }
    }
}
