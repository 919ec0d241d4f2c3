//! Frontier clusters: frontier cells linked by a Chebyshev distance into
//! groups, each split into pieces no wider than a limit. One function for a
//! set of cells ([`cluster_frontiers`]) and one structure for a planning
//! pass ([`FrontierClusters`]) whose decisions each leave out their own
//! claims.

use crate::grid::{CellPos, Grid};

/// A connected group of frontier cells.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierCluster {
    /// The member closest to the cluster's centroid: the goal a robot drives to.
    pub representative: CellPos,
    /// Member cells (linear indices, ascending).
    pub cells: Vec<usize>,
    /// Centroid of the members (row, col), in cells.
    pub centroid: (f64, f64),
}

impl FrontierCluster {
    /// Number of member cells.
    pub fn size(&self) -> usize {
        self.cells.len()
    }
}

/// Group frontier cells into clusters: two frontier cells belong to the same
/// cluster when their Chebyshev distance is at most `link_cells` (1 = plain
/// 8-connectivity). Clusters larger than `max_extent_cells` across are split
/// into pieces no wider than that (0 = never split), so one long frontier
/// along a corridor becomes several goals. Output order is deterministic
/// (by smallest member index).
pub fn cluster_frontiers(
    grid: &Grid,
    frontier: &[usize],
    link_cells: u32,
    max_extent_cells: u32,
) -> Vec<FrontierCluster> {
    linked_groups(grid, frontier, link_cells)
        .into_iter()
        .flat_map(|members| pieces(grid, members, max_extent_cells))
        .collect()
}

/// A group's clusters: its pieces no wider than `max_extent` (0 = whole).
fn pieces(grid: &Grid, members: Vec<usize>, max_extent: u32) -> impl Iterator<Item = FrontierCluster> + '_ {
    split_by_extent(grid, members, max_extent).into_iter().map(|piece| make_cluster(grid, piece))
}

/// The linked groups of `cells` (members ascending), in the order their
/// first cell comes in `cells`.
///
/// One sweep over the sorted cells joins each cell to the linked cells
/// before it (a union–find): the cells of the `link` rows above it within
/// `link` columns, found by one pointer per row offset that only moves
/// forward, and those just before it in its own row. Memory and time are
/// in the number of cells, not the map's size (a 1 km² map has 25 M cells
/// and a few thousand frontier cells).
fn linked_groups(grid: &Grid, cells: &[usize], link_cells: u32) -> Vec<Vec<usize>> {
    let w = grid.width() as usize;
    let mut sorted = cells.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let n = sorted.len();
    let link = link_cells.max(1) as usize;
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let mut ahead = vec![0usize; link + 1];
    for k in 0..n {
        let (r, c) = (sorted[k] / w, sorted[k] % w);
        // earlier cells of its own row, up to `link` columns to the left
        for j in (0..k).rev() {
            if sorted[j] / w != r || c - sorted[j] % w > link {
                break;
            }
            union(&mut parent, k, j);
        }
        for (d, next) in ahead.iter_mut().enumerate().skip(1) {
            if r < d {
                break;
            }
            let (lo, hi) = ((r - d) * w + c.saturating_sub(link), (r - d) * w + (c + link).min(w - 1));
            while *next < k && sorted[*next] < lo {
                *next += 1;
            }
            for j in (*next..k).take_while(|&j| sorted[j] <= hi) {
                union(&mut parent, k, j);
            }
        }
    }
    // groups by their first (smallest) cell, members ascending
    let mut group = vec![u32::MAX; n];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut group_of = Vec::with_capacity(n);
    for (k, &i) in sorted.iter().enumerate() {
        let root = find(&mut parent, k);
        if group[root] == u32::MAX {
            group[root] = groups.len() as u32;
            groups.push(Vec::new());
        }
        groups[group[root] as usize].push(i);
        group_of.push(group[root]);
    }
    if cells.is_sorted() {
        return groups;
    }
    // in the order their first cell comes in `cells`
    let mut order = Vec::with_capacity(groups.len());
    let mut placed = vec![false; groups.len()];
    for i in cells {
        if let Ok(k) = sorted.binary_search(i) {
            let g = group_of[k] as usize;
            if !std::mem::replace(&mut placed[g], true) {
                order.push(g);
            }
        }
    }
    let mut groups: Vec<Option<Vec<usize>>> = groups.into_iter().map(Some).collect();
    order.into_iter().filter_map(|g| groups[g].take()).collect()
}

