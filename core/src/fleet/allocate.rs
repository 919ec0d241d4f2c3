//! Room-level fleet allocation: the rooms with frontiers are divided among
//! the robots so that the longest robot tour over the room graph is short
//! (min-makespan), each tour an open path from the robot's own room.
//!
//! The multi-robot tour is solved as one asymmetric open path with a dummy
//! depot per robot (RACER-style): from a depot to a room costs the robot's
//! room-graph distance to it, from a room back to any depot costs nothing
//! (a robot's tour ends there and the next robot's begins), depot to depot
//! nothing (a robot with no rooms). The project's own solver gives the
//! min-sum split; a local search then moves single rooms from the longest
//! tour to wherever they shorten it, while (makespan, total) decreases.

use petgraph::algo::dijkstra;
use petgraph::graph::NodeIndex;

use crate::grid::{CellPos, Grid};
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
        self.tour_m.iter().copied().fold(0.0, f64::max)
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
    let costs = CostMatrix::from_fn(nodes.len(), |a, b| match (a < m, b < m) {
        (_, true) => 0.0,
        (_, false) => dist[a][b],
    });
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
    let length = |depot: usize, tour: &[usize]| -> f64 {
        let mut at = depot;
        let mut sum = 0.0;
        for &t in tour {
            sum += dist[at][t];
            at = t;
        }
        sum
    };
    balance(&mut tours, &length);
    let mut out = empty;
    for (i, &(k, _)) in robots.iter().enumerate() {
        out.tour_m[k] = length(i, &tours[i]);
        out.rooms[k] = tours[i].iter().map(|&t| nodes[t]).collect();
    }
    out
}

/// Move single rooms out of the longest tour, each to the place in another
/// tour (or elsewhere in its own) that lowers (makespan, total) most, until
/// no move does. `length(i, tour)` is robot `i`'s tour length.
fn balance(tours: &mut [Vec<usize>], length: &dyn Fn(usize, &[usize]) -> f64) {
    let key = |lens: &[f64]| (lens.iter().copied().fold(0.0, f64::max), lens.iter().sum::<f64>());
    let better = |a: (f64, f64), b: (f64, f64)| a.0 < b.0 - 1e-9 || (a.0 <= b.0 + 1e-9 && a.1 < b.1 - 1e-9);
    let mut lens: Vec<f64> = tours.iter().enumerate().map(|(i, t)| length(i, t)).collect();
    // each accepted move lowers the key, so this ends; the cap bounds the work
    for _ in 0..10_000 {
        let now = key(&lens);
        let longest = (0..tours.len()).max_by(|&a, &b| lens[a].total_cmp(&lens[b])).unwrap_or(0);
        let mut best: Option<((f64, f64), usize, usize, usize)> = None;
        for pos in 0..tours[longest].len() {
            let mut rest = tours[longest].clone();
            let room = rest.remove(pos);
            let rest_len = length(longest, &rest);
            for j in 0..tours.len() {
                let base = if j == longest { &rest } else { &tours[j] };
                for at in 0..=base.len() {
                    let mut tour = base.clone();
                    tour.insert(at, room);
                    let mut trial = lens.clone();
                    trial[longest] = rest_len;
                    trial[j] = length(j, &tour);
                    let k = key(&trial);
                    if better(k, best.map_or(now, |b| b.0)) {
                        best = Some((k, pos, j, at));
                    }
                }
            }
        }
        let Some((_, pos, j, at)) = best else { break };
        let room = tours[longest].remove(pos);
        tours[j].insert(at, room);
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
}
