//! The viewpoint cover that `p2-tour` tours, in parts a fleet pass shares
//! ([`crate::fleet::viewpoints`]): the targets to see on the predicted map,
//! the candidate viewpoints, their footprints, the greedy cover and the
//! tour's path costs.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::frontier::clusters::FrontierCluster;
use crate::grid::rays::RayTable;
use crate::grid::{Cell, CellPos, Grid, NEIGHBOURS_8};
use crate::nav::{octile, pairwise_costs_within, DistanceField, COST_STRAIGHT, UNREACHABLE};
use crate::tsp::closure::{chain_known, UNKNOWN};
use crate::tsp::CostMatrix;

use super::tour::TourParams;

/// A large finite cost for pairs without a path.
pub(crate) const NO_PATH: f64 = 1e12;

/// The candidate viewpoints: the representatives of `clusters`, then the
/// lattice of `params.viewpoint_spacing_m` over the cells predicted free
/// (unknown in `map`, or observed free with `params.lattice_on_observed`)
/// that `field` (on the predicted map) reaches.
pub(crate) fn candidate_viewpoints(
    map: &Grid,
    clusters: &[FrontierCluster],
    predicted: &Grid,
    field: &DistanceField,
    params: &TourParams,
) -> Vec<CellPos> {
    let (obs, pred) = (map.cells(), predicted.cells());
    let k = ((params.viewpoint_spacing_m / map.resolution_m()).round() as u32).max(1);
    let mut viewpoints: Vec<CellPos> = clusters.iter().map(|cl| cl.representative).collect();
    viewpoints.extend((0..predicted.len()).filter_map(|i| {
        let p = predicted.pos(i);
        let on_lattice = p.row.is_multiple_of(k) && p.col.is_multiple_of(k);
        let open = obs[i] == Cell::Unknown || (params.lattice_on_observed && obs[i] == Cell::Free);
        (params.viewpoint_spacing_m > 0.0
            && on_lattice
            && open
            && pred[i] == Cell::Free
            && field.cost(i) != UNREACHABLE)
            .then_some(p)
    }));
    viewpoints
}

/// Leave out the `target` cells predicted free that `field` (on
/// `predicted`) never reaches: noise, not rooms.
pub(crate) fn drop_unreachable(target: &mut [bool], predicted: &Grid, field: &DistanceField) {
    for (i, t) in target.iter_mut().enumerate() {
        if *t && predicted.cells()[i] == Cell::Free && field.cost(i) == UNREACHABLE {
            *t = false;
        }
    }
}

/// `params.exact_cost_radius_m` as a path cost on cells of `res_m` (m).
pub(crate) fn exact_cost(params: &TourParams, res_m: f64) -> u32 {
    match params.exact_cost_radius_m {
        r if r.is_finite() => (r / res_m * f64::from(COST_STRAIGHT)).min(f64::from(u32::MAX - 1)) as u32,
        _ => u32::MAX,
    }
}

/// The cells predicted occupied with P(occupied) at least `min_p` (`walls`
/// as bytes, [`crate::predict::PredictedMap::wall_p`]).
pub fn sure_walls(predicted: &Grid, walls: &[u8], min_p: f64) -> Vec<bool> {
    let min_byte = min_p.clamp(0.0, 1.0) * 255.0;
    predicted.cells().iter().zip(walls).map(|(&p, &w)| p == Cell::Occupied && f64::from(w) >= min_byte).collect()
}

/// Cells that must be seen: unknown in the observed `map` and predicted free,
/// and the unknown 8-neighbours of every frontier cell of `clusters` but the `sure`
/// walls ([`sure_walls`]: the LiDAR may never see into a wall, so a
/// frontier that sure walls close needs no visit).
pub fn coverage_targets(map: &Grid, clusters: &[FrontierCluster], predicted: &Grid, sure: &[bool]) -> Vec<bool> {
    let (obs, pred) = (map.cells(), predicted.cells());
    let mut target: Vec<bool> = obs.iter().zip(pred).map(|(&o, &p)| o == Cell::Unknown && p == Cell::Free).collect();
    for cl in clusters {
        for_unknown_neighbours(map, &cl.cells, |j| target[j] |= !sure[j]);
    }
    target
}

/// Whether sure walls close cluster `cells`: every unknown neighbour of
/// its cells one.
pub fn predicted_closed(map: &Grid, sure: &[bool], cells: &[usize]) -> bool {
    let mut closed = true;
    for_unknown_neighbours(map, cells, |j| closed &= sure[j]);
    closed
}

