//! Frontier cells (free cells 8-adjacent to unknown) and their clusters.

pub mod clusters;

use crate::grid::{Cell, CellPos, Grid, NEIGHBOURS_8};

/// Whether the cell at `pos` is a frontier: free with an unknown cell among its
/// 8 neighbours (cells outside the grid count as unknown).
pub fn is_frontier(grid: &Grid, pos: CellPos) -> bool {
    is_frontier_with(grid, pos, false)
}

/// An unknown cell inside a straight run of observed obstacles (two in line on
/// each side, `##?##` across or down): a hole a LiDAR ray skipped in a wall
/// face at a grazing angle, not an opening into unexplored space. A one-cell
/// gap with a single obstacle on a side (`.#?##`) is not a hole: it may be a
/// passage.
pub fn is_wall_hole(grid: &Grid, row: i64, col: i64) -> bool {
    let occ = |r: i64, c: i64| grid.get_signed(r, c) == Cell::Occupied;
    grid.get_signed(row, col) == Cell::Unknown
        && ((occ(row, col - 1) && occ(row, col - 2) && occ(row, col + 1) && occ(row, col + 2))
            || (occ(row - 1, col) && occ(row - 2, col) && occ(row + 1, col) && occ(row + 2, col)))
}

/// [`is_frontier`], optionally (`ignore_unobservable`) not counting unknown
/// neighbours that no sensor ray or move can reach from this cell: wall holes
/// (see [`is_wall_hole`]) and diagonal neighbours sealed off by occupied cells
/// on both shared sides (an inner wall corner).
pub fn is_frontier_with(grid: &Grid, pos: CellPos, ignore_unobservable: bool) -> bool {
    if grid.get(pos) != Some(Cell::Free) {
        return false;
    }
    let (r, c) = (pos.row as i64, pos.col as i64);
    NEIGHBOURS_8.iter().any(|&(dr, dc)| {
        let (rr, cc) = (r + dr, c + dc);
        if grid.get_signed(rr, cc) != Cell::Unknown {
            return false;
        }
        if !ignore_unobservable {
            return true;
        }
        let sealed = dr != 0
            && dc != 0
            && grid.get_signed(r + dr, c) == Cell::Occupied
            && grid.get_signed(r, c + dc) == Cell::Occupied;
        !sealed && !is_wall_hole(grid, rr, cc)
    })
}

/// Every frontier cell, as linear indices in ascending order.
pub fn frontier_cells(grid: &Grid) -> Vec<usize> {
    frontier_cells_with(grid, false)
}

/// [`is_frontier_with`] at (`r`, `c`), with a fast path for interior cells
/// when every unknown neighbour counts.
#[inline]
fn frontier_at(grid: &Grid, r: usize, c: usize, ignore_unobservable: bool) -> bool {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let cells = grid.cells();
    let i = r * w + c;
    if cells[i] != Cell::Free {
        return false;
    }
    let interior = r > 0 && c > 0 && r + 1 < h && c + 1 < w;
    if interior && !ignore_unobservable {
        [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1]
            .iter()
            .any(|&j| cells[j] == Cell::Unknown)
    } else {
        is_frontier_with(grid, CellPos::new(r as u32, c as u32), ignore_unobservable)
    }
}

/// Every frontier cell by [`is_frontier_with`], as linear indices in ascending order.
pub fn frontier_cells_with(grid: &Grid, ignore_unobservable: bool) -> Vec<usize> {
    let w = grid.width() as usize;
    let h = grid.height() as usize;
    let mut out = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let i = r * w + c;
            if frontier_at(grid, r, c, ignore_unobservable) {
                out.push(i);
            }
        }
    }
    out
}

/// How far (cells, Chebyshev) a cell's change reaches into the frontier
/// status of others: a neighbour, and a wall hole's two cells beyond it.
const FRONTIER_REACH: u32 = 3;

/// The frontier cells of a grid kept up to date block by block: after cells
/// of a rectangle change, only the cells within [`FRONTIER_REACH`] of it are
/// looked at again. Always equal to [`frontier_cells_with`] of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierSet {
    /// One bit per cell, row-major.
    bits: Vec<u64>,
    len: usize,
    width: u32,
    height: u32,
    ignore_unobservable: bool,
}

impl FrontierSet {
    /// The frontier of `grid`, by one full pass.
    pub fn new(grid: &Grid, ignore_unobservable: bool) -> Self {
        let mut set = Self {
            bits: vec![0; grid.len().div_ceil(64)],
            len: 0,
            width: grid.width(),
            height: grid.height(),
            ignore_unobservable,
        };
        for i in frontier_cells_with(grid, ignore_unobservable) {
            set.put(i, true);
        }
        set
    }

    fn put(&mut self, i: usize, on: bool) {
        let (word, bit) = (i / 64, 1u64 << (i % 64));
        let was = self.bits[word] & bit != 0;
        if was != on {
            self.bits[word] ^= bit;
            if on {
                self.len += 1;
            } else {
                self.len -= 1;
            }
        }
    }

