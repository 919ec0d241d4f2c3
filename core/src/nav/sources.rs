//! The field from many sources at once: each free cell's cost to its
//! nearest source and which source that is (a geodesic Voronoi diagram).
//! One such search answers "which target is nearest, and by which path"
//! for every robot on the map, where a search from each robot would settle
//! the map once per robot.

use super::paircost::PaddedFree;
use super::{for_each_step, stored, BucketQueue, COST_DIAGONAL, COST_STRAIGHT, UNREACHABLE};
use crate::grid::{CellPos, Grid};

/// Costs and nearest sources from [`source_field`].
#[derive(Debug, Clone)]
pub struct SourceField {
    /// Cost + 1 per cell of the grid with a one-cell border (row-major,
    /// `width + 2` a row), 0 where no source reaches it.
    reached: Vec<u32>,
    /// The nearest source's index (into the sources given), where reached.
    label: Vec<u32>,
    /// The grid's width.
    width: usize,
}

/// A multi-source Dijkstra from the free cells of `sources` (linear
/// indices; others are ignored) over the free cells of `grid`, with the
/// moves and costs of [`super::distance_field`]: every cell reached gets
/// its cost to the nearest source and that source, the one of lowest index
/// among sources equally near. The cost from a cell to a source is the
/// cost from the source to the cell (the moves are symmetric).
pub fn source_field(grid: &Grid, sources: &[usize]) -> SourceField {
    source_field_until(grid, sources, &[])
}

/// [`source_field`] that ends once every free cell of `until` is settled
/// (all of the map when `until` is empty, or one of its cells is never
/// reached): the cells of `until` and every cell nearer its nearest source
/// than the farthest of them get their cost and source, and their routes
/// pass through such cells only; farther cells may hold upper bounds.
///
/// It runs on a copy of the free cells with a non-free border, as
/// [`super::pairwise_costs`] does: no bounds check or division a step.
pub fn source_field_until(grid: &Grid, sources: &[usize], until: &[usize]) -> SourceField {
    let width = grid.width() as usize;
    let pad = PaddedFree::new(grid);
    let w = width + 2;
    let to_pad = |i: usize| (i / width.max(1) + 1) * w + i % width.max(1) + 1;
    let n = grid.len();
    let free = &pad.free;
    let mut reached = vec![0u32; free.len()];
    let mut label = vec![u32::MAX; free.len()];
    let mut queue = BucketQueue::new();
    for (k, &s) in sources.iter().enumerate().filter(|&(_, &s)| s < n) {
        let s = to_pad(s);
        if free[s] && label[s] == u32::MAX {
            reached[s] = stored(0);
            label[s] = k as u32;
            queue.push(0, s as u32);
        }
    }
    let mut waiting = vec![0u64; free.len().div_ceil(64)];
    let mut pending = 0usize;
    for u in until.iter().filter(|&&u| u < n).map(|&u| to_pad(u)).filter(|&u| free[u]) {
        let bit = 1 << (u % 64);
        if waiting[u / 64] & bit == 0 {
            waiting[u / 64] |= bit;
            pending += 1;
        }
    }
    let bounded = pending > 0;
    // lower `j`'s cost to `nd` if shorter, or give it the lower label at an equal cost
    let relax = |reached: &mut [u32], label: &mut [u32], queue: &mut BucketQueue, j: usize, d: u32, li: u32| {
        let nd = stored(d);
        if reached[j] == 0 || nd < reached[j] {
            reached[j] = nd;
            label[j] = li;
            queue.push(d, j as u32);
        } else if nd == reached[j] && li < label[j] {
            label[j] = li;
        }
    };
    while let Some((d, i)) = queue.pop() {
        let i = i as usize;
        if stored(d) > reached[i] {
            continue;
        }
        if waiting[i / 64] & (1 << (i % 64)) != 0 {
            waiting[i / 64] &= !(1 << (i % 64));
            pending -= 1;
            if bounded && pending == 0 {
                break;
            }
        }
        // every cell one step nearer a source than `i` was settled before
        // it, so its label is final: the least over its nearest sources
        let li = label[i];
        let (up, down, left, right) = (free[i - w], free[i + w], free[i - 1], free[i + 1]);
        let (r, l, q) = (&mut reached, &mut label, &mut queue);
        if up {
            relax(r, l, q, i - w, d + COST_STRAIGHT, li);
        }
        if down {
            relax(r, l, q, i + w, d + COST_STRAIGHT, li);
        }
        if left {
            relax(r, l, q, i - 1, d + COST_STRAIGHT, li);
        }
        if right {
            relax(r, l, q, i + 1, d + COST_STRAIGHT, li);
        }
        if up && left && free[i - w - 1] {
            relax(r, l, q, i - w - 1, d + COST_DIAGONAL, li);
        }
        if up && right && free[i - w + 1] {
            relax(r, l, q, i - w + 1, d + COST_DIAGONAL, li);
        }
        if down && left && free[i + w - 1] {
            relax(r, l, q, i + w - 1, d + COST_DIAGONAL, li);
        }
        if down && right && free[i + w + 1] {
            relax(r, l, q, i + w + 1, d + COST_DIAGONAL, li);
        }
    }
    SourceField { reached, label, width }
}

impl SourceField {
    /// The padded index of grid cell `i`, if inside.
    fn padded(&self, i: usize) -> Option<usize> {
        let w = self.width.max(1);
        let p = (i / w + 1) * (self.width + 2) + i % w + 1;
        (p < self.reached.len()).then_some(p)
    }

