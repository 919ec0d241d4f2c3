//! Navigation cost over known-free cells: 8-connected, steps of 1 and √2
//! cells, no corner cutting past a non-free cell. Dijkstra distance fields for
//! many goals, A* for one.
//!
//! Costs are integers in [`COST_STRAIGHT`] units per cell side so that path
//! extraction is exact; [`cost_to_m`] converts them to metres.

mod nearest;
pub mod paircost;
mod sources;

pub use nearest::distance_field_nearest;
pub use sources::{source_field, source_field_until, SourceField};

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::grid::{Cell, CellPos, Grid, NEIGHBOURS_8};

/// Cost of a straight step.
pub const COST_STRAIGHT: u32 = 70;
/// Cost of a diagonal step (99/70 = 1.41429 ≈ √2).
pub const COST_DIAGONAL: u32 = 99;
/// Distance value of a cell that cannot be reached.
pub const UNREACHABLE: u32 = u32::MAX;

/// Convert an integer path cost to metres on a grid of `resolution_m`.
pub fn cost_to_m(cost: u32, resolution_m: f64) -> f64 {
    cost as f64 / COST_STRAIGHT as f64 * resolution_m
}

/// Neighbour steps of cell `i` that a robot may take: `(index, cost)`.
/// A diagonal step needs both orthogonal cells it passes to be free.
#[inline]
fn for_each_step(cells: &[Cell], width: usize, height: usize, i: usize, mut f: impl FnMut(usize, u32)) {
    let r = i / width;
    let c = i % width;
    let up = r > 0 && cells[i - width] == Cell::Free;
    let down = r + 1 < height && cells[i + width] == Cell::Free;
    let left = c > 0 && cells[i - 1] == Cell::Free;
    let right = c + 1 < width && cells[i + 1] == Cell::Free;
    if up {
        f(i - width, COST_STRAIGHT);
    }
    if down {
        f(i + width, COST_STRAIGHT);
    }
    if left {
        f(i - 1, COST_STRAIGHT);
    }
    if right {
        f(i + 1, COST_STRAIGHT);
    }
    if up && left && cells[i - width - 1] == Cell::Free {
        f(i - width - 1, COST_DIAGONAL);
    }
    if up && right && cells[i - width + 1] == Cell::Free {
        f(i - width + 1, COST_DIAGONAL);
    }
    if down && left && cells[i + width - 1] == Cell::Free {
        f(i + width - 1, COST_DIAGONAL);
    }
    if down && right && cells[i + width + 1] == Cell::Free {
        f(i + width + 1, COST_DIAGONAL);
    }
}

/// A monotone bucket queue (Dial's algorithm): step costs are at most [`COST_DIAGONAL`], so a
/// ring of `COST_DIAGONAL + 1` buckets holds every pending distance. Push and pop are O(1).
#[derive(Debug)]
pub(crate) struct BucketQueue {
    buckets: Vec<Vec<u32>>,
    current: u32,
    len: usize,
}

impl BucketQueue {
    const RING: u32 = COST_DIAGONAL + 1;

    pub(crate) fn new() -> Self {
        Self { buckets: (0..Self::RING).map(|_| Vec::new()).collect(), current: 0, len: 0 }
    }
    pub(crate) fn push(&mut self, dist: u32, item: u32) {
        self.buckets[(dist % Self::RING) as usize].push(item);
        self.len += 1;
    }
    /// Empty the queue and start again from distance 0.
    pub(crate) fn clear(&mut self) {
        for b in &mut self.buckets {
            b.clear();
        }
        self.current = 0;
        self.len = 0;
    }
    /// Pop an item of the smallest pending distance, with that distance.
    pub(crate) fn pop(&mut self) -> Option<(u32, u32)> {
        if self.len == 0 {
            return None;
        }
        loop {
            let b = (self.current % Self::RING) as usize;
            if let Some(item) = self.buckets[b].pop() {
                self.len -= 1;
                return Some((self.current, item));
            }
            self.current += 1;
        }
    }
}

