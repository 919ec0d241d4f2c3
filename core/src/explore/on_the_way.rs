//! Where a followed plan ends: an executor scans at every cell of its
//! route and ends the plan once the plan's targets are seen, so the
//! cheapest plan for a set of targets is often not a viewpoint that sees
//! them all but the first cell of a route whose scans on the way have.

use crate::grid::rays::RayTable;
use crate::grid::{CellPos, Grid};
use crate::nav::{DistanceField, UNREACHABLE};

/// At most this many targets are tracked cell by cell (a larger set is
/// sampled evenly down to it).
pub const MAX_TRACKED_TARGETS: usize = 512;

/// At most this many of the cheapest ends are checked by the route's own scans.
pub const MAX_CHECKED_ENDS: usize = 8;

/// Whether scans (`rays` on `predicted`) from the cells of `route` see all
/// `count` cells `wanted` marks (a target seen back from a cell is not
/// always seen from it, to a cell).
pub fn route_sees_all(predicted: &Grid, rays: &RayTable, route: &[CellPos], wanted: &[bool], count: usize) -> bool {
    let mut seen = vec![false; wanted.len()];
    let mut left = count;
    for &p in route {
        rays.cast(predicted, p, |i| {
            if wanted[i] && !seen[i] {
                seen[i] = true;
                left -= 1;
            }
        });
        if left == 0 {
            return true;
        }
    }
    left == 0
}

