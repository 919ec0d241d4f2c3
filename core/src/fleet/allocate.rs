//! Fleet allocation: the rooms with frontiers ([`allocate_rooms`]), or the
//! frontier clusters ([`split_clusters`]), divided among the robots so that
//! the longest robot tour is short (min-makespan), each tour an open path
//! from where the robot will be; or, for clusters, each to the robot
//! nearest to it ([`SplitRule::Nearest`]).
//!
//! The multi-robot tour is solved as one asymmetric open path with a dummy
//! depot per robot (RACER-style, [`split_open_tours`]): from a depot to a
//! target costs the robot's distance to it (room-graph distance for rooms,
//! path cost for clusters), from a target back to any depot costs nothing
//! (a robot's tour ends there and the next robot's begins), depot to depot
//! nothing (a robot with no targets). The project's own solver gives the
//! min-sum split; a local search then moves single targets from the longest
//! tour to wherever they shorten it, while (makespan, total) decreases.

use petgraph::algo::dijkstra;
use petgraph::graph::NodeIndex;

use crate::frontier::clusters::FrontierCluster;
use crate::grid::{CellPos, Grid};
use crate::nav::paircost::PathCostCache;
use crate::nav::{cost_to_m, pairwise_costs, UNREACHABLE};
use crate::rooms::graph::{room_of, RoomGraph};
use crate::rooms::shared::SharedRooms;
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

/// Room-graph distance (m) between rooms in different components.
const APART_M: f64 = 1e6;

/// Rooms of each robot, in its visiting order.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomAllocation {
    /// Per robot (in the order given), its rooms; empty for a robot in no
    /// room or with nothing to do.
    pub rooms: Vec<Vec<u32>>,
    /// Tour length (m, room-graph distances) per robot.
    pub tour_m: Vec<f64>,
}

impl RoomAllocation {
    /// The longest tour (m).
    pub fn makespan_m(&self) -> f64 {
        makespan(&self.tour_m)
    }
}

/// A planning pass's allocation: the open rooms of `rooms` (the pass's
/// predicted rooms, or the observed map's) divided among robots at `robots`.
pub fn allocate_pass(map: &Grid, rooms: &SharedRooms, robots: &[CellPos], solver: &SolverOptions) -> RoomAllocation {
    let starts: Vec<Option<u32>> = robots.iter().map(|&p| room_of(&rooms.seg, map, p)).collect();
    allocate_rooms(&rooms.graph, &starts, solver)
}

/// Divide the rooms of `graph` that have frontiers among robots standing in
/// `starts` (`None`: the robot stands in no room and gets none).
pub fn allocate_rooms(graph: &RoomGraph, starts: &[Option<u32>], solver: &SolverOptions) -> RoomAllocation {
    let empty = RoomAllocation { rooms: vec![Vec::new(); starts.len()], tour_m: vec![0.0; starts.len()] };
    let targets: Vec<u32> =
        (0..graph.rooms() as u32).filter(|&r| graph.graph[NodeIndex::new(r as usize)].has_frontier).collect();
    let robots: Vec<(usize, u32)> = starts.iter().enumerate().filter_map(|(k, s)| s.map(|r| (k, r))).collect();
    if targets.is_empty() || robots.is_empty() {
        return empty;
    }
    // nodes: one depot per robot in a room, then the target rooms
    let m = robots.len();
    let nodes: Vec<u32> = robots.iter().map(|&(_, r)| r).chain(targets.iter().copied()).collect();
    let dist: Vec<Vec<f64>> = nodes
        .iter()
        .map(|&from| {
            let d = dijkstra(&graph.graph, NodeIndex::new(from as usize), None, |e| *e.weight());
            nodes.iter().map(|&to| d.get(&NodeIndex::new(to as usize)).copied().unwrap_or(APART_M)).collect()
        })
        .collect();
    let (tours, lens) = split_open_tours(m, targets.len(), &|a, b| dist[a][b], solver);
    let mut out = empty;
    for (i, &(k, _)) in robots.iter().enumerate() {
        out.tour_m[k] = lens[i];
        out.rooms[k] = tours[i].iter().map(|&t| nodes[m + t]).collect();
    }
    out
}

/// Path cost (m) between cells with no path between them: far, finite.
const NO_PATH_M: f64 = 1e6;

