//! A fleet's split of the predicted floor (`--tour-split viewpoints`):
//! once a pass, the viewpoint cover `p2-tour` would tour on the predicted
//! map is divided into one open tour per robot with the least makespan
//! ([`split_open_tours`], each robot's tour starting where the robot will
//! be: its current plan is kept as a fixed start), and every target cell
//! goes to the robot whose tour sees it. Each robot's `p2-tour` then covers
//! only its own targets ([`crate::plan::Allotment::Targets`]), so robots
//! split a building they have not seen instead of touring all of it from
//! where they stand. Re-split every pass as the map is revealed, with
//! hysteresis: the last pass's shares are kept (each viewpoint to the robot
//! that owned most of what it sees, new ones to the nearest robot) unless
//! the new split's makespan is shorter by [`RESPLIT_MARGIN`].

use crate::explore::cover::{
    candidate_viewpoints, coverage_targets, drop_unreachable, exact_cost, footprint, greedy_cover, sure_walls,
    tour_costs,
};
use crate::explore::tour::TourParams;
use crate::frontier::clusters::FrontierCluster;
use crate::grid::rays::RayTable;
use crate::grid::{CellPos, Grid};
use crate::nav::paircost::PathCostCache;
use crate::nav::{cost_to_m, distance_field};
use crate::plan::NO_OWNER;
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

use super::allocate::{makespan, split_clusters, split_open_tours, SplitRule};
use super::SharedPass;

/// A new split replaces the last pass's shares only when its makespan is
/// shorter than theirs by this share.
pub const RESPLIT_MARGIN: f64 = 0.1;

/// The pass's viewpoint cover divided among the robots.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViewpointSplit {
    /// Per cell of the map, the robot whose tour sees it first (index into
    /// the starts given), [`NO_OWNER`] where no tour sees a target.
    pub owner: Vec<u8>,
    /// Per robot, its viewpoints in visiting order.
    pub tours: Vec<Vec<CellPos>>,
    /// Per robot, its tour's length (m, on the predicted map), the start's
    /// offset included.
    pub tour_m: Vec<f64>,
}

impl ViewpointSplit {
    /// The longest tour (m).
    pub fn makespan_m(&self) -> f64 {
        makespan(&self.tour_m)
    }
}

/// Split the viewpoint cover of `predicted` (with its walls' P(occupied)
/// `walls`, as [`crate::explore::P2Tour`] covers it from `clusters` of the
/// observed `map`) among robots at `starts` (a cell, and how far (m) the
/// robot still drives before it is there). At most 254 robots get a share;
/// the cover is reached from the first start. `previous` is the last
/// pass's [`ViewpointSplit::owner`] (same robots, same map size), kept
/// unless the new split is shorter by [`RESPLIT_MARGIN`].
#[allow(clippy::too_many_arguments)]
pub fn split_viewpoints(
    map: &Grid,
    predicted: &Grid,
    walls: &[u8],
    clusters: &[FrontierCluster],
    starts: &[(CellPos, f64)],
    params: &TourParams,
    solver: &SolverOptions,
    previous: Option<&[u8]>,
) -> ViewpointSplit {
    let starts = &starts[..starts.len().min(usize::from(NO_OWNER))];
    let mut split = ViewpointSplit { owner: vec![NO_OWNER; map.len()], ..ViewpointSplit::default() };
    let Some(&(first, _)) = starts.first() else { return split };
    if predicted.len() != map.len() || walls.len() != map.len() {
        return split;
    }
    let sure = sure_walls(predicted, walls, params.min_wall_probability);
    let mut target = coverage_targets(map, clusters, predicted, &sure);
    let field = distance_field(predicted, first, &[]);
    if params.reachable_targets_only {
        drop_unreachable(&mut target, predicted, &field);
    }
    let viewpoints = candidate_viewpoints(map, clusters, predicted, &field, params);
    let res = map.resolution_m();
    let rays = RayTable::new(params.sensor_range_m / res, params.rays);
    let mut stamp = vec![u32::MAX; predicted.len()];
    let sets: Vec<Vec<u32>> = viewpoints
        .iter()
        .enumerate()
        .map(|(v, &p)| footprint(predicted, &rays, p, &target, &mut stamp, v as u32))
        .collect();
    let n = clusters.len();
    let min_gain = params.min_gain_cells.max(1);
    let chosen = greedy_cover(&sets, predicted.len(), |j| if j < n { 1 } else { min_gain });
    if chosen.is_empty() {
        return split;
    }
    // nodes: the starts, then the chosen viewpoints
    let m = starts.len();
    let nodes: Vec<CellPos> = starts.iter().map(|&(c, _)| c).chain(chosen.iter().map(|&j| viewpoints[j])).collect();
    let costs = tour_costs(predicted, &nodes, exact_cost(params, res));
    let dist = |a: usize, b: usize| {
        let offset = if a < m { starts[a].1.max(0.0) } else { 0.0 };
        offset + cost_to_m(costs.get(a, b).min(f64::from(u32::MAX - 1)) as u32, res)
    };
    let (mut tours, mut tour_m) = split_open_tours(m, chosen.len(), &dist, solver);
    if let Some(prev) = previous.filter(|p| p.len() == map.len()) {
        let shares: Vec<Option<u8>> = chosen.iter().map(|&j| plurality(&sets[j], prev, m)).collect();
        let (kept, kept_m) = keep_shares(&shares, m, &dist, solver);
        if makespan(&tour_m) >= makespan(&kept_m) * (1.0 - RESPLIT_MARGIN) {
            (tours, tour_m) = (kept, kept_m);
        }
    }
    // each target to the robot of the first chosen viewpoint (in cover order) that sees it
    let mut robot_of = vec![NO_OWNER; chosen.len()];
    for (k, tour) in tours.iter().enumerate() {
        for &t in tour {
            robot_of[t] = k as u8;
        }
    }
    for (t, &j) in chosen.iter().enumerate() {
        for &i in &sets[j] {
            let o = &mut split.owner[i as usize];
            if *o == NO_OWNER {
                *o = robot_of[t];
            }
        }
    }
    split.tours = tours.iter().map(|tour| tour.iter().map(|&t| viewpoints[chosen[t]]).collect()).collect();
    split.tour_m = tour_m;
    split
}