    /// The nearest source of cell `i` (its index among the sources) and
    /// the cost to it; `None` where no source reaches `i`.
    pub fn nearest(&self, i: usize) -> Option<(usize, u32)> {
        let p = self.padded(i)?;
        let c = self.reached[p];
        (c != 0).then(|| (self.label[p] as usize, c - 1))
    }

    /// Cost at cell `i`, [`UNREACHABLE`] where no source reaches it.
    fn cost(&self, i: usize) -> u32 {
        self.nearest(i).map_or(UNREACHABLE, |(_, c)| c)
    }

    /// The nearest source's index at cell `i` (any value where unreached).
    fn label_of(&self, i: usize) -> usize {
        self.padded(i).map_or(usize::MAX, |p| self.label[p] as usize)
    }

    /// A shortest path from `from` to its nearest source (both included),
    /// by walking down the field through cells of the same nearest source;
    /// `None` where no source reaches `from`.
    pub fn route_from(&self, grid: &Grid, from: CellPos) -> Option<Vec<CellPos>> {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let mut i = grid.index(from);
        let (source, _) = self.nearest(i)?;
        let mut path = vec![from];
        while self.cost(i) != 0 {
            let mut next = None;
            for_each_step(grid.cells(), w, h, i, |j, step| {
                let down = self.cost(j) != UNREACHABLE && self.cost(j) + step == self.cost(i);
                if next.is_none() && down && self.label_of(j) == source {
                    next = Some(j);
                }
            });
            i = next?;
            path.push(grid.pos(i));
        }
        Some(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Cell;
    use crate::nav::distance_field;

    #[test]
    fn each_cell_goes_to_its_nearest_source_and_walls_keep_them_apart() {
        let map = Grid::from_ascii(
            "
            #########
            #...#...#
            #...#...#
            #.......#
            #########",
            0.2,
        )
        .unwrap();
        let (a, b) = (map.index(CellPos::new(1, 1)), map.index(CellPos::new(1, 7)));
        let field = source_field(&map, &[a, b]);
        assert_eq!(field.nearest(map.index(CellPos::new(2, 2))).map(|n| n.0), Some(0));
        assert_eq!(field.nearest(map.index(CellPos::new(2, 6))).map(|n| n.0), Some(1));
        assert_eq!(field.nearest(map.index(CellPos::new(0, 0))), None, "a wall is reached by none");
        let route = field.route_from(&map, CellPos::new(2, 6)).unwrap();
        assert_eq!(route.first(), Some(&CellPos::new(2, 6)));
        assert_eq!(route.last(), Some(&CellPos::new(1, 7)));
    }

    proptest::proptest! {
        /// Ended at some cells, the field gives them, and every cell their
        /// routes pass, the whole field's costs and sources.
        #[test]
        fn a_field_ended_early_is_exact_where_it_ended_and_along_the_routes(
            seed in 0u64..100_000, w in 2u32..30, h in 2u32..30, n in 1usize..6, m in 1usize..5,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(5) as usize]).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let pick = |rng: &mut crate::rng::SplitMix64| rng.below(map.len() as u64) as usize;
            let sources: Vec<usize> = (0..n).map(|_| pick(&mut rng)).collect();
            let until: Vec<usize> = (0..m).map(|_| pick(&mut rng)).collect();
            let whole = source_field(&map, &sources);
            let early = source_field_until(&map, &sources, &until);
            for &u in &until {
                proptest::prop_assert_eq!(early.nearest(u), whole.nearest(u));
                if let Some(route) = early.route_from(&map, map.pos(u)) {
                    for p in route {
                        proptest::prop_assert_eq!(early.nearest(map.index(p)), whole.nearest(map.index(p)));
                    }
                }
            }
        }

        /// Every cell's cost is the least of the single-source fields', its
        /// source the lowest-index one of that cost, and its route a path
        /// of free steps of that cost ending at that source.
        #[test]
        fn costs_sources_and_routes_are_those_of_one_field_per_source(
            seed in 0u64..100_000, w in 2u32..30, h in 2u32..30, n in 0usize..8,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(5) as usize]).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let sources: Vec<usize> = (0..n).map(|_| rng.below(map.len() as u64) as usize).collect();
            let singles: Vec<_> = sources.iter().map(|&s| distance_field(&map, map.pos(s), &[])).collect();
            let field = source_field(&map, &sources);
            for i in 0..map.len() {
                let best = singles.iter().enumerate().map(|(k, f)| (f.cost(i), k)).filter(|&(c, _)| c != UNREACHABLE).min();
                proptest::prop_assert_eq!(field.nearest(i).map(|(k, c)| (c, k)), best, "cell {}", i);
                let Some((cost, k)) = best else { continue };
                let route = field.route_from(&map, map.pos(i)).unwrap();
                proptest::prop_assert_eq!(route.last().copied(), Some(map.pos(sources[k])));
                let mut walked = 0;
                for pair in route.windows(2) {
                    let (a, b) = (pair[0], pair[1]);
                    proptest::prop_assert!(a.row.abs_diff(b.row) <= 1 && a.col.abs_diff(b.col) <= 1);
                    proptest::prop_assert_eq!(map.get(b), Some(Cell::Free));
                    walked += if a.row != b.row && a.col != b.col { crate::nav::COST_DIAGONAL } else { crate::nav::COST_STRAIGHT };
                }
                proptest::prop_assert_eq!(walked, cost);
            }
        }
    }
}