/// How [`split_clusters`] divides the clusters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplitRule {
    /// One open tour per robot with the least makespan ([`split_open_tours`]).
    Makespan,
    /// Each cluster to the robot nearest to it by path cost (a Voronoi
    /// split of the frontier), each robot's clusters nearest first.
    Nearest,
    /// The pass's viewpoint cover of the predicted floor, split into one
    /// least-makespan tour per robot ([`crate::fleet::viewpoints`]); with a
    /// strategy that predicts nothing, [`SplitRule::Makespan`] of the
    /// frontier clusters.
    Viewpoints,
}

impl SplitRule {
    /// The rule called `name` (`makespan`, `nearest`, `viewpoints`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "makespan" => Some(Self::Makespan),
            "nearest" => Some(Self::Nearest),
            "viewpoints" => Some(Self::Viewpoints),
            _ => None,
        }
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Makespan => "makespan",
            Self::Nearest => "nearest",
            Self::Viewpoints => "viewpoints",
        }
    }
}

/// A planning pass's frontier clusters divided among the robots by a
/// [`SplitRule`] on path costs of the map, each robot's share starting
/// where the robot will be.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TourSplit {
    /// Per robot (in the order given), the frontier cells of its clusters,
    /// ascending.
    pub cells: Vec<Vec<usize>>,
    /// The frontier cells of every robot's clusters, ascending.
    pub all: Vec<usize>,
    /// Per robot, its clusters' representatives in visiting order.
    pub tours: Vec<Vec<CellPos>>,
    /// Per robot, its tour's length (m), the start's offset included.
    pub tour_m: Vec<f64>,
}

impl TourSplit {
    /// The longest tour (m).
    pub fn makespan_m(&self) -> f64 {
        makespan(&self.tour_m)
    }
}

/// Divide `clusters` among robots starting at `starts` (cell, and how far
/// (m) the robot has still to drive before it is there: a busy robot's
/// tour begins at its goal) by `rule`, on path costs of `map` (from
/// `costs` where a pass keeps them).
pub fn split_clusters(
    map: &Grid,
    clusters: &[FrontierCluster],
    starts: &[(CellPos, f64)],
    rule: SplitRule,
    costs: Option<&PathCostCache>,
    solver: &SolverOptions,
) -> TourSplit {
    let (m, n) = (starts.len(), clusters.len());
    let cells: Vec<CellPos> = starts.iter().map(|&(c, _)| c).chain(clusters.iter().map(|k| k.representative)).collect();
    let pair = match costs {
        Some(cache) => cache.pairwise(map, &cells),
        None => pairwise_costs(map, &cells),
    };
    let res = map.resolution_m();
    let dist = |a: usize, b: usize| -> f64 {
        let offset = if a < m { starts[a].1.max(0.0) } else { 0.0 };
        match pair[a * cells.len() + b] {
            UNREACHABLE => NO_PATH_M,
            c => offset + cost_to_m(c, res),
        }
    };
    let (tours, tour_m) = match rule {
        SplitRule::Makespan | SplitRule::Viewpoints => split_open_tours(m, n, &dist, solver),
        SplitRule::Nearest => split_nearest(m, n, &dist),
    };
    let mut split = TourSplit { tour_m, ..TourSplit::default() };
    for tour in &tours {
        let mut mine: Vec<usize> = tour.iter().flat_map(|&t| clusters[t].cells.iter().copied()).collect();
        mine.sort_unstable();
        split.all.extend_from_slice(&mine);
        split.cells.push(mine);
        split.tours.push(tour.iter().map(|&t| clusters[t].representative).collect());
    }
    split.all.sort_unstable();
    split.all.dedup();
    split
}

/// Each of `targets` targets to the robot of `robots` nearest to it by
/// `dist` (as [`split_open_tours`]'s), the lower index among equals; each
/// robot's targets nearest first, and its farthest target's cost as its
/// tour length.
fn split_nearest(robots: usize, targets: usize, dist: &dyn Fn(usize, usize) -> f64) -> (Vec<Vec<usize>>, Vec<f64>) {
    let mut tours = vec![Vec::new(); robots];
    for t in robots..robots + targets {
        if let Some(best) = (0..robots).min_by(|&a, &b| dist(a, t).total_cmp(&dist(b, t))) {
            tours[best].push(t);
        }
    }
    let mut lens = vec![0.0; robots];
    for (i, tour) in tours.iter_mut().enumerate() {
        tour.sort_by(|&a, &b| dist(i, a).total_cmp(&dist(i, b)));
        lens[i] = tour.last().map_or(0.0, |&t| dist(i, t));
    }
    let tours = tours.into_iter().map(|t| t.into_iter().map(|node| node - robots).collect()).collect();
    (tours, lens)
}