/// Call `f` with every 8-neighbour of `cells` unknown in `map` (once per
/// cell it neighbours).
fn for_unknown_neighbours(map: &Grid, cells: &[usize], mut f: impl FnMut(usize)) {
    let obs = map.cells();
    for &i in cells {
        let p = map.pos(i);
        for (dr, dc) in NEIGHBOURS_8 {
            let (r, col) = (i64::from(p.row) + dr, i64::from(p.col) + dc);
            if map.contains(r, col) {
                let j = r as usize * map.width() as usize + col as usize;
                if obs[j] == Cell::Unknown {
                    f(j);
                }
            }
        }
    }
}

/// Greedy set cover (lazy gains): indices of the chosen `sets` in the order
/// chosen, set `j` only while it sees at least `min_gain(j)` (at least one)
/// targets not seen by earlier ones.
pub fn greedy_cover(sets: &[Vec<u32>], targets: usize, min_gain: impl Fn(usize) -> usize) -> Vec<usize> {
    let mut covered = vec![false; targets];
    let gain = |s: &[u32], covered: &[bool]| s.iter().filter(|&&i| !covered[i as usize]).count();
    let mut heap: BinaryHeap<(usize, Reverse<usize>)> =
        sets.iter().enumerate().map(|(j, s)| (gain(s, &covered), Reverse(j))).collect();
    let mut chosen = Vec::new();
    while let Some((g, Reverse(j))) = heap.pop() {
        if g == 0 {
            break;
        }
        let fresh = gain(&sets[j], &covered);
        if fresh < g {
            heap.push((fresh, Reverse(j)));
            continue;
        }
        if fresh < min_gain(j).max(1) {
            continue;
        }
        chosen.push(j);
        for &i in &sets[j] {
            covered[i as usize] = true;
        }
    }
    chosen
}

/// Path costs on `map` between `nodes` (node 0 the robot; returning to it
/// is free, which makes the tour open). Exact up to `exact_cost`, so the
/// searches stay local. A pair further apart costs the cheapest chain of
/// exact pairs between its ends, the cost of a real path (octile × 1.4,
/// the guess it replaced, made far pairs look closer than they are: 3–7 %
/// longer paths on large floors); a pair no chain joins costs its octile
/// distance × 1.4, at least `exact_cost`.
pub(crate) fn tour_costs(map: &Grid, nodes: &[CellPos], exact_cost: u32) -> CostMatrix {
    let n = nodes.len();
    let mut pair = pairwise_costs_within(map, nodes, exact_cost);
    if exact_cost != u32::MAX {
        // a far pair by the exact pairs between (a real path), not a guess
        const { assert!(UNKNOWN == UNREACHABLE) };
        chain_known(&mut pair, n);
    }
    CostMatrix::from_fn(n, |a, b| match (a, b) {
        (_, 0) => 0.0,
        _ if pair[a * n + b] == UNREACHABLE => {
            if exact_cost == u32::MAX {
                NO_PATH
            } else {
                (1.4 * f64::from(octile(nodes[a], nodes[b]))).max(f64::from(exact_cost))
            }
        }
        _ => f64::from(pair[a * n + b]),
    })
}

/// The cover that starts from the kept tour: the kept viewpoints (sets
/// `kept_from..`, in tour order) that still see `gain_of` new targets, then
/// the greedy cover of the rest by the others. Returns the chosen sets and
/// how many of them are kept ones (they come first).
pub(crate) fn sticky_cover(
    sets: &[Vec<u32>],
    kept_from: usize,
    targets: usize,
    gain_of: impl Fn(usize) -> usize,
) -> (Vec<usize>, usize) {
    let mut covered = vec![false; targets];
    let mut chosen = Vec::new();
    for (j, set) in sets.iter().enumerate().skip(kept_from) {
        if set.iter().filter(|&&i| !covered[i as usize]).count() >= gain_of(j) {
            chosen.push(j);
            for &i in set {
                covered[i as usize] = true;
            }
        }
    }
    let kept = chosen.len();
    // the others only for what the kept ones leave unseen
    let rest: Vec<Vec<u32>> =
        sets[..kept_from].iter().map(|s| s.iter().copied().filter(|&i| !covered[i as usize]).collect()).collect();
    chosen.extend(greedy_cover(&rest, targets, gain_of));
    (chosen, kept)
}

/// The targets a scan from `pos` on the predicted map sees, each once
/// (`stamp[i] == mark` marks those already listed).
pub(crate) fn footprint(
    predicted: &Grid,
    rays: &RayTable,
    pos: CellPos,
    target: &[bool],
    stamp: &mut [u32],
    mark: u32,
) -> Vec<u32> {
    let mut seen = Vec::new();
    rays.cast(predicted, pos, |i| {
        if target[i] && stamp[i] != mark {
            stamp[i] = mark;
            seen.push(i as u32);
        }
    });
    seen
}
