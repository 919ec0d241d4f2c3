//! Tests of the pair-cost cache: incremental costs against fresh searches.

use super::*;
use crate::nav::pairwise_costs;

/// A `w`×`h` world whose cells are occupied one time in `one_in`, else free.
fn random_world(rng: &mut crate::rng::SplitMix64, w: u32, h: u32, one_in: u64) -> Vec<Cell> {
    (0..w * h).map(|_| if rng.below(one_in) == 0 { Cell::Occupied } else { Cell::Free }).collect()
}

/// `n` random cells of a `w`×`h` map.
fn random_cells(rng: &mut crate::rng::SplitMix64, n: usize, w: u32, h: u32) -> Vec<CellPos> {
    (0..n).map(|_| CellPos::new(rng.below(h as u64) as u32, rng.below(w as u64) as u32)).collect()
}

/// The linear indices of the `side`×`side` block at `corner` of a `w`×`h`
/// map (cut at its edges).
fn block(corner: CellPos, side: u32, w: u32, h: u32) -> impl Iterator<Item = usize> {
    (corner.row..(corner.row + side).min(h))
        .flat_map(move |r| (corner.col..(corner.col + side).min(w)).map(move |c| (r * w + c) as usize))
}

/// Copy a `side`×`side` block at a random corner from `truth` into `seen`.
fn reveal_block(rng: &mut crate::rng::SplitMix64, seen: &mut [Cell], truth: &[Cell], w: u32, h: u32, side: u32) {
    let corner = random_cells(rng, 1, w, h)[0];
    for i in block(corner, side, w, h) {
        seen[i] = truth[i];
    }
}