/// The root of `k`'s set, halving the path on the way.
fn find(parent: &mut [u32], mut k: usize) -> usize {
    while parent[k] as usize != k {
        parent[k] = parent[parent[k] as usize];
        k = parent[k] as usize;
    }
    k
}

/// Join the sets of `a` and `b`: the larger root goes under the smaller.
fn union(parent: &mut [u32], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb)] = ra.min(rb) as u32;
    }
}

/// A frontier's clusters, found once for a planning pass and kept by
/// linked group, so that each decision's clusters of the frontier less its
/// claims ([`FrontierClusters::without`]) recluster only the groups a
/// claim touches. Cells can also be left out for good
/// ([`FrontierClusters::leave_out`]: the claims every decision of a pass
/// shares, as goals are handed out).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrontierClusters {
    /// The frontier, ascending.
    frontier: Vec<usize>,
    /// The group of each frontier cell (by position in `frontier`).
    group_of: Vec<u32>,
    /// The cells left out for good (by position in `frontier`).
    gone: Vec<bool>,
    /// Each group's clusters (empty when every cell of it is gone).
    groups: Vec<Vec<FrontierCluster>>,
    link_cells: u32,
    max_extent_cells: u32,
    /// The width of the grid the cells index.
    width: u32,
}

/// The first (smallest) cell of a group's clusters.
fn first_cell(clusters: &[FrontierCluster]) -> usize {
    clusters.iter().filter_map(|c| c.cells.first()).min().copied().unwrap_or(usize::MAX)
}

impl FrontierClusters {
    /// The clusters of `frontier` (ascending linear indices of `grid`), as
    /// [`cluster_frontiers`] finds them.
    pub fn new(grid: &Grid, frontier: &[usize], link_cells: u32, max_extent_cells: u32) -> Self {
        let mut c = Self {
            frontier: frontier.to_vec(),
            group_of: vec![0; frontier.len()],
            gone: vec![false; frontier.len()],
            groups: Vec::new(),
            link_cells,
            max_extent_cells,
            width: grid.width(),
        };
        let groups = linked_groups(grid, frontier, link_cells);
        c.groups = vec![Vec::new(); groups.len()];
        for (g, members) in groups.into_iter().enumerate() {
            c.set_group(grid, g, members);
        }
        c
    }

