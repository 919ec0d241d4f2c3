//! The rooms of one map, segmented once and shared by every decision of a
//! planning pass.

use super::graph::RoomGraph;
use super::segment::{segment_rooms, SegmentParams, Segmentation};
use crate::grid::Grid;

/// Rooms of one map (the segmentation and the room graph), built once and
/// shared by every decision of a pass that plans on that map.
#[derive(Debug, Clone)]
pub struct SharedRooms {
    /// Room per cell.
    pub seg: Segmentation,
    /// The room graph, rooms with a cell of `frontier` marked.
    pub graph: RoomGraph,
}

impl SharedRooms {
    /// Segment `map` with `params` and build its room graph, the rooms
    /// holding a cell of `frontier` (linear indices) marked as open.
    pub fn build(map: &Grid, params: &SegmentParams, frontier: &[usize]) -> Self {
        let seg = segment_rooms(map, params);
        let graph = RoomGraph::build(map, &seg, frontier);
        Self { seg, graph }
    }
}
