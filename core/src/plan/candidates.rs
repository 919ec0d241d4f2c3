//! What one decision sees ([`Candidates`]): the robot's own map, its pose,
//! the reachable frontier clusters and their path costs, a seed and what
//! the pass shares ([`PlanContext`]); and the discs (claims, blacklist)
//! that decisions leave out.

use std::borrow::Cow;

use super::PlanContext;
use crate::frontier::{cluster_frontiers, frontier_cells_with, FrontierCluster};
use crate::grid::{Cell, CellPos, Grid};
use crate::nav::{cost_to_m, distance_field, distance_field_nearest, DistanceField, UNREACHABLE};
use crate::predict::Prediction;

/// How frontier cells are grouped into goals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierParams {
    /// Frontier cells closer than this (Chebyshev, cells) join one cluster.
    pub link_cells: u32,
    /// Clusters wider than this many cells are split (0 = never).
    pub max_extent_cells: u32,
    /// Ignore unknown cells flanked by observed obstacles (holes a ray skipped
    /// in a wall face), see [`crate::frontier::is_wall_hole`].
    pub ignore_wall_holes: bool,
}

impl Default for FrontierParams {
    fn default() -> Self {
        // At 0.2 m: cells within 0.4 m link, and no goal region wider than 4 m.
        Self { link_cells: 2, max_extent_cells: 20, ignore_wall_holes: true }
    }
}

/// A region around a goal that proved unreachable or unresolvable; frontier
/// cells inside it are ignored from then on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlacklistDisc {
    /// Centre cell.
    pub centre: CellPos,
    /// Radius in cells.
    pub radius_cells: f64,
}

/// Whether `p` lies in a disc of `blacklist`.
pub fn in_blacklist(p: CellPos, blacklist: &[BlacklistDisc]) -> bool {
    blacklist.iter().any(|b| {
        let dr = f64::from(p.row) - f64::from(b.centre.row);
        let dc = f64::from(p.col) - f64::from(b.centre.col);
        dr * dr + dc * dc <= b.radius_cells * b.radius_cells
    })
}

/// Remove from `cells` (linear indices of `map`) every cell in a disc of
/// `discs`: the same as `retain(|&i| !in_blacklist(map.pos(i), discs))`.
/// Ascending `cells` (a frontier) are filtered disc by disc, each disc
/// looking only at the cells of its own rows (one binary search a row), so
/// a fleet's claims cost their area, not frontier × robots.
pub fn retain_outside_discs(map: &Grid, cells: &mut Vec<usize>, discs: &[BlacklistDisc]) {
    if discs.is_empty() {
        return;
    }
    if discs.len() < 4 || !cells.is_sorted() {
        cells.retain(|&i| !in_blacklist(map.pos(i), discs));
        return;
    }
    let removed = in_discs(map, cells, discs);
    let mut k = 0;
    cells.retain(|_| {
        k += 1;
        !removed[k - 1]
    });
}

/// Which of the ascending `cells` lie in a disc of `discs` (by position in
/// `cells`), each disc looking only at the cells of its own rows.
pub fn in_discs(map: &Grid, cells: &[usize], discs: &[BlacklistDisc]) -> Vec<bool> {
    debug_assert!(cells.is_sorted());
    let (w, h) = (i64::from(map.width()), i64::from(map.height()));
    let mut removed = vec![false; cells.len()];
    for d in discs {
        let reach = d.radius_cells.max(0.0).ceil() as i64;
        let (cr, cc) = (i64::from(d.centre.row), i64::from(d.centre.col));
        let (c0, c1) = ((cc - reach).max(0), (cc + reach).min(w - 1));
        if c0 > c1 {
            continue;
        }
        for row in (cr - reach).max(0)..=(cr + reach).min(h - 1) {
            let (lo, hi) = ((row * w + c0) as usize, (row * w + c1) as usize);
            let from = cells.partition_point(|&i| i < lo);
            for (k, &i) in cells[from..].iter().enumerate().take_while(|(_, &i)| i <= hi) {
                if !removed[from + k] && in_blacklist(map.pos(i), std::slice::from_ref(d)) {
                    removed[from + k] = true;
                }
            }
        }
    }
    removed
}