/// Shortest-path costs from one source to every free cell.
#[derive(Debug, Clone)]
pub struct DistanceField {
    /// Cost + 1 per cell (row-major), 0 where no path was found: a field
    /// starts as zeroed memory, which the system hands out untouched, so a
    /// search on a large map pays for the cells it reaches, not the map.
    reached: Vec<u32>,
    /// The source cell.
    pub source: CellPos,
    width: usize,
}

/// A cost as a field stores it (`UNREACHABLE` → 0).
#[inline(always)]
fn stored(cost: u32) -> u32 {
    cost.wrapping_add(1)
}

impl DistanceField {
    /// A field of `len` cells, none reached.
    fn unreached(len: usize, source: CellPos, width: usize) -> Self {
        Self { reached: vec![0; len], source, width }
    }

    /// Cost to the cell of linear index `i`, [`UNREACHABLE`] where no path
    /// was found (or `i` is outside the map).
    #[inline]
    pub fn cost(&self, i: usize) -> u32 {
        self.reached.get(i).map_or(UNREACHABLE, |&c| c.wrapping_sub(1))
    }

    /// Cost to a cell, `None` when unreachable.
    pub fn cost_at(&self, pos: CellPos) -> Option<u32> {
        let c = self.cost(pos.row as usize * self.width + pos.col as usize);
        (c != UNREACHABLE).then_some(c)
    }

    /// The shortest path from the source to `goal`, both included, by walking
    /// down the field; `None` when the goal is unreachable.
    pub fn path_to(&self, grid: &Grid, goal: CellPos) -> Option<Vec<CellPos>> {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let mut i = grid.index(goal);
        if self.cost(i) == UNREACHABLE {
            return None;
        }
        let mut path = vec![goal];
        while self.cost(i) != 0 {
            i = self.step_back(grid, w, h, i)?;
            path.push(grid.pos(i));
        }
        path.reverse();
        Some(path)
    }

    /// The cell before cell `i` on the path [`Self::path_to`] walks from the
    /// source (`None` at the source or off the field).
    pub fn parent(&self, grid: &Grid, i: usize) -> Option<usize> {
        if self.cost(i) == UNREACHABLE || self.cost(i) == 0 {
            return None;
        }
        self.step_back(grid, grid.width() as usize, grid.height() as usize, i)
    }

    /// The first neighbour of `i` one step nearer the source.
    fn step_back(&self, grid: &Grid, w: usize, h: usize, i: usize) -> Option<usize> {
        let mut next = None;
        for_each_step(grid.cells(), w, h, i, |j, step| {
            if next.is_none() && self.cost(j) != UNREACHABLE && self.cost(j) + step == self.cost(i) {
                next = Some(j);
            }
        });
        next
    }
}

/// Dijkstra from `source` over free cells. When `stop_after` is non-empty the
/// search ends once all those cells are settled (others may stay
/// [`UNREACHABLE`] or hold upper bounds: costs of real, longer paths).
pub fn distance_field(grid: &Grid, source: CellPos, stop_after: &[usize]) -> DistanceField {
    distance_field_within(grid, source, stop_after, u32::MAX)
}

/// [`distance_field`] that also ends once every cell up to `max_cost` is
/// settled: cells beyond hold [`UNREACHABLE`] or upper bounds.
pub fn distance_field_within(grid: &Grid, source: CellPos, stop_after: &[usize], max_cost: u32) -> DistanceField {
    let cells = grid.cells();
    let mut pending = 0usize;
    let mut is_target = Vec::new();
    if !stop_after.is_empty() {
        is_target = vec![false; cells.len()];
        for &t in stop_after {
            if t < cells.len() && !is_target[t] && cells[t] == Cell::Free {
                is_target[t] = true;
                pending += 1;
            }
        }
    }
    settle_from(grid, source, |i, d| {
        if d > max_cost {
            return false;
        }
        if !is_target.is_empty() && std::mem::take(&mut is_target[i]) {
            pending -= 1;
            return pending > 0;
        }
        true
    })
}