    /// The clusters of `frontier` (ascending) on `grid`, found from these
    /// clusters of an earlier frontier on the same map: a group that lost
    /// no cell and gained no linked one keeps its clusters, and only the
    /// cells of the other groups and the new cells are clustered again.
    /// Equal to [`FrontierClusters::new`] of `frontier`. With cells left
    /// out, or a grid of another width, everything is found again.
    pub fn updated(&self, grid: &Grid, frontier: &[usize]) -> Self {
        let (link, w) = (self.link_cells.max(1) as usize, grid.width() as usize);
        if self.width != grid.width() || self.gone.contains(&true) || w == 0 {
            return Self::new(grid, frontier, self.link_cells, self.max_extent_cells);
        }
        let old = &self.frontier;
        let in_old = |i: usize| old.binary_search(&i).ok();
        // a group is found again when it lost a cell or a new cell links to one of its cells
        let mut redo = vec![false; self.groups.len()];
        for (k, i) in old.iter().enumerate() {
            if frontier.binary_search(i).is_err() {
                redo[self.group_of[k] as usize] = true;
            }
        }
        for &i in frontier.iter().filter(|&&i| in_old(i).is_none()) {
            let (r, c) = (i / w, i % w);
            for row in r.saturating_sub(link)..=r + link {
                let (lo, hi) = (row * w + c.saturating_sub(link), row * w + (c + link).min(w - 1));
                let from = old.partition_point(|&j| j < lo);
                for k in (from..old.len()).take_while(|&k| old[k] <= hi) {
                    redo[self.group_of[k] as usize] = true;
                }
            }
        }
        // kept groups as they were, the rest clustered again (they are whole
        // linked groups of `frontier`: a kept group links to none of them)
        let again: Vec<usize> =
            frontier.iter().copied().filter(|&i| in_old(i).is_none_or(|k| redo[self.group_of[k] as usize])).collect();
        let mut groups: Vec<(usize, Vec<FrontierCluster>)> = self
            .groups
            .iter()
            .zip(&redo)
            .filter(|(g, &r)| !r && !g.is_empty())
            .map(|(g, _)| (first_cell(g), g.clone()))
            .collect();
        for members in linked_groups(grid, &again, self.link_cells) {
            groups.push((members[0], pieces(grid, members, self.max_extent_cells).collect()));
        }
        // numbered by first cell, as `new` numbers them
        groups.sort_unstable_by_key(|(first, _)| *first);
        let mut group_of = vec![0; frontier.len()];
        for (g, (_, clusters)) in groups.iter().enumerate() {
            for i in clusters.iter().flat_map(|c| &c.cells) {
                if let Ok(k) = frontier.binary_search(i) {
                    group_of[k] = g as u32;
                }
            }
        }
        Self {
            frontier: frontier.to_vec(),
            group_of,
            gone: vec![false; frontier.len()],
            groups: groups.into_iter().map(|(_, c)| c).collect(),
            link_cells: self.link_cells,
            max_extent_cells: self.max_extent_cells,
            width: self.width,
        }
    }

    /// Group `g` is `members` (ascending): its cells point to it, its clusters are cut.
    fn set_group(&mut self, grid: &Grid, g: usize, members: Vec<usize>) {
        for i in &members {
            if let Ok(k) = self.frontier.binary_search(i) {
                self.group_of[k] = g as u32;
            }
        }
        self.groups[g] = pieces(grid, members, self.max_extent_cells).collect();
    }

    /// The frontier these clusters are of (ascending), left-out cells included.
    pub fn frontier(&self) -> &[usize] {
        &self.frontier
    }

    /// How many clusters there are.
    pub fn len(&self) -> usize {
        self.groups.iter().map(Vec::len).sum()
    }

    /// Whether there is no cluster.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// All the clusters, as [`cluster_frontiers`] gives them for the cells
    /// not left out.
    pub fn all(&self) -> Vec<FrontierCluster> {
        let mut groups: Vec<&Vec<FrontierCluster>> = self.groups.iter().filter(|g| !g.is_empty()).collect();
        groups.sort_by_key(|g| first_cell(g));
        groups.into_iter().flatten().cloned().collect()
    }

    /// Leave out for good the cells marked in `removed` (by position in
    /// [`FrontierClusters::frontier`]): the groups they were in are
    /// clustered again, and [`FrontierClusters::all`] and
    /// [`FrontierClusters::without`] no longer see them.
    pub fn leave_out(&mut self, grid: &Grid, removed: &[bool]) {
        self.leave_out_reporting(grid, removed, false);
    }

    /// [`FrontierClusters::leave_out`], returning the clusters it took
    /// away and those it made of what was left of their groups (a cluster
    /// may be in both: its group was touched, not the cluster).
    pub fn leave_out_changed(&mut self, grid: &Grid, removed: &[bool]) -> (Vec<FrontierCluster>, Vec<FrontierCluster>) {
        self.leave_out_reporting(grid, removed, true)
    }