/// Everything a strategy may look at for one decision.
#[derive(Debug)]
pub struct Candidates<'a> {
    /// The robot's own map.
    pub map: &'a Grid,
    /// The robot's cell.
    pub robot: CellPos,
    /// Reachable frontier clusters (blacklisted cells removed).
    pub clusters: Vec<FrontierCluster>,
    /// Path cost (cost units) from the robot to each cluster's representative.
    pub robot_cost: Vec<u32>,
    /// Distance field from the robot over the known-free map.
    pub field: DistanceField,
    /// Frontier clusters (or parts of them) that cannot be reached from the robot.
    pub unreachable_clusters: usize,
    /// Seed for any randomness in this decision.
    pub seed: u64,
    /// What the other decisions made on `map` share with this one (a
    /// coordinator pass): frontier, path costs, prediction, rooms.
    pub shared: PlanContext<'a>,
}

impl<'a> Candidates<'a> {
    /// Frontiers, clusters and path costs of one decision.
    pub fn prepare(
        map: &'a Grid,
        robot: CellPos,
        blacklist: &[BlacklistDisc],
        params: &FrontierParams,
        seed: u64,
    ) -> Self {
        let frontier = frontier_cells_with(map, params.ignore_wall_holes);
        Self::prepare_from(map, frontier, robot, blacklist, params, seed)
    }

    /// [`Candidates::prepare`] from the map's frontier cells, already known
    /// (a [`crate::frontier::FrontierSet`] kept with the map): ascending
    /// linear indices, equal to `frontier_cells_with(map, params.ignore_wall_holes)`.
    pub fn prepare_from(
        map: &'a Grid,
        mut frontier: Vec<usize>,
        robot: CellPos,
        blacklist: &[BlacklistDisc],
        params: &FrontierParams,
        seed: u64,
    ) -> Self {
        retain_outside_discs(map, &mut frontier, blacklist);
        let all = cluster_frontiers(map, &frontier, params.link_cells, params.max_extent_cells);
        Self::from_clusters(map, all, robot, seed)
    }

    /// The decision's candidates from its frontier clusters (blacklisted
    /// and claimed cells already left out), with the robot's whole
    /// distance field.
    pub fn from_clusters(map: &'a Grid, all: Vec<FrontierCluster>, robot: CellPos, seed: u64) -> Self {
        let field = distance_field(map, robot, &[]);
        let mut clusters = Vec::with_capacity(all.len());
        let mut robot_cost = Vec::with_capacity(all.len());
        let mut unreachable_clusters = 0;
        for c in all {
            // A cluster may straddle a wall: keep the reachable members only.
            let (near, far): (Vec<usize>, Vec<usize>) = c.cells.iter().partition(|&&i| field.cost(i) != UNREACHABLE);
            if !far.is_empty() {
                unreachable_clusters += 1;
            }
            if near.is_empty() {
                continue;
            }
            let c = if far.is_empty() { c } else { FrontierCluster::from_cells(map, near) };
            let rep = map.index(c.representative);
            robot_cost.push(field.cost(rep));
            clusters.push(c);
        }
        Self { map, robot, clusters, robot_cost, field, unreachable_clusters, seed, shared: PlanContext::default() }
    }

    /// [`Candidates::from_clusters`] for a strategy that looks only at the
    /// `nearest` clusters by path cost ([`super::Strategy::nearest_only`]): the
    /// clusters are those `nearest` (ties at the last one's cost included),
    /// in the order `from_clusters` gives them, with the same costs; the
    /// distance field is settled only that far (farther cells hold upper
    /// bounds). `components` labels `map`'s free cells
    /// ([`crate::nav::free_components`]): which clusters, or which of their
    /// cells, the robot can reach is read from it, not from a whole field.
    pub fn nearest_of(
        map: &'a Grid,
        all: Vec<FrontierCluster>,
        robot: CellPos,
        seed: u64,
        components: &[u32],
        nearest: usize,
    ) -> Self {
        let own = (map.get(robot) == Some(Cell::Free)).then(|| components[map.index(robot)]);
        let mut reachable = Vec::with_capacity(all.len());
        let mut unreachable_clusters = 0;
        for c in all {
            let (near, far): (Vec<usize>, Vec<usize>) = c.cells.iter().partition(|&&i| Some(components[i]) == own);
            if !far.is_empty() {
                unreachable_clusters += 1;
            }
            if near.is_empty() {
                continue;
            }
            reachable.push(if far.is_empty() { c } else { FrontierCluster::from_cells(map, near) });
        }
        let reps: Vec<usize> = reachable.iter().map(|c| map.index(c.representative)).collect();
        // every one of them is reachable: with fewer than `nearest` the
        // search ends at the last, not after the whole component
        let mut distinct = reps.clone();
        distinct.sort_unstable();
        distinct.dedup();
        let (field, bound) = distance_field_nearest(map, robot, &reps, nearest.min(distinct.len()));
        let mut clusters = Vec::with_capacity(nearest);
        let mut robot_cost = Vec::with_capacity(nearest);
        for (c, rep) in reachable.into_iter().zip(reps) {
            if field.cost(rep) <= bound && field.cost(rep) != UNREACHABLE {
                robot_cost.push(field.cost(rep));
                clusters.push(c);
            }
        }
        Self { map, robot, clusters, robot_cost, field, unreachable_clusters, seed, shared: PlanContext::default() }
    }