/// Dijkstra from `source` over free cells (a bucket queue): `settled(i, d)`
/// sees each cell once, in order of cost, at its final cost `d`, before its
/// neighbours are relaxed; the search ends when it returns `false`. Cells
/// not settled hold [`UNREACHABLE`] or upper bounds (costs of real paths).
fn settle_from(grid: &Grid, source: CellPos, mut settled: impl FnMut(usize, u32) -> bool) -> DistanceField {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let cells = grid.cells();
    let mut field = DistanceField::unreached(cells.len(), source, w);
    if grid.get(source) != Some(Cell::Free) {
        return field;
    }
    let reached = &mut field.reached;
    let s = grid.index(source);
    let mut queue = BucketQueue::new();
    reached[s] = stored(0);
    queue.push(0, s as u32);
    while let Some((d, i)) = queue.pop() {
        let i = i as usize;
        if stored(d) > reached[i] {
            continue;
        }
        if !settled(i, d) {
            break;
        }
        for_each_step(cells, w, h, i, |j, step| {
            let nd = stored(d + step);
            if reached[j] == 0 || nd < reached[j] {
                reached[j] = nd;
                queue.push(d + step, j as u32);
            }
        });
    }
    field
}

/// Symmetric path costs between all pairs of `cells` (row-major `n × n`,
/// [`UNREACHABLE`] where no path exists): one early-stopping Dijkstra per
/// cell, each settling only the cells after it.
pub fn pairwise_costs(grid: &Grid, cells: &[CellPos]) -> Vec<u32> {
    pairwise_costs_within(grid, cells, u32::MAX)
}

/// [`pairwise_costs`] with every search ending at `max_cost`: a pair whose
/// path is not settled by then gets an upper bound found on the way, or
/// [`UNREACHABLE`] (it is either unreachable or costs more than `max_cost`).
///
/// The searches share their buffers (only the cells a search touched are
/// reset, so a search costs the area it settles, not the map's size) and run
/// on a copy of the free cells with a non-free border (no bounds check, no
/// division per step); the costs are those of [`distance_field_within`],
/// cell for cell.
pub fn pairwise_costs_within(grid: &Grid, cells: &[CellPos], max_cost: u32) -> Vec<u32> {
    use crate::nav::paircost::{PaddedFree, PaddedSearch};
    let n = cells.len();
    let padded = PaddedFree::new(grid);
    let idx: Vec<usize> = cells.iter().map(|&p| padded.index(p)).collect();
    let mut search = PaddedSearch::new(padded.free.len());
    let mut pair = vec![0u32; n * n];
    for i in 0..n.saturating_sub(1) {
        search.run(&padded, idx[i], &idx[i + 1..], max_cost);
        for j in i + 1..n {
            pair[i * n + j] = search.cost[idx[j]];
            pair[j * n + i] = search.cost[idx[j]];
        }
    }
    pair
}

/// Octile-distance lower bound between two cells, in cost units.
pub fn octile(a: CellPos, b: CellPos) -> u32 {
    let dr = a.row.abs_diff(b.row);
    let dc = a.col.abs_diff(b.col);
    let (lo, hi) = if dr < dc { (dr, dc) } else { (dc, dr) };
    lo * COST_DIAGONAL + (hi - lo) * COST_STRAIGHT
}