    /// Cells of `grid` in the block of `height` × `width` cells from
    /// (`row0`, `col0`) have changed: bring the set up to date. A grid of
    /// another size is taken in full.
    pub fn update(&mut self, grid: &Grid, row0: u32, col0: u32, width: u32, height: u32) {
        if grid.width() != self.width || grid.height() != self.height {
            *self = Self::new(grid, self.ignore_unobservable);
            return;
        }
        if width == 0 || height == 0 || row0 >= self.height || col0 >= self.width {
            return;
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let r0 = row0.saturating_sub(FRONTIER_REACH) as usize;
        let c0 = col0.saturating_sub(FRONTIER_REACH) as usize;
        let r1 = (row0.saturating_add(height).saturating_add(FRONTIER_REACH) as usize).min(h);
        let c1 = (col0.saturating_add(width).saturating_add(FRONTIER_REACH) as usize).min(w);
        for r in r0..r1 {
            for c in c0..c1 {
                let i = r * w + c;
                self.put(i, frontier_at(grid, r, c, self.ignore_unobservable));
            }
        }
    }

    /// [`FrontierSet::update`] for several changed blocks `(row0, col0,
    /// width, height)`; when they cover more than half the grid, one full
    /// pass is cheaper and is taken instead (the result is the same).
    pub fn update_blocks(&mut self, grid: &Grid, blocks: &[(u32, u32, u32, u32)]) {
        let reach = 2 * FRONTIER_REACH as u64;
        let area: u64 = blocks.iter().map(|&(_, _, w, h)| (u64::from(w) + reach) * (u64::from(h) + reach)).sum();
        if area > grid.len() as u64 / 2 {
            *self = Self::new(grid, self.ignore_unobservable);
            return;
        }
        for &(row0, col0, width, height) in blocks {
            self.update(grid, row0, col0, width, height);
        }
    }

    /// The frontier cells, as linear indices in ascending order.
    pub fn cells(&self) -> Vec<usize> {
        let mut out = Vec::with_capacity(self.len);
        for (k, &word) in self.bits.iter().enumerate() {
            let mut rest = word;
            while rest != 0 {
                out.push(k * 64 + rest.trailing_zeros() as usize);
                rest &= rest - 1;
            }
        }
        out
    }

    /// Number of frontier cells.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no cell is a frontier.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

pub use clusters::{cluster_frontiers, FrontierCluster};

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// After any sequence of block edits, the incrementally kept set is
        /// the full recomputation, with and without unobservable neighbours.
        #[test]
        fn frontier_set_equals_full_recomputation_after_random_edits(
            seed in 0u64..100_000, w in 1u32..24, h in 1u32..24, edits in 1usize..12, ignore in proptest::bool::ANY,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            // half the cases wall-heavy, so that wall holes (`##?##`) occur
            let kinds = if seed % 2 == 0 {
                [Cell::Unknown, Cell::Free, Cell::Free, Cell::Occupied]
            } else {
                [Cell::Unknown, Cell::Free, Cell::Occupied, Cell::Occupied]
            };
            let pick = |rng: &mut crate::rng::SplitMix64| kinds[rng.below(4) as usize];
            let cells: Vec<Cell> = (0..w * h).map(|_| pick(&mut rng)).collect();
            let mut g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let mut set = FrontierSet::new(&g, ignore);
            for _ in 0..edits {
                let (r0, c0) = (rng.below(h as u64) as u32, rng.below(w as u64) as u32);
                let (bh, bw) = (1 + rng.below((h - r0) as u64) as u32, 1 + rng.below((w - c0) as u64) as u32);
                for r in r0..r0 + bh {
                    for c in c0..c0 + bw {
                        if rng.below(3) > 0 {
                            g.set(CellPos::new(r, c), pick(&mut rng));
                        }
                    }
                }
                if rng.below(2) == 0 {
                    set.update(&g, r0, c0, bw, bh);
                } else {
                    set.update_blocks(&g, &[(r0, c0, bw, bh)]);
                }
                proptest::prop_assert_eq!(set.cells(), frontier_cells_with(&g, ignore));
                proptest::prop_assert_eq!(set.len(), set.cells().len());
            }
        }
    }

    #[test]
    fn frontier_cells_border_unknown() {
        let g = Grid::from_ascii(
            "
            ?????
            ?...#
            ?...#
            #####",
            0.2,
        )
        .unwrap();
        let f: Vec<CellPos> = frontier_cells(&g).into_iter().map(|i| g.pos(i)).collect();
        // Every free cell of row 1 touches the unknown top row; (2,1) touches (1,0)/(2,0).
        assert_eq!(f, vec![CellPos::new(1, 1), CellPos::new(1, 2), CellPos::new(1, 3), CellPos::new(2, 1)]);
        assert!(!is_frontier(&g, CellPos::new(2, 2)));
        assert!(!is_frontier(&g, CellPos::new(0, 0)), "unknown cells are never frontiers");
    }

    #[test]
    fn unobservable_unknowns_are_ignored_when_asked() {
        // a room seen with one skipped wall-face cell at (1,3) and an unseen
        // inner corner at (1,1)
        let g = Grid::from_ascii(
            "
            #?######
            ??##?###
            ##....##
            ##....##
            ########",
            0.2,
        )
        .unwrap();
        assert!(is_wall_hole(&g, 1, 4));
        assert!(!is_wall_hole(&g, 1, 1));
        assert!(is_frontier(&g, CellPos::new(2, 2)), "plain rule: the sealed corner counts");
        assert!(is_frontier(&g, CellPos::new(2, 4)), "plain rule: the hole counts");
        assert!(!is_frontier_with(&g, CellPos::new(2, 2), true));
        assert!(frontier_cells_with(&g, true).is_empty());
        // an unknown opening two cells wide is a real frontier
        let g = Grid::from_ascii("#??##\n#...#\n#####\n", 0.2).unwrap();
        assert!(is_frontier_with(&g, CellPos::new(1, 2), true));
        // so is a one-cell gap next to a short wall stub (a possible passage)
        let g = Grid::from_ascii("??????\n.#?##?\n......\n", 0.2).unwrap();
        assert!(!is_wall_hole(&g, 1, 2));
        assert!(is_frontier_with(&g, CellPos::new(2, 2), true));
    }

    #[test]
    fn grid_edge_counts_as_unknown() {
        let g = Grid::from_ascii("..\n..\n", 0.2).unwrap();
        assert_eq!(frontier_cells(&g).len(), 4);
    }
}