    /// Path cost in metres from the robot to cluster `k`.
    pub fn robot_cost_m(&self, k: usize) -> f64 {
        cost_to_m(self.robot_cost[k], self.map.resolution_m())
    }

    /// The predicted global map around these clusters: the one the
    /// decision's pass shares when there is one ([`PlanContext::predicted`]),
    /// else predicted here by `prediction` (the observed map itself when
    /// inference fails).
    pub fn predicted_map(&self, prediction: &mut Prediction) -> Cow<'a, Grid> {
        if let Some(shared) = self.shared.predicted {
            return Cow::Borrowed(shared);
        }
        let reps: Vec<CellPos> = self.clusters.iter().map(|k| k.representative).collect();
        Cow::Owned(prediction.predict_around(self.map, &reps).unwrap_or_else(|| self.map.clone()))
    }

    /// The predicted map ([`Candidates::predicted_floor`] with `whole_floor`,
    /// else [`Candidates::predicted_map`]) and each cell's P(occupied): the
    /// pass's when there is one, else predicted here (the observed map,
    /// sure of nothing, when inference fails).
    pub fn predicted_with_walls(
        &self,
        prediction: &mut Prediction,
        whole_floor: bool,
    ) -> (Cow<'a, Grid>, Cow<'a, [u8]>) {
        if let (Some(shared), Some(walls)) = (self.shared.predicted, self.shared.predicted_walls) {
            return (Cow::Borrowed(shared), Cow::Borrowed(walls));
        }
        let predicted = match whole_floor {
            true => prediction.predict_floor_walls(self.map),
            false => {
                let reps: Vec<CellPos> = self.clusters.iter().map(|k| k.representative).collect();
                prediction.predict_around_walls(self.map, &reps)
            }
        };
        match predicted {
            Some(p) => (Cow::Owned(p.map), Cow::Owned(p.wall_p)),
            None => (Cow::Owned(self.map.clone()), Cow::Owned(vec![0; self.map.len()])),
        }
    }

    /// The predicted map of the whole floor ([`Prediction::predict_floor`]):
    /// the pass's when there is one, else predicted here (the observed map
    /// itself when inference fails).
    pub fn predicted_floor(&self, prediction: &mut Prediction) -> Cow<'a, Grid> {
        if let Some(shared) = self.shared.predicted {
            return Cow::Borrowed(shared);
        }
        Cow::Owned(prediction.predict_floor(self.map).unwrap_or_else(|| self.map.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// Filtering a frontier disc by disc removes exactly the cells in a disc.
        #[test]
        fn discs_remove_what_in_blacklist_says(
            seed in 0u64..100_000, w in 1u32..60, h in 1u32..60, n in 0usize..12, sorted: bool,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let cells: Vec<Cell> = (0..w * h).map(|_| if rng.below(3) == 0 { Cell::Unknown } else { Cell::Free }).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let mut frontier = crate::frontier::frontier_cells(&map);
            if !sorted {
                frontier.reverse();
            }
            let discs: Vec<BlacklistDisc> = (0..n)
                .map(|_| BlacklistDisc {
                    centre: CellPos::new(rng.below(u64::from(h) + 10) as u32, rng.below(u64::from(w) + 10) as u32),
                    radius_cells: rng.below(200) as f64 / 10.0,
                })
                .collect();
            let mut plain = frontier.clone();
            plain.retain(|&i| !in_blacklist(map.pos(i), &discs));
            retain_outside_discs(&map, &mut frontier, &discs);
            proptest::prop_assert_eq!(frontier, plain);
        }
    }
}