/// A* from `start` to `goal` over free cells: the path (both ends included)
/// and its cost, or `None` when no path exists.
pub fn astar(grid: &Grid, start: CellPos, goal: CellPos) -> Option<(Vec<CellPos>, u32)> {
    if grid.get(start) != Some(Cell::Free) || grid.get(goal) != Some(Cell::Free) {
        return None;
    }
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let cells = grid.cells();
    let mut g = vec![UNREACHABLE; cells.len()];
    let mut parent = vec![u32::MAX; cells.len()];
    let (s, t) = (grid.index(start), grid.index(goal));
    let mut heap = BinaryHeap::new();
    g[s] = 0;
    heap.push(Reverse((octile(start, goal), 0u32, s as u32)));
    while let Some(Reverse((_, d, i))) = heap.pop() {
        let i = i as usize;
        if d > g[i] {
            continue;
        }
        if i == t {
            let mut path = vec![goal];
            let mut k = t;
            while k != s {
                k = parent[k] as usize;
                path.push(grid.pos(k));
            }
            path.reverse();
            return Some((path, d));
        }
        for_each_step(cells, w, h, i, |j, step| {
            let nd = d + step;
            if nd < g[j] {
                g[j] = nd;
                parent[j] = i as u32;
                heap.push(Reverse((nd + octile(grid.pos(j), goal), nd, j as u32)));
            }
        });
    }
    None
}

/// Cells reachable from `source` by the same moves a robot makes.
pub fn reachable_mask(grid: &Grid, source: CellPos) -> Vec<bool> {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let cells = grid.cells();
    let mut seen = vec![false; cells.len()];
    if grid.get(source) != Some(Cell::Free) {
        return seen;
    }
    let s = grid.index(source);
    seen[s] = true;
    let mut stack = vec![s];
    while let Some(i) = stack.pop() {
        for_each_step(cells, w, h, i, |j, _| {
            if !seen[j] {
                seen[j] = true;
                stack.push(j);
            }
        });
    }
    seen
}

/// Label the connected components of free cells (robot moves). Returns a
/// label per cell (`u32::MAX` for non-free cells), numbered in row-major
/// order of each component's first cell, and the size of each label.
///
/// A diagonal move needs both cells beside it free, so the robot's moves
/// connect exactly the cells that 4-connected steps do: the labels are the
/// free cells' 4-connected components, found run by run
/// ([`crate::grid::raster::components4`]).
pub fn free_components(grid: &Grid) -> (Vec<u32>, Vec<usize>) {
    let cells = grid.cells();
    crate::grid::raster::components4(grid.width() as usize, grid.height() as usize, |i| cells[i] == Cell::Free)
}

/// Length in metres of a cell path (sum of straight and diagonal steps).
pub fn path_length_m(path: &[CellPos], resolution_m: f64) -> f64 {
    let steps = path.windows(2).fold(0.0, |sum, p| {
        let diagonal = p[0].row != p[1].row && p[0].col != p[1].col;
        sum + if diagonal { std::f64::consts::SQRT_2 } else { 1.0 }
    });
    steps * resolution_m
}

