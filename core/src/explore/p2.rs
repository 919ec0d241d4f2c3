//! The P² Explore frontier cost on a map (paper Eq. 4): rooms are ordered by
//! the open TSP over the room graph from the robot's room, and each frontier
//! `f` in room `j` costs `C(f) = exp(λ·u_j)·C_N(f, p)`, `u_j` the room's place
//! in that order (1-based) and `C_N` the path length (m). Frontiers outside
//! every room take `u = N` (the number of rooms with frontiers). When the
//! robot stands in no room the choice falls back to the nearest frontier.
//!
//! [`P2Observed`] runs it on the robot's observed map: the paper's ablation
//! "w/o FPUNet". The full method runs the same pipeline on a predicted map.

use crate::explore::Nearest;
use crate::grid::Grid;
use crate::plan::{Candidates, Strategy};
use crate::rooms::graph::{room_of, RoomGraph};
use crate::rooms::segment::{SegmentParams, NO_ROOM};
use crate::rooms::shared::SharedRooms;
use crate::tsp::SolverOptions;

/// Room guidance settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomGuidance {
    /// Weight λ of the room order in the frontier cost (paper: 0.08).
    pub lambda: f64,
    /// Segmentation of the map into rooms.
    pub segment: SegmentParams,
    /// Room-order solver.
    pub solver: SolverOptions,
}

impl Default for RoomGuidance {
    fn default() -> Self {
        Self { lambda: 0.08, segment: SegmentParams::default(), solver: SolverOptions::default() }
    }
}

/// What room guidance computed for one decision.
#[derive(Debug, Clone)]
pub struct Guided {
    /// Cost `C(f)` per candidate cluster, or `None` when the robot stands in
    /// no room (fall back to nearest).
    pub costs: Option<Vec<f64>>,
    /// Rooms with frontiers in visiting order.
    pub order: Vec<u32>,
    /// The room graph the order came from.
    pub graph: RoomGraph,
}

impl RoomGuidance {
    /// Frontier costs of the candidates `c`, with rooms taken from `map`
    /// (the observed map, or a predicted map of the same size and frame).
    pub fn costs(&self, c: &Candidates<'_>, map: &Grid) -> Guided {
        let rooms = self.rooms(c, map);
        let (costs, order) = self.costs_in(c, map, &rooms);
        Guided { costs, order, graph: rooms.graph }
    }

    /// Frontier costs of the candidates `c` with the rooms of `map` already
    /// built (`rooms`), and the rooms with frontiers in visiting order.
    pub fn costs_in(&self, c: &Candidates<'_>, map: &Grid, rooms: &SharedRooms) -> (Option<Vec<f64>>, Vec<u32>) {
        let (seg, graph) = (&rooms.seg, &rooms.graph);
        let Some(start) = room_of(seg, map, c.robot) else {
            return (None, vec![]);
        };
        let order = graph.visit_order(start, &self.solver);
        let n = order.len();
        let mut place = vec![n as f64; seg.rooms];
        for (k, &room) in order.iter().enumerate() {
            place[room as usize] = (k + 1) as f64;
        }
        let costs = c
            .clusters
            .iter()
            .enumerate()
            .map(|(k, cl)| {
                let room = seg.room[map.index(cl.representative)];
                let u = if room == NO_ROOM { n as f64 } else { place[room as usize] };
                (self.lambda * u).exp() * c.robot_cost_m(k)
            })
            .collect();
        (Some(costs), order)
    }

    /// The candidate with the lowest cost `C(f)` with rooms taken from `map`,
    /// the nearest frontier when the robot stands in no room.
    pub fn choose(&self, c: &Candidates<'_>, map: &Grid) -> Option<usize> {
        self.choose_in(c, map, &self.rooms(c, map))
    }

    /// The rooms of `map`, those holding a candidate's frontier open.
    fn rooms(&self, c: &Candidates<'_>, map: &Grid) -> SharedRooms {
        let frontier: Vec<usize> = c.clusters.iter().flat_map(|k| k.cells.iter().copied()).collect();
        SharedRooms::build(map, &self.segment, &frontier)
    }

    /// [`RoomGuidance::choose`] with the rooms of `map` already built.
    pub fn choose_in(&self, c: &Candidates<'_>, map: &Grid, rooms: &SharedRooms) -> Option<usize> {
        match self.costs_in(c, map, rooms).0 {
            Some(costs) => (0..costs.len()).min_by(|&a, &b| costs[a].total_cmp(&costs[b]).then(a.cmp(&b))),
            None => Nearest.choose(c),
        }
    }
}

/// Strategy `p2-observed`: room guidance on the robot's observed map.
#[derive(Debug, Clone, Default)]
pub struct P2Observed {
    /// Settings.
    pub guidance: RoomGuidance,
}

impl Strategy for P2Observed {
    fn name(&self) -> &'static str {
        "p2-observed"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        if c.clusters.is_empty() {
            return None;
        }
        self.guidance.choose(c, c.map)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::CellPos;
    use crate::plan::FrontierParams;

    /// Robot in the left room; a small frontier pocket right next to it in the
    /// middle room's far corner and a big unknown room on the right.
    #[test]
    fn frontiers_in_earlier_rooms_cost_less() {
        let g = crate::rooms::segment::tests::three_room_floor(|r, row| {
            if r < 2 {
                row[2..5].fill('?'); // a pocket in the robot's own room
            }
            if r >= 10 {
                row[50..60].fill('?'); // the right room is half unknown
            }
        });
        let robot = CellPos::new(15, 18);
        let c = Candidates::prepare(&g, robot, &[], &FrontierParams::default(), 0);
        let guided = RoomGuidance::default().costs(&c, &g);
        assert_eq!(guided.order.len(), 2);
        let k = P2Observed::default().choose(&c).unwrap();
        assert!(c.clusters[k].representative.col < 20, "finish the robot's own room first: {:?}", c.clusters[k]);
        // λ = 0 is the nearest frontier
        let mut flat = P2Observed { guidance: RoomGuidance { lambda: 0.0, ..Default::default() } };
        assert_eq!(flat.choose(&c), Nearest.choose(&c));
    }
}