    /// Both: the clusters taken away and made are collected only when
    /// `report` (a decision's claim, one by one, needs none of them).
    fn leave_out_reporting(
        &mut self,
        grid: &Grid,
        removed: &[bool],
        report: bool,
    ) -> (Vec<FrontierCluster>, Vec<FrontierCluster>) {
        let (mut gone, mut made) = (Vec::new(), Vec::new());
        let mut touched = Vec::new();
        for (k, _) in removed.iter().enumerate().filter(|(_, &r)| r) {
            if !std::mem::replace(&mut self.gone[k], true) {
                touched.push(self.group_of[k] as usize);
            }
        }
        touched.sort_unstable();
        touched.dedup();
        for g in touched {
            let old = std::mem::take(&mut self.groups[g]);
            let mut left: Vec<usize> = old.iter().flat_map(|c| c.cells.iter().copied()).collect();
            left.retain(|i| self.frontier.binary_search(i).is_ok_and(|k| !self.gone[k]));
            left.sort_unstable();
            if report {
                gone.extend(old);
            }
            for (n, members) in linked_groups(grid, &left, self.link_cells).into_iter().enumerate() {
                let at = if n == 0 { g } else { self.groups.len() };
                if n > 0 {
                    self.groups.push(Vec::new());
                }
                self.set_group(grid, at, members);
                if report {
                    made.extend(self.groups[at].iter().cloned());
                }
            }
        }
        (gone, made)
    }

    /// The clusters of the frontier without the cells marked in `removed`
    /// (by position in [`FrontierClusters::frontier`]) and those left out:
    /// equal, in order, to [`cluster_frontiers`] of the cells kept. Groups
    /// with no cell removed keep their clusters; the others are clustered
    /// again.
    pub fn without(&self, grid: &Grid, removed: &[bool]) -> Vec<FrontierCluster> {
        let mut touched = vec![false; self.groups.len()];
        let newly = |k: usize| removed.get(k).copied().unwrap_or(false) && !self.gone[k];
        for k in (0..self.frontier.len()).filter(|&k| newly(k)) {
            touched[self.group_of[k] as usize] = true;
        }
        let mut kept: Vec<Vec<usize>> = vec![Vec::new(); self.groups.len()];
        for (k, &i) in self.frontier.iter().enumerate() {
            let g = self.group_of[k] as usize;
            if touched[g] && !self.gone[k] && !newly(k) {
                kept[g].push(i);
            }
        }
        // (first cell, clusters) of every group left, then in that order
        let mut out: Vec<(usize, Vec<FrontierCluster>)> = Vec::with_capacity(self.groups.len());
        for (g, clusters) in self.groups.iter().enumerate() {
            if !touched[g] {
                if !clusters.is_empty() {
                    out.push((first_cell(clusters), clusters.clone()));
                }
                continue;
            }
            for members in linked_groups(grid, &kept[g], self.link_cells) {
                let first = members[0];
                out.push((first, pieces(grid, members, self.max_extent_cells).collect()));
            }
        }
        out.sort_by_key(|(first, _)| *first);
        out.into_iter().flat_map(|(_, c)| c).collect()
    }
}

/// Split a member list into pieces whose bounding box is at most `max_extent`
/// cells on a side, by bucketing members on a square lattice.
fn split_by_extent(grid: &Grid, members: Vec<usize>, max_extent: u32) -> Vec<Vec<usize>> {
    if max_extent == 0 {
        return vec![members];
    }
    let (mut r0, mut r1, mut c0, mut c1) = (u32::MAX, 0, u32::MAX, 0);
    for &i in &members {
        let p = grid.pos(i);
        r0 = r0.min(p.row);
        r1 = r1.max(p.row);
        c0 = c0.min(p.col);
        c1 = c1.max(p.col);
    }
    if r1 - r0 < max_extent && c1 - c0 < max_extent {
        return vec![members];
    }
    let mut buckets: std::collections::BTreeMap<(u32, u32), Vec<usize>> = Default::default();
    for i in members {
        let p = grid.pos(i);
        buckets.entry(((p.row - r0) / max_extent, (p.col - c0) / max_extent)).or_default().push(i);
    }
    buckets.into_values().collect()
}

