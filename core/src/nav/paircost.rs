//! Exact path costs between many pairs of cells, for the tour strategies:
//! searches on a padded copy of the free cells with shared buffers, and a
//! cache of pair costs that serves every decision on one map and survives
//! from one map to the next while the map only gains free cells.

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::{HashMap, HashSet};

use crate::grid::{Cell, CellPos, Grid};
use crate::nav::{BucketQueue, COST_DIAGONAL, COST_STRAIGHT, UNREACHABLE};

/// Cells compared at once when a refresh looks for changed cells.
const DIFF_BLOCK: usize = 4096;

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
/// free or takes a diagonal step that one of those cells opened. The new
/// cells are grouped by the parts of the map they lie in (regions); with
/// `d_R` the cost to the nearest new free cell of region `R`, such a path
/// from `a` to `b` through `R` costs at least `d_R(a) + d_R(b) − (2 ·
/// COST_STRAIGHT − COST_DIAGONAL)`; a kept cost no larger than that for
/// every region is still exact, and every other pair is searched again. A
/// free cell that stops being free (a merged map) clears the cache, as does
/// a map of another size.
#[derive(Debug, Default)]
pub struct PathCostCache {
    pairs: RefCell<HashMap<(usize, usize), u32>>,
    map: Vec<Cell>,
    width: u32,
    /// The padded free cells of `map` and search buffers, kept up to date
    /// by `refresh` (no full-map allocation per search on a large map).
    searcher: RefCell<Option<(PaddedFree, PaddedSearch)>>,
    /// Searches run at once by [`PathCostCache::pairwise`] (1: one after another).
    threads: usize,
    /// Search buffers of the threads beyond the first, kept like `searcher`'s.
    helpers: RefCell<Vec<PaddedSearch>>,
}

impl Clone for PathCostCache {
    /// The costs and the map; the search buffers are built again when needed.
    fn clone(&self) -> Self {
        Self {
            pairs: self.pairs.clone(),
            map: self.map.clone(),
            width: self.width,
            searcher: RefCell::new(None),
            threads: self.threads,
            helpers: RefCell::new(Vec::new()),
        }
    }
}

impl PathCostCache {
    /// An empty cache whose searches run on `threads` threads at once (the
    /// costs are the same for any number: each search is exact and alone).
    pub fn with_threads(threads: usize) -> Self {
        Self { threads: threads.max(1), ..Self::default() }
    }

    /// Searches run at once (1 when built by `default`).
    pub fn threads(&self) -> usize {
        self.threads.max(1)
    }