/// The cells of the robot's shortest-path tree (`field` on `predicted`,
/// routes as [`DistanceField::path_to`] walks them) within `max_cost` at
/// which the scans along the route from the source have first seen every
/// one of `targets` (linear indices), in increasing cost; their parents
/// on the tree have not (nor is the source listed: its scan is done).
/// Visibility is cast back from each target with `rays` on `predicted`
/// (a ray seen one way is seen the other, to a cell).
pub fn first_seen_all(
    predicted: &Grid,
    rays: &RayTable,
    field: &DistanceField,
    targets: &[u32],
    max_cost: u32,
) -> Vec<usize> {
    if targets.is_empty() {
        return Vec::new();
    }
    let stride = targets.len().div_ceil(MAX_TRACKED_TARGETS);
    let tracked: Vec<u32> = targets.iter().copied().step_by(stride).collect();
    let words = tracked.len().div_ceil(64);
    let mut region: Vec<(u32, usize)> = (0..predicted.len())
        .filter_map(|i| {
            let c = field.cost(i);
            (c != UNREACHABLE && c <= max_cost).then_some((c, i))
        })
        .collect();
    region.sort_unstable();
    let mut slot = vec![u32::MAX; predicted.len()];
    for (k, &(_, i)) in region.iter().enumerate() {
        slot[i] = k as u32;
    }
    // the cells that see each tracked target
    let mut seen = vec![0u64; region.len() * words];
    for (b, &t) in tracked.iter().enumerate() {
        rays.cast(predicted, predicted.pos(t as usize), |x| {
            if let Some(&k) = slot.get(x).filter(|&&k| k != u32::MAX) {
                seen[k as usize * words + b / 64] |= 1 << (b % 64);
            }
        });
    }
    let full = |k: usize, seen: &[u64]| {
        (0..words).all(|w| {
            let bits = (tracked.len() - w * 64).min(64);
            let want = if bits == 64 { u64::MAX } else { (1u64 << bits) - 1 };
            seen[k * words + w] == want
        })
    };
    // down the tree in order of cost: what the route to a cell has seen
    let mut out = Vec::new();
    for k in 0..region.len() {
        let i = region[k].1;
        let Some(p) = field.parent(predicted, i).map(|p| slot[p] as usize).filter(|&p| p < k) else {
            // the source: its scan is the one the targets are unknown after
            seen[k * words..(k + 1) * words].fill(0);
            continue;
        };
        if full(p, &seen) {
            // already seen before here: the plan ended at an ancestor (mark it so)
            seen.copy_within(p * words..(p + 1) * words, k * words);
            continue;
        }
        for w in 0..words {
            seen[k * words + w] |= seen[p * words + w];
        }
        if full(k, &seen) {
            out.push(i);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::distance_field;

    #[test]
    fn the_plan_ends_where_the_route_has_seen_behind_the_box() {
        // the robot R beside a box; the cells behind it (t) are seen from
        // above the box, nearer than from any cell that sees them along the wall
        let map = Grid::from_ascii(
            "
            ##############
            #............#
            #............#
            #....##......#
            #....##....R.#
            #............#
            ##############",
            0.2,
        )
        .unwrap();
        let robot = CellPos::new(4, 11);
        let targets: Vec<u32> = [(4, 2), (4, 3)].iter().map(|&(r, c)| map.index(CellPos::new(r, c)) as u32).collect();
        let rays = RayTable::new(20.0, 360);
        let field = distance_field(&map, robot, &[]);
        let cells = first_seen_all(&map, &rays, &field, &targets, u32::MAX);
        assert!(!cells.is_empty());
        for &i in &cells {
            let p = map.pos(i);
            // each one sees past the box: above or below it, or beyond it
            assert!(p.row != 4 || p.col <= 4, "{p:?} cannot see behind the box");
        }
        // no cell is listed whose route had already seen both
        for &i in &cells {
            let mut j = field.parent(&map, i);
            while let Some(a) = j {
                assert!(!cells.contains(&a), "{:?} is below {:?}", map.pos(i), map.pos(a));
                j = field.parent(&map, a);
            }
        }
        // the route's own scans agree for the nearest of them
        let mut wanted = vec![false; map.len()];
        targets.iter().for_each(|&t| wanted[t as usize] = true);
        let route = field.path_to(&map, map.pos(cells[0])).unwrap();
        assert!(route_sees_all(&map, &rays, &route[1..], &wanted, 2));
        assert!(!route_sees_all(&map, &rays, &route[..1], &wanted, 2), "the robot's own cell does not see them");
        assert!(first_seen_all(&map, &rays, &field, &[], u32::MAX).is_empty());
        assert!(first_seen_all(&map, &rays, &field, &targets, 2).is_empty(), "none within one step");
    }

    /// The cells each target is seen back from, one by one.
    fn seen_back(map: &Grid, rays: &RayTable, targets: &[u32]) -> Vec<Vec<bool>> {
        targets
            .iter()
            .map(|&t| {
                let mut v = vec![false; map.len()];
                rays.cast(map, map.pos(t as usize), |x| v[x] = true);
                v
            })
            .collect()
    }

    proptest::proptest! {
        /// The ends are exactly the cells whose own route (walked back from
        /// each, the source's scan left out) has seen every target and whose
        /// parent's has not.
        #[test]
        fn the_ends_are_the_first_cells_whose_routes_have_seen_all(
            seed in 0u64..100_000, w in 2u32..18, h in 2u32..18, n in 1usize..6,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let cells: Vec<crate::grid::Cell> = (0..w * h)
                .map(|_| if rng.below(5) == 0 { crate::grid::Cell::Occupied } else { crate::grid::Cell::Free })
                .collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let free: Vec<usize> = (0..map.len()).filter(|&i| map.cells()[i] == crate::grid::Cell::Free).collect();
            proptest::prop_assume!(free.len() > 1);
            let source = map.pos(free[rng.below(free.len() as u64) as usize]);
            let targets: Vec<u32> = (0..n).map(|_| free[rng.below(free.len() as u64) as usize] as u32).collect();
            let rays = RayTable::new(6.0, 90);
            let field = distance_field(&map, source, &[]);
            let ends = first_seen_all(&map, &rays, &field, &targets, u32::MAX);
            let back = seen_back(&map, &rays, &targets);
            let route_sees = |i: usize| {
                let route = field.path_to(&map, map.pos(i)).unwrap();
                back.iter().all(|v| route[1..].iter().any(|&p| v[map.index(p)]))
            };
            let naive: Vec<usize> = (0..map.len())
                .filter(|&i| field.cost(i) != UNREACHABLE && field.cost(i) > 0)
                .filter(|&i| route_sees(i) && field.parent(&map, i).is_none_or(|p| field.cost(p) == 0 || !route_sees(p)))
                .collect();
            let mut sorted = ends.clone();
            sorted.sort_unstable();
            proptest::prop_assert_eq!(sorted, naive);
            // in increasing cost
            proptest::prop_assert!(ends.windows(2).all(|p| field.cost(p[0]) <= field.cost(p[1])));
        }
    }
}