/// A static world revealed step by step (cells only turn from unknown to
/// their true state), and sometimes a free cell walled in (as a merged
/// map may): the incremental costs equal a fresh search at every step.
#[test]
fn incremental_costs_equal_fresh_ones_while_the_map_is_revealed() {
    let mut rng = crate::rng::SplitMix64::new(11);
    for round in 0..300 {
        let (w, h) = (6 + round % 11, 5 + round % 8);
        let truth = random_world(&mut rng, w, h, 3);
        let mut seen = vec![Cell::Unknown; (w * h) as usize];
        let mut costs = PathCostCache::default();
        // the same cells asked for at every step (frontier representatives
        // persist), plus one that changes
        let pool = random_cells(&mut rng, 8, w, h);
        for step in 0..12 {
            // reveal a random block; now and then wall in a free cell
            reveal_block(&mut rng, &mut seen, &truth, w, h, 2);
            if round % 5 == 0 && step == 6 {
                if let Some(i) = seen.iter().position(|&c| c == Cell::Free) {
                    seen[i] = Cell::Occupied;
                }
            }
            let g = Grid::from_cells(w, h, 0.2, seen.clone()).unwrap();
            let mut pick = pool.clone();
            pick.extend(random_cells(&mut rng, 1, w, h));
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

/// The same on a map of several comparison blocks, each step changing
/// cells in only some of them.
#[test]
fn incremental_costs_equal_fresh_ones_on_a_map_of_many_blocks() {
    let mut rng = crate::rng::SplitMix64::new(23);
    let (w, h) = (97u32, 88u32);
    assert!((w * h) as usize > 2 * DIFF_BLOCK);
    for round in 0..6 {
        let truth = random_world(&mut rng, w, h, 5);
        let mut seen = vec![Cell::Unknown; (w * h) as usize];
        let mut costs = PathCostCache::default();
        let pool = random_cells(&mut rng, 6, w, h);
        for step in 0..25 {
            reveal_block(&mut rng, &mut seen, &truth, w, h, 30);
            let g = Grid::from_cells(w, h, 0.2, seen.clone()).unwrap();
            costs.refresh(&g, None);
            assert_eq!(costs.pairwise(&g, &pool), pairwise_costs(&g, &pool), "round {round} step {step}");
        }
    }
}

/// The same with the map revealed in several places a step, as robots
/// apart reveal it: holes in a known map, a few filled a step (each
/// place a region of its own, or all one beyond `MAX_REGIONS`), so
/// kept costs between known cells are shortened through them.
#[test]
fn incremental_costs_equal_fresh_ones_when_the_map_changes_in_several_places() {
    let mut rng = crate::rng::SplitMix64::new(31);
    let (w, h) = (190u32, 150u32);
    for round in 0..6 {
        let truth = random_world(&mut rng, w, h, 5);
        let mut seen = truth.clone();
        let mut holes = Vec::new();
        for _ in 0..14 {
            let corner = random_cells(&mut rng, 1, w, h)[0];
            let side = 8 + rng.below(30) as u32;
            holes.push((corner, side));
            for i in block(corner, side, w, h) {
                seen[i] = Cell::Unknown;
            }
        }
        let pool: Vec<CellPos> = random_cells(&mut rng, 40, w, h)
            .into_iter()
            .filter(|p| seen[(p.row * w + p.col) as usize] == Cell::Free)
            .take(12)
            .collect();
        let mut costs = PathCostCache::default();
        let mut step = 0;
        while !holes.is_empty() {
            let g = Grid::from_cells(w, h, 0.2, seen.clone()).unwrap();
            costs.refresh(&g, None);
            assert_eq!(costs.pairwise(&g, &pool), pairwise_costs(&g, &pool), "round {round} step {step}");
            // 1–8 holes filled at once, apart or touching
            for _ in 0..(1 + (round + step) % 8).min(holes.len()) {
                let (corner, side) = holes.swap_remove(rng.below(holes.len() as u64) as usize);
                for i in block(corner, side, w, h) {
                    seen[i] = truth[i];
                }
            }
            step += 1;
        }
        let g = Grid::from_cells(w, h, 0.2, seen.clone()).unwrap();
        costs.refresh(&g, None);
        assert_eq!(costs.pairwise(&g, &pool), pairwise_costs(&g, &pool), "round {round} at the end");
    }
}

/// Every new cell is in one region; cells of blocks apart are in
/// regions apart, and too many regions become one.
#[test]
fn new_cells_are_grouped_by_the_blocks_they_touch() {
    let w = 1000;
    let at = |r: usize, c: usize| r * w + c;
    // two cells in one block, one in the block beside it (corner), one far off
    let gained = [at(1, 1), at(5, 9), at(33, 33), at(150, 150)];
    let mut regions = gained_regions(&gained, w);
    regions.sort();
    assert_eq!(regions, vec![vec![at(1, 1), at(5, 9), at(33, 33)], vec![at(150, 150)]]);
    // a block between two makes them one
    let bridged = gained_regions(&[at(0, 0), at(0, 64), at(10, 40)], w);
    assert_eq!(bridged.len(), 1);
    // one cell in each of MAX_REGIONS + 1 blocks two apart: one region
    let many: Vec<usize> = (0..=MAX_REGIONS).map(|k| at(0, k * 2 * REGION_BLOCK)).collect();
    assert_eq!(gained_regions(&many[..MAX_REGIONS], w).len(), MAX_REGIONS);
    assert_eq!(gained_regions(&many, w), vec![many.clone()]);
    assert!(gained_regions(&[], w).is_empty());
}

/// The plan searches every missing pair once, from one of its ends, and
/// with `k` cells new among known ones (every pair of two known cells
/// known, no other) it needs at most `k` searches.
#[test]
fn the_search_plan_covers_each_missing_pair_once_from_few_sources() {
    let mut rng = crate::rng::SplitMix64::new(5);
    for round in 0..200 {
        let n = 1 + round % 23;
        let new: Vec<bool> = (0..n).map(|_| rng.below(4) == 0).collect();
        let k = new.iter().filter(|&&x| x).count();
        // pairs between two known cells are known, and in odd rounds some others
        let extra = if round % 2 == 1 { rng.next_u64() } else { 0 };
        let known = |i: usize, j: usize| (!new[i] && !new[j]) || (extra >> ((i * 7 + j) % 64)) & 1 == 1;
        let plan = search_plan(n, known);
        let mut seen = std::collections::BTreeSet::new();
        for (i, partners) in &plan {
            for &j in partners {
                assert!(j != *i && !known(*i.min(&j), *i.max(&j)), "round {round}: ({i}, {j}) known");
                assert!(seen.insert((*i.min(&j), *i.max(&j))), "round {round}: ({i}, {j}) twice");
            }
        }
        let wanted = (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))).filter(|&(i, j)| !known(i, j)).count();
        assert_eq!(seen.len(), wanted, "round {round}");
        if extra == 0 {
            assert!(plan.len() <= k, "round {round}: {} searches for {k} new cells", plan.len());
        }
    }
}

/// Searches on several threads give the costs of one search per cell.
#[test]
fn searches_on_threads_give_the_same_costs() {
    let mut rng = crate::rng::SplitMix64::new(9);
    for round in 0..40 {
        let (w, h) = (10 + round % 13, 8 + round % 9);
        let g = Grid::from_cells(w, h, 0.2, random_world(&mut rng, w, h, 4)).unwrap();
        let pool = random_cells(&mut rng, 14, w, h);
        let mut cache = PathCostCache::with_threads(1 + round as usize % 4);
        cache.refresh(&g, None);
        for take in [6, 14] {
            assert_eq!(cache.pairwise(&g, &pool[..take]), pairwise_costs(&g, &pool[..take]), "round {round}");
        }
    }
}

#[test]
fn a_shared_cache_gives_the_pairwise_costs_of_every_subset() {
    let mut rng = crate::rng::SplitMix64::new(3);
    for round in 0..30 {
        let (w, h) = (8 + round % 9, 6 + round % 7);
        let g = Grid::from_cells(w, h, 0.2, random_world(&mut rng, w, h, 4)).unwrap();
        let pool = random_cells(&mut rng, 10, w, h);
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