impl FrontierCluster {
    /// A cluster of the given member cells (non-empty, linear indices).
    pub fn from_cells(grid: &Grid, cells: Vec<usize>) -> Self {
        make_cluster(grid, cells)
    }
}

fn make_cluster(grid: &Grid, cells: Vec<usize>) -> FrontierCluster {
    let n = cells.len() as f64;
    let (sr, sc) = cells.iter().fold((0.0, 0.0), |(sr, sc), &i| {
        let p = grid.pos(i);
        (sr + p.row as f64, sc + p.col as f64)
    });
    let centroid = (sr / n, sc / n);
    let mut best = cells[0];
    let mut best_d = f64::INFINITY;
    for &i in &cells {
        let p = grid.pos(i);
        let d = (p.row as f64 - centroid.0).powi(2) + (p.col as f64 - centroid.1).powi(2);
        if d < best_d {
            best_d = d;
            best = i;
        }
    }
    FrontierCluster { representative: grid.pos(best), cells, centroid }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontier::frontier_cells;
    use crate::grid::Cell;

    /// Clusters the plain way: a whole-map membership map, every neighbour
    /// looked up, seeds in the given order.
    fn clusters_by_map(grid: &Grid, frontier: &[usize], link: i64, max_extent: u32) -> Vec<FrontierCluster> {
        let mut member = vec![false; grid.len()];
        frontier.iter().for_each(|&i| member[i] = true);
        let mut out = Vec::new();
        for &seed in frontier {
            if !std::mem::take(&mut member[seed]) {
                continue;
            }
            let (mut stack, mut cells) = (vec![seed], Vec::new());
            while let Some(i) = stack.pop() {
                cells.push(i);
                let p = grid.pos(i);
                for (dr, dc) in (-link..=link).flat_map(|dr| (-link..=link).map(move |dc| (dr, dc))) {
                    let (r, c) = (p.row as i64 + dr, p.col as i64 + dc);
                    if grid.contains(r, c)
                        && std::mem::take(&mut member[r as usize * grid.width() as usize + c as usize])
                    {
                        stack.push(r as usize * grid.width() as usize + c as usize);
                    }
                }
            }
            cells.sort_unstable();
            out.extend(split_by_extent(grid, cells, max_extent).into_iter().map(|c| make_cluster(grid, c)));
        }
        out
    }

    proptest::proptest! {
        /// The clusters found through the sorted frontier are those of a
        /// whole-map search, in the same order, for any link and split.
        #[test]
        fn clusters_equal_a_whole_map_search(
            seed in 0u64..100_000, w in 1u32..40, h in 1u32..40, link in 1u32..4, extent in 0u32..8, shuffle: bool,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(4) as usize]).collect();
            let g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let mut f = frontier_cells(&g);
            if shuffle {
                for k in (1..f.len()).rev() {
                    f.swap(k, rng.below(k as u64 + 1) as usize);
                }
            }
            proptest::prop_assert_eq!(cluster_frontiers(&g, &f, link, extent), clusters_by_map(&g, &f, link as i64, extent));
        }
    }

    #[test]
    fn clusters_are_connected_groups() {
        let g = Grid::from_ascii(
            "
            ??#######??
            ..#.....#..
            ..#.....#..
            ###########",
            0.2,
        )
        .unwrap();
        let f = frontier_cells(&g);
        let clusters = cluster_frontiers(&g, &f, 1, 0);
        assert_eq!(clusters.len(), 2);
        // (1,0), (1,1) and (2,0) (the grid edge is unknown) on each side.
        assert_eq!(clusters[0].size(), 3);
        assert_eq!(clusters[1].size(), 3);
        for c in &clusters {
            assert!(c.cells.contains(&g.index(c.representative)));
        }
    }

    #[test]
    fn long_clusters_are_split() {
        let g = Grid::from_ascii("????????????\n............\n............\n", 0.2).unwrap();
        let f = frontier_cells(&g);
        assert_eq!(cluster_frontiers(&g, &f, 1, 0).len(), 1);
        let pieces = cluster_frontiers(&g, &f, 1, 4);
        assert_eq!(pieces.len(), 3);
        assert_eq!(pieces.iter().map(FrontierCluster::size).sum::<usize>(), f.len());
    }

    proptest::proptest! {
        /// A pass's clusters less any cells equal the clusters of the cells left.
        #[test]
        fn clusters_without_cells_equal_clustering_what_is_left(
            seed in 0u64..100_000, w in 1u32..40, h in 1u32..40, link in 1u32..4, extent in 0u32..8, cut in 0u64..4,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(4) as usize]).collect();
            let g = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let f = frontier_cells(&g);
            let pass = FrontierClusters::new(&g, &f, link, extent);
            proptest::prop_assert_eq!(pass.all(), cluster_frontiers(&g, &f, link, extent));
            // a few cells or many removed, sometimes none
            let removed: Vec<bool> = f.iter().map(|_| rng.below(8) < cut).collect();
            let left: Vec<usize> = f.iter().zip(&removed).filter(|(_, &r)| !r).map(|(&i, _)| i).collect();
            proptest::prop_assert_eq!(pass.without(&g, &removed), cluster_frontiers(&g, &left, link, extent));
            // cells left out for good, in two rounds, then more removed for one decision
            let mut pass = pass;
            let mut gone = vec![false; f.len()];
            for _ in 0..2 {
                let round: Vec<bool> = f.iter().map(|_| rng.below(8) < cut).collect();
                pass.leave_out(&g, &round);
                gone.iter_mut().zip(&round).for_each(|(g, &r)| *g |= r);
                let left: Vec<usize> = f.iter().zip(&gone).filter(|(_, &r)| !r).map(|(&i, _)| i).collect();
                proptest::prop_assert_eq!(pass.all(), cluster_frontiers(&g, &left, link, extent));
                proptest::prop_assert_eq!(pass.len(), pass.all().len());
            }
            let both: Vec<bool> = gone.iter().zip(&removed).map(|(&a, &b)| a || b).collect();
            let left: Vec<usize> = f.iter().zip(&both).filter(|(_, &r)| !r).map(|(&i, _)| i).collect();
            proptest::prop_assert_eq!(pass.without(&g, &removed), cluster_frontiers(&g, &left, link, extent));
        }
    }

    proptest::proptest! {
        /// Clusters brought up to date along random edits of the cell set
        /// (blocks of cells added and removed, as merged tiles change a
        /// frontier) equal the clusters found from scratch at every step.
        #[test]
        fn updated_clusters_equal_a_full_recomputation(
            seed in 0u64..100_000, w in 1u32..40, h in 1u32..40, link in 1u32..4, extent in 0u32..8, steps in 1usize..8,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let g = Grid::from_cells(w, h, 0.2, vec![Cell::Unknown; (w * h) as usize]).unwrap();
            let mut member: Vec<bool> = (0..w * h).map(|_| rng.below(4) == 0).collect();
            let cells = |m: &[bool]| -> Vec<usize> { (0..m.len()).filter(|&i| m[i]).collect() };
            let mut clusters = FrontierClusters::new(&g, &cells(&member), link, extent);
            for _ in 0..steps {
                // a block of cells redrawn, denser or sparser than before
                let (r0, c0) = (rng.below(u64::from(h)) as u32, rng.below(u64::from(w)) as u32);
                let (bh, bw, density) = (1 + rng.below(6) as u32, 1 + rng.below(6) as u32, rng.below(5));
                for r in r0..(r0 + bh).min(h) {
                    for c in c0..(c0 + bw).min(w) {
                        member[(r * w + c) as usize] = rng.below(4) < density;
                    }
                }
                let f = cells(&member);
                clusters = clusters.updated(&g, &f);
                proptest::prop_assert_eq!(&clusters, &FrontierClusters::new(&g, &f, link, extent));
            }
        }
    }
}