/// Whether two cells are 8-neighbours (or equal) – used by checks on paths.
pub fn adjacent(a: CellPos, b: CellPos) -> bool {
    NEIGHBOURS_8.iter().any(|&(dr, dc)| a.row as i64 + dr == b.row as i64 && a.col as i64 + dc == b.col as i64)
        || a == b
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROOM: &str = "
        #########
        #...#...#
        #...#...#
        #.......#
        #########";

    #[test]
    fn astar_goes_round_the_wall() {
        let g = Grid::from_ascii(ROOM, 0.2).unwrap();
        let (path, cost) = astar(&g, CellPos::new(1, 1), CellPos::new(1, 7)).unwrap();
        // Down-right diagonally to (3,3), along row 3 to (3,5), diagonally up to (1,7):
        // 4 diagonal + 2 straight steps.
        assert_eq!(cost, 4 * COST_DIAGONAL + 2 * COST_STRAIGHT);
        assert_eq!(path.first(), Some(&CellPos::new(1, 1)));
        assert_eq!(path.last(), Some(&CellPos::new(1, 7)));
        assert!(path.windows(2).all(|p| adjacent(p[0], p[1])));
        assert!((path_length_m(&path, 0.2) - (4.0 * 2f64.sqrt() + 2.0) * 0.2).abs() < 1e-9);
    }

    #[test]
    fn no_corner_cutting_and_unknown_blocks() {
        let g = Grid::from_ascii(
            "
            .#
            #.",
            0.2,
        )
        .unwrap();
        assert!(astar(&g, CellPos::new(0, 0), CellPos::new(1, 1)).is_none());
        let g = Grid::from_ascii("..?..\n", 0.2).unwrap();
        assert!(astar(&g, CellPos::new(0, 0), CellPos::new(0, 4)).is_none());
        assert!(astar(&g, CellPos::new(0, 0), CellPos::new(0, 2)).is_none(), "unknown goal");
    }

    #[test]
    fn field_matches_astar_and_paths_are_optimal() {
        let g = Grid::from_ascii(ROOM, 0.2).unwrap();
        let f = distance_field(&g, CellPos::new(1, 1), &[]);
        for (i, &c) in g.cells().iter().enumerate() {
            let p = g.pos(i);
            let a = astar(&g, CellPos::new(1, 1), p).map(|(_, d)| d);
            assert_eq!(f.cost_at(p), if c == Cell::Free { a } else { None });
            if let Some(path) = f.path_to(&g, p) {
                let steps: u32 = path
                    .windows(2)
                    .map(|w| if w[0].row != w[1].row && w[0].col != w[1].col { COST_DIAGONAL } else { COST_STRAIGHT })
                    .sum();
                assert_eq!(Some(steps), a);
            }
        }
    }

    #[test]
    fn early_stop_settles_targets() {
        let g = Grid::from_ascii(ROOM, 0.2).unwrap();
        let full = distance_field(&g, CellPos::new(1, 1), &[]);
        let t = g.index(CellPos::new(2, 2));
        let part = distance_field(&g, CellPos::new(1, 1), &[t]);
        assert_eq!(part.cost(t), full.cost(t));
    }

    /// Components the plain way: a search over the robot's own moves.
    fn free_components_by_moves(grid: &Grid) -> (Vec<u32>, Vec<usize>) {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let cells = grid.cells();
        let mut label = vec![u32::MAX; cells.len()];
        let mut sizes = Vec::new();
        let mut stack = Vec::new();
        for s in 0..cells.len() {
            if cells[s] != Cell::Free || label[s] != u32::MAX {
                continue;
            }
            let id = sizes.len() as u32;
            label[s] = id;
            stack.push(s);
            let mut size = 0;
            while let Some(i) = stack.pop() {
                size += 1;
                for_each_step(cells, w, h, i, |j, _| {
                    if label[j] == u32::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                });
            }
            sizes.push(size);
        }
        (label, sizes)
    }

    proptest::proptest! {
        /// The run-based labels are those of a search over robot moves,
        /// numbering and sizes included.
        #[test]
        fn free_components_follow_robot_moves(seed in 0u64..100_000, w in 1u32..40, h in 1u32..40) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Free, Cell::Free, Cell::Occupied, Cell::Unknown];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(4) as usize]).collect();
            let g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            proptest::prop_assert_eq!(free_components(&g), free_components_by_moves(&g));
        }
    }

    proptest::proptest! {
        /// On random grids: the field and A* agree, extracted paths are
        /// connected, free and as long as their cost says.
        #[test]
        fn field_astar_and_paths_agree(seed in 0u64..10_000, w in 3u32..14, h in 3u32..14) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let cells: Vec<Cell> = (0..w * h).map(|_| if rng.below(4) == 0 { Cell::Occupied } else { Cell::Free }).collect();
            let g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let src = CellPos::new(rng.below(h as u64) as u32, rng.below(w as u64) as u32);
            let f = distance_field(&g, src, &[]);
            for i in 0..g.len() {
                let p = g.pos(i);
                let a = astar(&g, src, p);
                proptest::prop_assert_eq!(f.cost_at(p), a.as_ref().map(|(_, d)| *d));
                if let Some(path) = f.path_to(&g, p) {
                    proptest::prop_assert!(path.windows(2).all(|s| adjacent(s[0], s[1])));
                    proptest::prop_assert!(path.iter().all(|&q| g.get(q) == Some(Cell::Free)));
                    let len = path_length_m(&path, 0.2);
                    let want = cost_to_m(f.cost(i), 0.2);
                    proptest::prop_assert!((len - want).abs() < 1e-3 * (1.0 + want), "{} vs {}", len, want);
                }
            }
        }

        /// The padded, buffer-sharing pairwise searches give exactly what one
        /// early-stopping `distance_field_within` per source gives, bounded
        /// or not, with cells repeated, blocked or outside the free space.
        #[test]
        fn padded_pairwise_equals_one_field_per_source(
            seed in 0u64..10_000, w in 1u32..20, h in 1u32..20, n in 0usize..9, bounded in proptest::bool::ANY,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Free, Cell::Free, Cell::Occupied, Cell::Unknown];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(4) as usize]).collect();
            let g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let pts: Vec<CellPos> =
                (0..n).map(|_| CellPos::new(rng.below(h as u64) as u32, rng.below(w as u64) as u32)).collect();
            let max_cost = if bounded { rng.below(6 * COST_STRAIGHT as u64) as u32 } else { u32::MAX };
            let pair = pairwise_costs_within(&g, &pts, max_cost);
            let idx: Vec<usize> = pts.iter().map(|&p| g.index(p)).collect();
            for i in 0..n {
                let f = distance_field_within(&g, pts[i], &idx[i + 1..], max_cost);
                for j in i + 1..n {
                    proptest::prop_assert_eq!(pair[i * n + j], f.cost(idx[j]), "pair {} {}", i, j);
                    proptest::prop_assert_eq!(pair[j * n + i], f.cost(idx[j]));
                }
            }
        }
    }

    #[test]
    fn pairwise_costs_match_full_fields() {
        let g = Grid::from_ascii(ROOM, 0.2).unwrap();
        let cells = [CellPos::new(1, 1), CellPos::new(1, 7), CellPos::new(3, 4), CellPos::new(0, 0)];
        let pair = pairwise_costs(&g, &cells);
        for (i, &a) in cells.iter().enumerate() {
            let full = distance_field(&g, a, &[]);
            for (j, &b) in cells.iter().enumerate() {
                let want = if i == j { 0 } else { full.cost(g.index(b)) };
                assert_eq!(pair[i * cells.len() + j], want, "{a:?} -> {b:?}");
            }
        }
    }

    #[test]
    fn bounded_pairwise_costs_are_exact_within_the_bound_and_never_too_low() {
        let g = Grid::from_ascii(ROOM, 0.2).unwrap();
        let cells =
            [CellPos::new(1, 1), CellPos::new(1, 7), CellPos::new(3, 4), CellPos::new(1, 2), CellPos::new(0, 0)];
        let exact = pairwise_costs(&g, &cells);
        for max_cost in [0, COST_STRAIGHT, 3 * COST_STRAIGHT, 10 * COST_STRAIGHT, u32::MAX] {
            let bounded = pairwise_costs_within(&g, &cells, max_cost);
            for (k, (&b, &e)) in bounded.iter().zip(&exact).enumerate() {
                if e <= max_cost {
                    assert_eq!(b, e, "pair {k} within {max_cost}");
                } else {
                    assert!(b == UNREACHABLE || b >= e, "pair {k}: {b} below the true {e}");
                }
            }
        }
    }

    #[test]
    fn reachable_mask_respects_walls() {
        let g = Grid::from_ascii("..#..\n..#..\n", 0.2).unwrap();
        let m = reachable_mask(&g, CellPos::new(0, 0));
        assert_eq!(m.iter().filter(|&&b| b).count(), 4);
        let (labels, sizes) = free_components(&g);
        assert_eq!(sizes, vec![4, 4]);
        assert_eq!(labels[2], u32::MAX);
    }
}