impl SharedPass {
    /// Divide `clusters` (the pass's, blacklisted cells left out) among
    /// robots at `starts` (a cell, and how far (m) the robot is from it)
    /// by `rule` ([`split_clusters`]); with [`SplitRule::Viewpoints`] and a
    /// prediction, the viewpoint cover of the prediction as `p2-tour` with
    /// `tour` makes it ([`split_viewpoints`], keeping `previous`, the last
    /// pass's [`ViewpointSplit::owner`], unless a new split is much shorter).
    #[allow(clippy::too_many_arguments)]
    pub fn split(
        &mut self,
        map: &Grid,
        clusters: &[FrontierCluster],
        starts: &[(CellPos, f64)],
        rule: SplitRule,
        costs: Option<&PathCostCache>,
        tour: &TourParams,
        previous: Option<&[u8]>,
    ) {
        let solver = SolverOptions::default();
        if let (SplitRule::Viewpoints, Some(predicted), Some(walls)) =
            (rule, self.predicted.as_ref(), self.predicted_walls.as_deref())
        {
            let cover = tour.coarse();
            self.targets = Some(split_viewpoints(map, predicted, walls, clusters, starts, &cover, &solver, previous));
            return;
        }
        self.split = Some(split_clusters(map, clusters, starts, rule, costs, &solver));
    }
}

/// The robot (below `robots`) owning most of `cells` in `owner`, if any.
fn plurality(cells: &[u32], owner: &[u8], robots: usize) -> Option<u8> {
    let mut count = vec![0usize; robots];
    for &i in cells {
        if let Some(c) = count.get_mut(usize::from(owner[i as usize])) {
            *c += 1;
        }
    }
    let (k, &most) = count.iter().enumerate().max_by_key(|&(k, &c)| (c, std::cmp::Reverse(k)))?;
    (most > 0).then_some(k as u8)
}