    /// [`crate::nav::pairwise_costs`] of `cells` on `grid`, searching only the
    /// pairs not yet known (the same values, cell for cell). `grid` must be
    /// the map of the last [`PathCostCache::refresh`] (or the only map this
    /// cache has seen).
    pub fn pairwise(&self, grid: &Grid, cells: &[CellPos]) -> Vec<u32> {
        let refreshed = self.map.len() == grid.len() && self.width == grid.width();
        let mut helpers = self.helpers.borrow_mut();
        let threads = self.threads();
        if refreshed {
            fill_pairs(
                &mut self.pairs.borrow_mut(),
                &mut self.searcher.borrow_mut(),
                &mut helpers,
                threads,
                grid,
                cells,
            )
        } else {
            // never refreshed (one map only): buffers for this call alone
            fill_pairs(&mut self.pairs.borrow_mut(), &mut None, &mut Vec::new(), threads, grid, cells)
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
        let resized = self.map.len() != now.len() || self.width != grid.width();
        if resized {
            pairs.clear();
            *searcher = None;
            self.helpers.get_mut().clear();
            self.map.clear();
            self.map.extend_from_slice(now);
        } else {
            let mut gained = Vec::new();
            let mut lost = false;
            let w = grid.width() as usize;
            // blocks compared whole first (no early exit, so it vectorises):
            // on a large map most are unchanged; `self.map` becomes `now`
            for (b, (was, is)) in self.map.chunks_mut(DIFF_BLOCK).zip(now.chunks(DIFF_BLOCK)).enumerate() {
                if was.iter().zip(is).fold(0u8, |acc, (&x, &y)| acc | (x as u8 ^ y as u8)) == 0 {
                    continue;
                }
                for (k, (old, &new)) in was.iter_mut().zip(is).enumerate() {
                    if *old != new {
                        let i = b * DIFF_BLOCK + k;
                        lost |= *old == Cell::Free;
                        if new == Cell::Free {
                            gained.push(i);
                        }
                        if let Some((padded, _)) = searcher.as_mut() {
                            let at = padded.index(CellPos::new((i / w) as u32, (i % w) as u32));
                            padded.free[at] = new == Cell::Free;
                        }
                        *old = new;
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
        self.width = grid.width();
    }
}

/// Drop from `pairs` every cost that a path through the cells of `gained`
/// (linear indices, now free) may have shortened on `grid`.
///
/// Such a path passes through one region of new cells (or a diagonal one
/// of them opened) and costs at least `d_R(a) + d_R(b) − slack` with `d_R`
/// the cost to the nearest cell of that region `R`. One region per part of
/// the map that changed ([`gained_regions`]): robots revealing the map in
/// four places drop only the pairs a shorter path through one of those
/// places could join, not every pair with one end near each of two.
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
    let mut ends: Vec<usize> = pairs.keys().flat_map(|&(a, b)| [a, b]).collect();
    ends.sort_unstable();
    ends.dedup();
    // every pair's two ends are in `ends`
    let slot = |i: usize| ends.binary_search(&i).unwrap_or(0);
    let targets: Vec<usize> = ends.iter().map(|&i| to_pad(i)).collect();
    for region in gained_regions(gained, w) {
        let sources: Vec<usize> = region.iter().map(|&i| to_pad(i)).collect();
        // the search ends when every end is settled or beyond `bound`
        search.run_from(padded, &sources, &targets, bound);
        // settled costs up to `bound` are exact; beyond it, far enough
        let near: Vec<u64> = targets
            .iter()
            .map(|&t| match search.cost[t] {
                d if d <= bound => u64::from(d),
                _ => u64::MAX / 4,
            })
            .collect();
        pairs.retain(|&(a, b), d| u64::from(*d) + u64::from(slack) <= near[slot(a)] + near[slot(b)]);
        if pairs.is_empty() {
            break;
        }
    }
}

/// Side (cells) of the blocks that [`gained_regions`] groups new cells by.
const REGION_BLOCK: usize = 32;

/// More regions than this and the new cells are taken as one.
const MAX_REGIONS: usize = 6;

/// The cells of `gained` (linear indices on a map `width` cells wide)
/// grouped by the parts of the map that changed: the cells of
/// [`REGION_BLOCK`]-cell blocks that touch (side or corner) are one region.
/// Every cell is in exactly one region; all of them in one when there are
/// more than [`MAX_REGIONS`].
fn gained_regions(gained: &[usize], width: usize) -> Vec<Vec<usize>> {
    let width = width.max(1);
    let block = |i: usize| ((i / width) / REGION_BLOCK, (i % width) / REGION_BLOCK);
    let mut blocks: Vec<(usize, usize)> = gained.iter().map(|&i| block(i)).collect();
    blocks.sort_unstable();
    blocks.dedup();
    // each block's region: a flood over touching blocks
    let mut region = vec![usize::MAX; blocks.len()];
    let mut count = 0;
    for start in 0..blocks.len() {
        if region[start] != usize::MAX {
            continue;
        }
        region[start] = count;
        let mut stack = vec![start];
        while let Some(k) = stack.pop() {
            let (r, c) = blocks[k];
            for (nr, nc) in
                (r.saturating_sub(1)..=r + 1).flat_map(|nr| (c.saturating_sub(1)..=c + 1).map(move |nc| (nr, nc)))
            {
                if let Ok(j) = blocks.binary_search(&(nr, nc)) {
                    if region[j] == usize::MAX {
                        region[j] = count;
                        stack.push(j);
                    }
                }
            }
        }
        count += 1;
    }
    if count > MAX_REGIONS {
        return vec![gained.to_vec()];
    }
    let mut out = vec![Vec::new(); count];
    for &i in gained {
        if let Ok(k) = blocks.binary_search(&block(i)) {
            out[region[k]].push(i);
        }
    }
    out
}

/// The `n × n` costs of `cells` from `pairs`, searching the pairs it lacks
/// (keys: the two linear indices, smaller first) and keeping them.
///
/// `searcher` holds the padded map of `grid` and search buffers when the
/// caller keeps them (built here when `None`); `helpers`, the buffers of
/// the other `threads - 1` threads (grown here as needed).
fn fill_pairs(
    pairs: &mut HashMap<(usize, usize), u32>,
    searcher: &mut Option<(PaddedFree, PaddedSearch)>,
    helpers: &mut Vec<PaddedSearch>,
    threads: usize,
    grid: &Grid,
    cells: &[CellPos],
) -> Vec<u32> {
    let n = cells.len();
    let idx: Vec<usize> = cells.iter().map(|&p| grid.index(p)).collect();
    let key = |a: usize, b: usize| (a.min(b), a.max(b));
    let plan = search_plan(n, |i, j| pairs.contains_key(&key(idx[i], idx[j])));
    if !plan.is_empty() {
        let (padded, search) = searcher.get_or_insert_with(|| searcher_for(grid));
        let targets: Vec<(usize, Vec<usize>)> = plan
            .iter()
            .map(|(i, partners)| (padded.index(cells[*i]), partners.iter().map(|&j| padded.index(cells[j])).collect()))
            .collect();
        let found = run_searches(padded, search, helpers, threads, &targets);
        for ((i, partners), costs) in plan.iter().zip(found) {
            for (&j, d) in partners.iter().zip(costs) {
                pairs.insert(key(idx[*i], idx[j]), d);
            }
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

/// Which searches find the pairs of `0..n` that `known(i, j)` (`i < j`)
/// lacks: each source with the partners searched from it. A cost is the
/// same from either end, so the fewest sources that cover every missing
/// pair are wanted; greedily, the cell with the most missing pairs first
/// (the lowest index among equals), searched to all of them. With a few
/// new cells among many known ones, the new ones are the sources; with
/// none known, cell `i` searches to the cells after it.
fn search_plan(n: usize, known: impl Fn(usize, usize) -> bool) -> Vec<(usize, Vec<usize>)> {
    // `missing[i * n + j]`, both ways, and each cell's count of them
    let mut missing = vec![false; n * n];
    let mut count = vec![0usize; n];
    for i in 0..n {
        for j in i + 1..n {
            if !known(i, j) {
                (missing[i * n + j], missing[j * n + i]) = (true, true);
                count[i] += 1;
                count[j] += 1;
            }
        }
    }
    let mut plan = Vec::new();
    while let Some(i) = (0..n).filter(|&i| count[i] > 0).max_by_key(|&i| (count[i], Reverse(i))) {
        let partners: Vec<usize> = (0..n).filter(|&j| missing[i * n + j]).collect();
        for &j in &partners {
            (missing[i * n + j], missing[j * n + i]) = (false, false);
            count[j] -= 1;
        }
        count[i] = 0;
        plan.push((i, partners));
    }
    plan
}

/// The costs from each source of `searches` (padded indices) to its
/// targets, on `threads` threads at once (`search` and `helpers` their
/// buffers): the same costs, in the same order, for any number of threads.
fn run_searches(
    padded: &PaddedFree,
    search: &mut PaddedSearch,
    helpers: &mut Vec<PaddedSearch>,
    threads: usize,
    searches: &[(usize, Vec<usize>)],
) -> Vec<Vec<u32>> {
    let one = |search: &mut PaddedSearch, (source, targets): &(usize, Vec<usize>)| -> Vec<u32> {
        search.run(padded, *source, targets, u32::MAX);
        targets.iter().map(|&t| search.cost[t]).collect()
    };
    let threads = threads.clamp(1, searches.len().max(1));
    if threads == 1 {
        return searches.iter().map(|s| one(search, s)).collect();
    }
    while helpers.len() < threads - 1 {
        helpers.push(PaddedSearch::new(padded.free.len()));
    }
    // each thread takes the next search not taken yet
    let next = std::sync::atomic::AtomicUsize::new(0);
    let work = |search: &mut PaddedSearch| -> Vec<(usize, Vec<u32>)> {
        let mut done = Vec::new();
        loop {
            let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(s) = searches.get(k) else { return done };
            done.push((k, one(search, s)));
        }
    };
    let work = &work;
    // each search's costs in its slot; a search does not panic, but if one
    // did, its thread's share is searched again here
    let mut slots: Vec<Option<Vec<u32>>> = vec![None; searches.len()];
    std::thread::scope(|scope| {
        let others: Vec<_> = helpers[..threads - 1].iter_mut().map(|h| scope.spawn(move || work(h))).collect();
        let mine = work(search);
        for (k, costs) in others.into_iter().flat_map(|h| h.join().unwrap_or_default()).chain(mine) {
            slots[k] = Some(costs);
        }
    });
    slots.into_iter().zip(searches).map(|(slot, s)| slot.unwrap_or_else(|| one(search, s))).collect()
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
#[path = "paircost_tests.rs"]
mod tests;