/// The least-makespan split of `targets` targets into one open tour per
/// robot of `robots`: node `i < robots` is robot `i`'s start, node
/// `robots + t` target `t`, and `dist(a, b)` the cost from node `a` to the
/// target node `b` (≥ 0, finite). Solved as one open path with a dummy
/// depot per robot (into a depot costs nothing), then balanced by moving
/// single targets out of the longest tour ([`balance`]). Gives, per robot,
/// its targets (`0..targets`) in visiting order, and its tour's length.
pub fn split_open_tours(
    robots: usize,
    targets: usize,
    dist: &dyn Fn(usize, usize) -> f64,
    solver: &SolverOptions,
) -> (Vec<Vec<usize>>, Vec<f64>) {
    let m = robots;
    if m == 0 {
        return (Vec::new(), Vec::new());
    }
    let costs = CostMatrix::from_fn(m + targets, |a, b| if b < m { 0.0 } else { dist(a, b) });
    let order = solve_open_path(&costs, 0, solver).order;
    // split at the depots: tours[i] = target node indices of robot i
    let mut tours: Vec<Vec<usize>> = vec![Vec::new(); m];
    let mut current = 0;
    for node in order {
        if node < m {
            current = node;
        } else {
            tours[current].push(node);
        }
    }
    balance(&mut tours, dist);
    let lens = tours.iter().enumerate().map(|(i, t)| tour_length(i, t, dist)).collect();
    let tours = tours.into_iter().map(|t| t.into_iter().map(|node| node - m).collect()).collect();
    (tours, lens)
}

/// The longest of the tour lengths `tour_m` (m; 0 without tours).
pub fn makespan(tour_m: &[f64]) -> f64 {
    tour_m.iter().copied().fold(0.0, f64::max)
}

/// The length of the open tour from node `depot` through `tour`.
fn tour_length(depot: usize, tour: &[usize], dist: &dyn Fn(usize, usize) -> f64) -> f64 {
    let mut at = depot;
    let mut sum = 0.0;
    for &t in tour {
        sum += dist(at, t);
        at = t;
    }
    sum
}

