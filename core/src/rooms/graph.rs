//! The room graph (paper Section II-B) and the room visiting order.
//!
//! A node per room with its centre, area, whether it holds a frontier and
//! whether it is closed (no unknown cell touches it); an edge between rooms
//! that share a door, weighted by the Euclidean distance of their centres
//! (m). Disconnected parts are joined at their nearest centres. The visiting
//! order is the open TSP from the robot's room over the rooms with frontiers,
//! with shortest room-graph paths as costs.

use petgraph::algo::dijkstra;
use petgraph::graph::{NodeIndex, UnGraph};
use petgraph::visit::EdgeRef;

use crate::grid::{Cell, CellPos, Grid, NEIGHBOURS_8};
use crate::rooms::segment::{Segmentation, NO_ROOM};
use crate::tsp::{solve_open_path, CostMatrix, SolverOptions};

/// One room of the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomNode {
    /// Room id (as in [`Segmentation::room`]).
    pub id: u32,
    /// Centroid of the room's cells (row, col), in cells.
    pub centre: (f64, f64),
    /// Floor area (m²).
    pub area_m2: f64,
    /// Number of cells.
    pub cells: usize,
    /// Some frontier cell lies in this room.
    pub has_frontier: bool,
    /// No unknown cell is 8-adjacent to the room.
    pub closed: bool,
}

/// Rooms and their connections.
#[derive(Debug, Clone)]
pub struct RoomGraph {
    /// Nodes are indexed by room id; edge weights are centre distances (m).
    pub graph: UnGraph<RoomNode, f64>,
    /// Edges added to join disconnected parts (not doors).
    pub joined: Vec<(u32, u32)>,
}

impl RoomGraph {
    /// Build the graph of a segmentation; `frontier` lists frontier cells
    /// (linear indices) of the same map.
    pub fn build(map: &Grid, seg: &Segmentation, frontier: &[usize]) -> Self {
        let res = map.resolution_m();
        let n = seg.rooms;
        let mut sum = vec![(0.0f64, 0.0f64, 0usize); n];
        let mut closed = vec![true; n];
        // only the rows that may hold a room
        let w = map.width() as usize;
        let (start, end) = (seg.rows.start * w, (seg.rows.end * w).min(seg.room.len()));
        for (i, &l) in seg.room.iter().enumerate().take(end).skip(start) {
            if l == NO_ROOM {
                continue;
            }
            let p = map.pos(i);
            let s = &mut sum[l as usize];
            s.0 += p.row as f64;
            s.1 += p.col as f64;
            s.2 += 1;
            if closed[l as usize] {
                let open = NEIGHBOURS_8
                    .iter()
                    .any(|&(dr, dc)| map.get_signed(p.row as i64 + dr, p.col as i64 + dc) == Cell::Unknown);
                if open {
                    closed[l as usize] = false;
                }
            }
        }
        let mut has_frontier = vec![false; n];
        for &i in frontier {
            if let Some(&l) = seg.room.get(i) {
                if l != NO_ROOM {
                    has_frontier[l as usize] = true;
                }
            }
        }
        let mut graph = UnGraph::with_capacity(n, n * 2);
        for (id, s) in sum.iter().enumerate() {
            let c = s.2.max(1) as f64;
            graph.add_node(RoomNode {
                id: id as u32,
                centre: (s.0 / c, s.1 / c),
                area_m2: s.2 as f64 * res * res,
                cells: s.2,
                has_frontier: has_frontier[id],
                closed: closed[id],
            });
        }
        let dist = |g: &UnGraph<RoomNode, f64>, a: usize, b: usize| {
            let (p, q) = (g[NodeIndex::new(a)].centre, g[NodeIndex::new(b)].centre);
            ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt() * res
        };
        let mut pairs: Vec<(u32, u32)> = seg.door_cells.iter().map(|&(_, a, b)| (a, b)).collect();
        pairs.sort_unstable();
        pairs.dedup();
        for (a, b) in pairs {
            let w = dist(&graph, a as usize, b as usize);
            graph.add_edge(NodeIndex::new(a as usize), NodeIndex::new(b as usize), w);
        }
        // join disconnected parts at their nearest centres
        let mut joined = Vec::new();
        loop {
            let comp = components(&graph);
            let parts = comp.iter().copied().max().map_or(0, |m| m + 1);
            if parts <= 1 {
                break;
            }
            let mut best: Option<(f64, usize, usize)> = None;
            for a in 0..n {
                for b in a + 1..n {
                    if comp[a] != comp[b] {
                        let d = dist(&graph, a, b);
                        if best.is_none_or(|(bd, _, _)| d < bd) {
                            best = Some((d, a, b));
                        }
                    }
                }
            }
            let Some((d, a, b)) = best else { break };
            graph.add_edge(NodeIndex::new(a), NodeIndex::new(b), d);
            joined.push((a as u32, b as u32));
        }
        Self { graph, joined }
    }

