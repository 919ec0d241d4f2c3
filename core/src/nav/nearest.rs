//! The field to the nearest of a set of targets: the search a decision that
//! looks at its nearest frontier clusters only makes.

use super::{settle_from, DistanceField, UNREACHABLE};
use crate::grid::{CellPos, Grid};

/// Dijkstra from `source` until the nearest `n` of `targets` are settled,
/// and every cell as near as the last of them (ties included); that cost is
/// returned with the field. Every cell the field gives a cost at most that
/// high is settled (its cost exact, its path by [`DistanceField::path_to`]
/// the one the whole field gives); farther cells hold upper bounds or
/// [`UNREACHABLE`]. With fewer than `n` reachable targets it is the whole
/// field and the cost is [`UNREACHABLE`].
///
/// (An A* toward the nearest of up to 32 targets, the same costs and
/// paths, halved the goals a second in a 1,000-robot load test: a heap and
/// an octile distance per target and cell cost more than it saved.)
pub fn distance_field_nearest(grid: &Grid, source: CellPos, targets: &[usize], n: usize) -> (DistanceField, u32) {
    if n == 0 {
        return (DistanceField::unreached(grid.len(), source, grid.width() as usize), 0);
    }
    // a bit per cell: a binary search per settled cell tripled the search
    let mut is_target = vec![0u64; grid.len().div_ceil(64)];
    for &t in targets {
        if let Some(word) = is_target.get_mut(t / 64) {
            *word |= 1 << (t % 64);
        }
    }
    let target = |i: usize| is_target[i / 64] & (1 << (i % 64)) != 0;
    let (mut found, mut bound) = (0, UNREACHABLE);
    let field = settle_from(grid, source, |i, d| {
        if d > bound {
            return false;
        }
        if target(i) {
            found += 1;
            if found == n {
                bound = d;
            }
        }
        true
    });
    (field, bound)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Cell;
    use crate::nav::distance_field;

    proptest::proptest! {
        /// The nearest `n` targets and every target as near get the whole
        /// field's costs and paths, the cost returned is the `n`-th
        /// smallest, and no farther target is given a cost that high.
        #[test]
        fn the_nearest_targets_have_the_whole_field_s_costs_and_paths(
            seed in 0u64..100_000, w in 2u32..40, h in 2u32..40, targets in 0usize..60, n in 1usize..6,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(5) as usize]).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let source = map.pos(rng.below(map.len() as u64) as usize);
            let targets: Vec<usize> = (0..targets).map(|_| rng.below(map.len() as u64) as usize).collect();
            let whole = distance_field(&map, source, &[]);
            let (field, bound) = distance_field_nearest(&map, source, &targets, n);
            let mut distinct: Vec<usize> = targets.clone();
            distinct.sort_unstable();
            distinct.dedup();
            let mut reachable: Vec<u32> = distinct.iter().map(|&t| whole.cost(t)).filter(|&c| c != UNREACHABLE).collect();
            reachable.sort_unstable();
            let expected = reachable.get(n - 1).copied().unwrap_or(UNREACHABLE);
            proptest::prop_assert_eq!(bound, expected);
            for &t in &targets {
                let near = whole.cost(t) != UNREACHABLE && whole.cost(t) <= bound;
                proptest::prop_assert_eq!(near, field.cost(t) != UNREACHABLE && field.cost(t) <= bound, "target {}", t);
                if near {
                    proptest::prop_assert_eq!(field.cost(t), whole.cost(t));
                    proptest::prop_assert_eq!(field.path_to(&map, map.pos(t)), whole.path_to(&map, map.pos(t)));
                }
            }
        }
    }
}