/// Move single targets out of the longest tour, each to the place in another
/// tour (or elsewhere in its own) that lowers (makespan, total) most, until
/// no move does. `tours[i]` holds node indices, robot `i`'s start is node
/// `i`, and `dist` the node-to-node costs.
fn balance(tours: &mut [Vec<usize>], dist: &dyn Fn(usize, usize) -> f64) {
    let length = |depot: usize, tour: &[usize]| tour_length(depot, tour, dist);
    // what inserting `node` before position `at` of robot `j`'s `tour` adds
    let insertion = |j: usize, tour: &[usize], at: usize, node: usize| -> f64 {
        let prev = if at == 0 { j } else { tour[at - 1] };
        dist(prev, node) + tour.get(at).map_or(0.0, |&next| dist(node, next) - dist(prev, next))
    };
    let key = |lens: &[f64]| (lens.iter().copied().fold(0.0, f64::max), lens.iter().sum::<f64>());
    let better = |a: (f64, f64), b: (f64, f64)| a.0 < b.0 - 1e-9 || (a.0 <= b.0 + 1e-9 && a.1 < b.1 - 1e-9);
    let mut lens: Vec<f64> = tours.iter().enumerate().map(|(i, t)| length(i, t)).collect();
    // each accepted move lowers the key, so this ends; the cap bounds the work
    for _ in 0..10_000 {
        let now = key(&lens);
        let longest = (0..tours.len()).max_by(|&a, &b| lens[a].total_cmp(&lens[b])).unwrap_or(0);
        let mut best: Option<((f64, f64), usize, usize, usize)> = None;
        let mut trial = lens.clone();
        for pos in 0..tours[longest].len() {
            let mut rest = tours[longest].clone();
            let node = rest.remove(pos);
            let rest_len = length(longest, &rest);
            for j in 0..tours.len() {
                let (base, base_len) = if j == longest { (&rest, rest_len) } else { (&tours[j], lens[j]) };
                for at in 0..=base.len() {
                    trial.copy_from_slice(&lens);
                    trial[longest] = rest_len;
                    trial[j] = base_len + insertion(j, base, at, node);
                    let k = key(&trial);
                    if better(k, best.map_or(now, |b| b.0)) {
                        best = Some((k, pos, j, at));
                    }
                }
            }
        }
        let Some((_, pos, j, at)) = best else { break };
        let node = tours[longest].remove(pos);
        tours[j].insert(at, node);
        lens[longest] = length(longest, &tours[longest]);
        lens[j] = length(j, &tours[j]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontier::frontier_cells;
    use crate::rooms::segment::{segment_rooms, SegmentParams};

    /// Five rooms in a row joined by doors; every room but the leftmost
    /// has an unknown pocket (a frontier).
    fn row_of_rooms(rooms: usize) -> (Grid, RoomGraph) {
        let width = rooms * 20 + 1;
        let mut rows = vec!["#".repeat(width)];
        for r in 0..20 {
            let mut row: Vec<char> = ".".repeat(width).chars().collect();
            for k in 0..=rooms {
                if k == 0 || k == rooms || !(8..13).contains(&r) {
                    row[k * 20] = '#';
                }
            }
            if r < 2 {
                for k in 1..rooms {
                    row[k * 20 + 5..k * 20 + 8].fill('?');
                }
            }
            rows.push(row.into_iter().collect());
        }
        rows.push("#".repeat(width));
        let g = Grid::from_ascii(&rows.join("\n"), 0.2).unwrap();
        let seg = segment_rooms(&g, &SegmentParams::default());
        assert_eq!(seg.rooms, rooms, "one room per bay");
        let graph = RoomGraph::build(&g, &seg, &frontier_cells(&g));
        (g, graph)
    }

    fn room_at(g: &Grid, graph: &RoomGraph, col: u32) -> u32 {
        let seg = segment_rooms(g, &SegmentParams::default());
        let _ = graph;
        room_of(&seg, g, CellPos::new(10, col)).unwrap()
    }

    #[test]
    fn every_open_room_goes_to_exactly_one_robot() {
        let (g, graph) = row_of_rooms(6);
        let starts = [Some(room_at(&g, &graph, 10)), None, Some(room_at(&g, &graph, 110))];
        let a = allocate_rooms(&graph, &starts, &SolverOptions::default());
        assert!(a.rooms[1].is_empty(), "a robot in no room gets none");
        let mut all: Vec<u32> = a.rooms.iter().flatten().copied().collect();
        all.sort_unstable();
        let open: Vec<u32> =
            (0..graph.rooms() as u32).filter(|&r| graph.graph[NodeIndex::new(r as usize)].has_frontier).collect();
        assert_eq!(all, open);
    }

    #[test]
    fn two_robots_at_the_ends_split_the_row_between_them() {
        let (g, graph) = row_of_rooms(6);
        let (left, right) = (room_at(&g, &graph, 10), room_at(&g, &graph, 110));
        let both = allocate_rooms(&graph, &[Some(left), Some(right)], &SolverOptions::default());
        let alone = allocate_rooms(&graph, &[Some(left)], &SolverOptions::default());
        assert!(!both.rooms[0].is_empty() && !both.rooms[1].is_empty(), "{both:?}");
        // min-sum alone would send one robot down the whole row; the
        // makespan of the pair is at most half the lone robot's, plus a room
        assert!(both.makespan_m() <= alone.makespan_m() / 2.0 + 4.5, "{both:?} vs {alone:?}");
        let near_left = room_at(&g, &graph, 30);
        assert!(both.rooms[0].contains(&near_left), "the left robot takes the room beside it: {both:?}");
    }

    #[test]
    fn two_robots_in_one_room_still_share_the_work() {
        let (g, graph) = row_of_rooms(5);
        let mid = room_at(&g, &graph, 50);
        let a = allocate_rooms(&graph, &[Some(mid), Some(mid)], &SolverOptions::default());
        assert!(!a.rooms[0].is_empty() && !a.rooms[1].is_empty(), "{a:?}");
        let lone = allocate_rooms(&graph, &[Some(mid)], &SolverOptions::default());
        assert!(a.makespan_m() < lone.makespan_m(), "{a:?} vs {lone:?}");
    }

    /// A corridor 301 cells long with unknown pockets in its top wall at
    /// `pockets` (columns), and its frontier's clusters.
    fn pocket_corridor(pockets: &[usize]) -> (Grid, Vec<FrontierCluster>) {
        let mut top: Vec<char> = "#".repeat(301).chars().collect();
        for &c in pockets {
            top[c - 1..=c + 1].fill('?');
        }
        let inner = format!("#{}#", ".".repeat(299));
        let rows: Vec<String> = std::iter::once(top.into_iter().collect())
            .chain(std::iter::repeat_n(inner, 5))
            .chain(["#".repeat(301)])
            .collect();
        let g = Grid::from_ascii(&rows.join("\n"), 0.2).unwrap();
        let clusters = crate::frontier::clusters::cluster_frontiers(&g, &frontier_cells(&g), 3, 40);
        assert_eq!(clusters.len(), pockets.len());
        (g, clusters)
    }

    #[test]
    fn a_tour_split_gives_every_cluster_to_exactly_one_robot() {
        let (g, clusters) = pocket_corridor(&[10, 50, 90, 130, 170, 210, 250, 290]);
        let starts = [(CellPos::new(3, 20), 0.0), (CellPos::new(3, 150), 0.0), (CellPos::new(3, 280), 4.0)];
        let costs = PathCostCache::default();
        for rule in [SplitRule::Makespan, SplitRule::Nearest] {
            for cache in [None, Some(&costs)] {
                let split = split_clusters(&g, &clusters, &starts, rule, cache, &SolverOptions::default());
                let mut all: Vec<usize> = split.cells.iter().flatten().copied().collect();
                all.sort_unstable();
                let mut expected: Vec<usize> = clusters.iter().flat_map(|c| c.cells.iter().copied()).collect();
                expected.sort_unstable();
                assert_eq!(all, expected, "{rule:?}: each cluster's cells once");
                assert_eq!(split.all, expected);
                assert_eq!(split.tours.iter().map(Vec::len).sum::<usize>(), clusters.len());
                assert!(
                    split.tours.iter().all(|t| !t.is_empty()),
                    "{rule:?}: three robots spread over the row: {split:?}"
                );
            }
        }
    }

    #[test]
    fn the_makespan_split_sends_the_second_robot_to_the_far_wing_and_nearest_splits_by_distance() {
        let (g, clusters) = pocket_corridor(&[10, 50, 90, 210, 250, 290]);
        let starts = [(CellPos::new(3, 140), 0.0), (CellPos::new(3, 142), 0.0)];
        let lone = split_clusters(&g, &clusters, &starts[..1], SplitRule::Makespan, None, &SolverOptions::default());
        for rule in [SplitRule::Makespan, SplitRule::Nearest] {
            let split = split_clusters(&g, &clusters, &starts, rule, None, &SolverOptions::default());
            let wing = |k: usize| split.tours[k].iter().map(|p| p.col < 150).collect::<Vec<_>>();
            assert_eq!(wing(0), vec![true; 3], "{rule:?}: robot 1 the left wing, nearest first: {split:?}");
            assert_eq!(wing(1), vec![false; 3], "{rule:?}: robot 2 the right wing: {split:?}");
            assert!(split.tours[0][0].col == 90 && split.tours[1][0].col == 210, "{split:?}");
        }
        let split = split_clusters(&g, &clusters, &starts, SplitRule::Makespan, None, &SolverOptions::default());
        assert!(split.makespan_m() < 0.6 * lone.makespan_m(), "{split:?} vs {lone:?}");
        // a busy robot's share starts at its goal, the drive there counted
        let far = [(CellPos::new(3, 140), 0.0), (CellPos::new(3, 142), 100.0)];
        let split = split_clusters(&g, &clusters, &far, SplitRule::Nearest, None, &SolverOptions::default());
        assert!(split.tours[1].is_empty(), "the robot 100 m from its start gets nothing: {split:?}");
    }
}