/// The tours of `robots` robots when target `t` goes to robot `shares[t]`
/// (`None`: to the robot nearest to it by `dist`), each its open tour from
/// its start (as [`split_open_tours`] gives them: targets in visiting
/// order, and lengths).
fn keep_shares(
    shares: &[Option<u8>],
    robots: usize,
    dist: &dyn Fn(usize, usize) -> f64,
    solver: &SolverOptions,
) -> (Vec<Vec<usize>>, Vec<f64>) {
    let mut mine = vec![Vec::new(); robots];
    for (t, share) in shares.iter().enumerate() {
        let nearest = || (0..robots).min_by(|&a, &b| dist(a, robots + t).total_cmp(&dist(b, robots + t)));
        if let Some(k) = share.map(usize::from).or_else(nearest) {
            mine[k].push(t);
        }
    }
    let mut lens = vec![0.0; robots];
    for (k, targets) in mine.iter_mut().enumerate() {
        // node 0 the robot's start, then its targets (returning is free: an open tour)
        let node = |a: usize| if a == 0 { k } else { robots + targets[a - 1] };
        let costs = CostMatrix::from_fn(targets.len() + 1, |a, b| if b == 0 { 0.0 } else { dist(node(a), node(b)) });
        let s = solve_open_path(&costs, 0, solver);
        lens[k] = s.cost;
        *targets = s.order.iter().skip(1).map(|&a| targets[a - 1]).collect();
    }
    (mine, lens)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontier::clusters::cluster_frontiers;
    use crate::frontier::frontier_cells_with;
    use crate::grid::Cell;

    /// Two wings left and right of a hall; the robots have seen the hall only.
    fn two_wings() -> (Grid, Grid) {
        let truth = Grid::from_ascii(
            "
            ##################################################
            #..........#..........................#..........#
            #..........#..........................#..........#
            #..........#..........................#..........#
            #..........#..........................#..........#
            #................................................#
            #..........#..........................#..........#
            #..........#..........................#..........#
            #..........#..........................#..........#
            ##################################################",
            0.2,
        )
        .unwrap();
        let mut seen = truth.clone();
        for r in 0..seen.height() {
            for c in 0..seen.width() {
                if !(12..=37).contains(&c) {
                    seen.set(CellPos::new(r, c), Cell::Unknown);
                }
            }
        }
        (truth, seen)
    }

    /// [`two_wings`] with its clusters, the truth's walls (sure) and a short
    /// sensor and lattice that fit it.
    struct Hall {
        truth: Grid,
        seen: Grid,
        clusters: Vec<FrontierCluster>,
        walls: Vec<u8>,
        params: TourParams,
    }

    fn hall() -> Hall {
        let (truth, seen) = two_wings();
        let frontier = frontier_cells_with(&seen, true);
        let clusters = cluster_frontiers(&seen, &frontier, 2, 40);
        let walls: Vec<u8> = truth.cells().iter().map(|&c| if c == Cell::Occupied { 255 } else { 0 }).collect();
        let params = TourParams { sensor_range_m: 3.0, viewpoint_spacing_m: 0.6, ..TourParams::default() };
        Hall { truth, seen, clusters, walls, params }
    }

    #[test]
    fn two_robots_in_the_hall_take_one_wing_each() {
        let Hall { truth, seen, clusters, walls, params } = hall();
        let starts = [(CellPos::new(5, 22), 0.0), (CellPos::new(5, 27), 0.0)];
        let s = SolverOptions::default();
        let split = split_viewpoints(&seen, &truth, &walls, &clusters, &starts, &params, &s, None);
        assert_eq!(split.tours.len(), 2);
        let wing_of = |k: u8| -> (usize, usize) {
            let cols = (0..seen.len()).filter(|&i| split.owner[i] == k).map(|i| seen.pos(i).col);
            cols.fold((0, 0), |(l, r), c| if c < 12 { (l + 1, r) } else { (l, r + 1) })
        };
        let (l0, r0) = wing_of(0);
        let (l1, r1) = wing_of(1);
        assert!(l0 > 0 && r0 == 0, "robot 0 (the left one) takes the left wing: {l0} / {r0}");
        assert!(r1 > 0 && l1 == 0, "robot 1 takes the right wing: {l1} / {r1}");
        let targets: Vec<usize> =
            (0..seen.len()).filter(|&i| seen.cells()[i] == Cell::Unknown && truth.cells()[i] == Cell::Free).collect();
        let owned = targets.iter().filter(|&&i| split.owner[i] != NO_OWNER).count();
        assert!(
            owned * 10 >= targets.len() * 9,
            "most targets predicted free have a robot: {owned} of {}",
            targets.len()
        );
        assert!(split.makespan_m() > 0.0);
    }

    #[test]
    fn the_last_shares_are_kept_unless_a_new_split_is_much_shorter() {
        let Hall { truth, seen, clusters, walls, params } = hall();
        let s = SolverOptions::default();
        let right_of =
            |split: &ViewpointSplit, k: u8| (0..seen.len()).any(|i| split.owner[i] == k && seen.pos(i).col > 37);
        // last pass: robot 0 had the right wing, robot 1 the left
        let swapped: Vec<u8> = (0..seen.len()).map(|i| if seen.pos(i).col > 37 { 0 } else { 1 }).collect();
        let near = [(CellPos::new(5, 24), 0.0), (CellPos::new(5, 25), 0.0)];
        let kept = split_viewpoints(&seen, &truth, &walls, &clusters, &near, &params, &s, Some(&swapped));
        assert!(right_of(&kept, 0) && !right_of(&kept, 1), "a split hardly shorter keeps the shares");
        // robot 0 far left, robot 1 far right: keeping the shares would cross the hall twice
        let far = [(CellPos::new(5, 13), 0.0), (CellPos::new(5, 36), 0.0)];
        let new = split_viewpoints(&seen, &truth, &walls, &clusters, &far, &params, &s, Some(&swapped));
        assert!(!right_of(&new, 0) && right_of(&new, 1), "a much shorter split replaces them");
    }

    #[test]
    fn without_robots_or_a_matching_prediction_nothing_is_split() {
        let (truth, seen) = two_wings();
        let walls = vec![0u8; truth.len()];
        let p = TourParams::default();
        let s = SolverOptions::default();
        assert!(split_viewpoints(&seen, &truth, &walls, &[], &[], &p, &s, None).tours.is_empty());
        let small = Grid::from_ascii("..\n..", 0.2).unwrap();
        let at = [(CellPos::new(5, 22), 0.0)];
        let split = split_viewpoints(&seen, &small, &walls, &[], &at, &p, &s, None);
        assert!(split.tours.is_empty() && split.owner.iter().all(|&o| o == NO_OWNER));
    }
}
