//! Merging robots' observations into the coordinator's global grid.
//!
//! Merge rule: cell states form a join semilattice, unknown < free <
//! occupied, and the global state of a cell is the join (maximum) of every
//! report of it: occupied if any robot saw an obstacle there, else free if
//! any saw it free, else unknown. The join is commutative, associative and
//! idempotent, so the global grid does not depend on the order, repetition
//! or interleaving of the robots' tile messages (a property test checks it).

use crate::grid::{Cell, Grid};

/// Rank of a state in the merge order.
fn rank(c: Cell) -> u8 {
    match c {
        Cell::Unknown => 0,
        Cell::Free => 1,
        Cell::Occupied => 2,
    }
}

/// The join of two reports of one cell.
pub fn merge_cell(a: Cell, b: Cell) -> Cell {
    if rank(a) >= rank(b) {
        a
    } else {
        b
    }
}

/// Merge a `w`×`h` block of reported states with its top-left cell at
/// (`row0`, `col0`) into `grid`; cells outside the grid are ignored.
/// Returns how many cells changed.
pub fn merge_block(grid: &mut Grid, row0: u32, col0: u32, w: u32, h: u32, states: &[Cell]) -> usize {
    let (gw, gh) = (grid.width(), grid.height());
    let mut changed = 0;
    let cells = grid.cells_mut();
    for r in 0..h {
        let gr = row0 + r;
        if gr >= gh {
            break;
        }
        for c in 0..w {
            let gc = col0 + c;
            let Some(&s) = states.get((r * w + c) as usize) else { return changed };
            if gc >= gw {
                continue;
            }
            let i = (gr * gw + gc) as usize;
            let m = merge_cell(cells[i], s);
            if m != cells[i] {
                cells[i] = m;
                changed += 1;
            }
        }
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cell(k: u8) -> Cell {
        [Cell::Unknown, Cell::Free, Cell::Occupied][k as usize % 3]
    }

    #[test]
    fn occupied_beats_free_beats_unknown() {
        assert_eq!(merge_cell(Cell::Free, Cell::Unknown), Cell::Free);
        assert_eq!(merge_cell(Cell::Unknown, Cell::Occupied), Cell::Occupied);
        assert_eq!(merge_cell(Cell::Occupied, Cell::Free), Cell::Occupied);
    }

    #[test]
    fn blocks_merge_in_place_and_clip_at_the_border() {
        let mut g = Grid::from_ascii("???\n???", 0.2).unwrap();
        let n = merge_block(
            &mut g,
            1,
            1,
            3,
            2,
            &[Cell::Free, Cell::Occupied, Cell::Free, Cell::Free, Cell::Free, Cell::Free],
        );
        assert_eq!(n, 2);
        assert_eq!(g, Grid::from_ascii("???\n?.#", 0.2).unwrap());
    }

    proptest! {
        /// Any order (and any repetition) of the same reports gives the same grid.
        #[test]
        fn merge_is_order_independent(
            reports in proptest::collection::vec((0u32..3, 0u32..3, proptest::collection::vec(0u8..3, 4)), 1..12),
            seed in 0u64..1000,
        ) {
            let apply = |order: &[usize]| {
                let mut g = Grid::from_ascii("?????\n?????\n?????\n?????", 0.2).unwrap();
                for &k in order {
                    let (r, c, s) = &reports[k];
                    let states: Vec<Cell> = s.iter().map(|&v| cell(v)).collect();
                    merge_block(&mut g, *r, *c, 2, 2, &states);
                }
                g
            };
            let forward: Vec<usize> = (0..reports.len()).collect();
            let mut shuffled: Vec<usize> = forward.iter().rev().copied().chain(forward.iter().copied()).collect();
            let mut rng = crate::rng::SplitMix64::new(seed);
            for i in (1..shuffled.len()).rev() {
                let j = rng.below(i as u64 + 1) as usize;
                shuffled.swap(i, j);
            }
            prop_assert_eq!(apply(&forward), apply(&shuffled));
        }
    }
}