    /// Number of rooms.
    pub fn rooms(&self) -> usize {
        self.graph.node_count()
    }

    /// Room-graph edges as (a, b, weight m).
    pub fn edges(&self) -> Vec<(u32, u32, f64)> {
        self.graph
            .edge_references()
            .map(|e| (e.source().index() as u32, e.target().index() as u32, *e.weight()))
            .collect()
    }

    /// The visiting order of the rooms with frontiers: the open TSP from
    /// `start_room` with shortest room-graph paths as costs. Returns the
    /// rooms in order (the start room first when it has frontiers itself).
    pub fn visit_order(&self, start_room: u32, solver: &SolverOptions) -> Vec<u32> {
        let targets: Vec<u32> =
            (0..self.rooms() as u32).filter(|&r| self.graph[NodeIndex::new(r as usize)].has_frontier).collect();
        if targets.is_empty() {
            return vec![];
        }
        // node 0 = the robot's room, nodes 1.. = rooms with frontiers
        let nodes: Vec<u32> = std::iter::once(start_room).chain(targets.iter().copied()).collect();
        let dists: Vec<Vec<f64>> = nodes
            .iter()
            .map(|&from| {
                let d = dijkstra(&self.graph, NodeIndex::new(from as usize), None, |e| *e.weight());
                nodes.iter().map(|&to| d.get(&NodeIndex::new(to as usize)).copied().unwrap_or(1e9)).collect()
            })
            .collect();
        let costs = CostMatrix::from_fn(nodes.len(), |a, b| dists[a][b]);
        let order = solve_open_path(&costs, 0, solver).order;
        order.into_iter().skip(1).map(|k| nodes[k]).collect()
    }
}

/// Connected-component label of every node.
fn components(g: &UnGraph<RoomNode, f64>) -> Vec<usize> {
    let n = g.node_count();
    let mut comp = vec![usize::MAX; n];
    let mut next = 0;
    for s in 0..n {
        if comp[s] != usize::MAX {
            continue;
        }
        let mut stack = vec![s];
        comp[s] = next;
        while let Some(v) = stack.pop() {
            for u in g.neighbors(NodeIndex::new(v)) {
                if comp[u.index()] == usize::MAX {
                    comp[u.index()] = next;
                    stack.push(u.index());
                }
            }
        }
        next += 1;
    }
    comp
}

/// The room of a cell, `None` outside every room.
pub fn room_of(seg: &Segmentation, map: &Grid, pos: CellPos) -> Option<u32> {
    seg.room.get(map.index(pos)).copied().filter(|&l| l != NO_ROOM)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontier::frontier_cells;
    use crate::rooms::segment::{segment_rooms, SegmentParams};

    /// Three rooms in a row, doors between 0–1 and 1–2; optionally the right
    /// half of the right room unknown.
    fn map(unknown_right: bool) -> Grid {
        crate::rooms::segment::tests::three_room_floor(|_, row| {
            if unknown_right {
                row[50..60].fill('?');
            }
        })
    }

    #[test]
    fn graph_of_three_rooms() {
        let g = map(false);
        let seg = segment_rooms(&g, &SegmentParams::default());
        let rg = RoomGraph::build(&g, &seg, &frontier_cells(&g));
        assert_eq!(rg.rooms(), 3);
        let mut edges: Vec<(u32, u32)> = rg.edges().iter().map(|&(a, b, _)| (a.min(b), a.max(b))).collect();
        edges.sort_unstable();
        let at = |r: u32, c: u32| room_of(&seg, &g, CellPos::new(r, c)).unwrap();
        let (left, mid, right) = (at(3, 5), at(3, 30), at(3, 50));
        let mut want = vec![(left.min(mid), left.max(mid)), (mid.min(right), mid.max(right))];
        want.sort_unstable();
        assert_eq!(edges, want);
        for (_, _, w) in rg.edges() {
            assert!((w - 4.0).abs() < 0.2, "centres are 20 cells = 4 m apart, got {w}");
        }
        assert!(rg.graph.node_weights().all(|n| n.closed && !n.has_frontier));
        assert!(rg.joined.is_empty());
    }

    #[test]
    fn order_starts_at_the_robots_room() {
        let g = map(true);
        let seg = segment_rooms(&g, &SegmentParams::default());
        let rg = RoomGraph::build(&g, &seg, &frontier_cells(&g));
        let at = |r: u32, c: u32| room_of(&seg, &g, CellPos::new(r, c)).unwrap();
        let (left, right) = (at(3, 5), at(3, 45));
        let n = &rg.graph[NodeIndex::new(right as usize)];
        assert!(n.has_frontier && !n.closed);
        // the outer column of the grid is unknown too? no: walls; only the right room is open
        assert_eq!(rg.visit_order(left, &SolverOptions::default()), vec![right]);
        assert_eq!(rg.visit_order(right, &SolverOptions::default())[0], right, "its own room comes first");
    }
}
