//! The observed rooms: the merged map's segmentation, which the status
//! (`open_rooms`), the goals (the room of each target) and the live views
//! show. The planning strategies do not read it, so the run loop has it
//! found on a worker of its own ([`SegmentRequest`] out, [`ObservedRooms`]
//! back as an event) and the cycle never waits for it; without a run loop
//! (tests, lockstep missions) the cycle segments inline.

use p2x_core::rooms::RoomGraph;
use p2x_core::segment::{segment_rooms, SegmentParams};
use p2x_core::Grid;

use super::Coordinator;

/// A copy of the merged map and its frontier, to segment.
#[derive(Debug, Clone)]
pub struct SegmentRequest {
    /// The merged map.
    pub map: Grid,
    /// Its frontier cells (which rooms are open).
    pub frontier: Vec<usize>,
}

/// The rooms of a [`SegmentRequest`]'s map.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedRooms {
    /// Room per cell ([`p2x_core::segment::NO_ROOM`] outside rooms).
    pub room: Vec<u32>,
    /// Rooms with a frontier cell.
    pub open_rooms: u32,
    /// How long the segmentation took (ms), as the caller measured it.
    pub ms: f64,
}

impl SegmentRequest {
    /// Segment the map and build its room graph (`ms` left at 0 for the
    /// caller to fill in).
    pub fn segment(&self) -> ObservedRooms {
        Self::segment_map(&self.map, &self.frontier)
    }

    /// The rooms of `map` with frontier cells `frontier`, as
    /// [`SegmentRequest::segment`] finds them, without a copy of the map.
    pub fn segment_map(map: &Grid, frontier: &[usize]) -> ObservedRooms {
        let seg = segment_rooms(map, &SegmentParams::default());
        let graph = RoomGraph::build(map, &seg, frontier);
        let open_rooms = graph.graph.node_weights().filter(|r| r.has_frontier).count() as u32;
        ObservedRooms { room: seg.room, open_rooms, ms: 0.0 }
    }
}

impl Coordinator {
    /// Take the rooms found for an earlier map (a cycle old at most): kept
    /// only if they are of a map of this size (not of one replaced since).
    pub(super) fn take_rooms(&mut self, rooms: ObservedRooms) {
        self.segmenting = false;
        if self.merged.as_ref().is_none_or(|m| m.len() != rooms.room.len()) {
            return;
        }
        if self.config.segment_apart {
            // inline, the cycle's stages have it
            self.report.stage_ms.entry("segmentation".into()).or_default().push(rooms.ms);
        }
        self.open_rooms = rooms.open_rooms;
        self.rooms = Some(rooms.room);
        if let Some(v) = self.view.as_mut() {
            v.rooms_version += 1;
        }
    }
}
