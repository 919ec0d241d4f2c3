//! The observed rooms: the merged map's segmentation, which the status
//! (`open_rooms`), the goals (the room of each target) and the live views
//! show. The planning strategies do not read it, so the run loop has it
//! found on a worker of its own ([`SegmentRequest`] out, [`ObservedRooms`]
//! back as an event) and the cycle never waits for it; without a run loop
//! (tests, lockstep missions) the cycle segments inline.
//!
//! Either way a [`RoomSegmenter`] keeps a copy of the merged map and its
//! segmentation ([`IncrementalSegmentation`]), and each request brings
//! them up to date with the blocks merged since the last one: the whole map
//! is sent once (and again after the map is replaced), not every time.

use p2x_core::rooms::graph::RoomGraph;
use p2x_core::rooms::incremental::IncrementalSegmentation;
use p2x_core::rooms::segment::{SegmentParams, Segmentation};
use p2x_core::{Cell, Grid};

use super::Coordinator;

/// A block of the merged map (row, column, width, height in cells) and its
/// cells, row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockCells {
    /// Row, column, width, height (inside the map).
    pub block: (u32, u32, u32, u32),
    /// Its cells, row-major.
    pub cells: Vec<Cell>,
}

impl BlockCells {
    /// The cells of `block` of `map` (clipped to the map).
    pub fn of(map: &Grid, (row, col, w, h): (u32, u32, u32, u32)) -> Self {
        let (mw, mh) = (map.width(), map.height());
        let (row, col) = (row.min(mh), col.min(mw));
        let (w, h) = (w.min(mw - col), h.min(mh - row));
        let mut cells = Vec::with_capacity((w * h) as usize);
        for r in row..row + h {
            let start = (r * mw + col) as usize;
            cells.extend_from_slice(&map.cells()[start..start + w as usize]);
        }
        Self { block: (row, col, w, h), cells }
    }

    /// Write the cells into `map` (a map of the same size as the one they
    /// were taken from; anything outside it is left out).
    fn write(&self, map: &mut Grid) {
        let (row, col, w, h) = self.block;
        let (mw, mh) = (map.width(), map.height());
        if row + h > mh || col + w > mw || self.cells.len() != (w * h) as usize {
            return;
        }
        let cells = map.cells_mut();
        for (r, line) in (row..row + h).zip(self.cells.chunks_exact(w.max(1) as usize)) {
            let start = (r * mw + col) as usize;
            cells[start..start + w as usize].copy_from_slice(line);
        }
    }
}

/// What a segmenter's copy of the merged map needs to catch up.
#[derive(Debug, Clone, PartialEq)]
pub enum MapUpdate {
    /// The whole map (the first request, or the map was replaced).
    Whole(Grid),
    /// The blocks merged since the last request.
    Blocks(Vec<BlockCells>),
}

/// The map update to segment, and the frontier of the map it brings the
/// segmenter to.
#[derive(Debug, Clone)]
pub struct SegmentRequest {
    /// The whole merged map or the blocks merged since the last request.
    pub update: MapUpdate,
    /// Its frontier cells (which rooms are open).
    pub frontier: Vec<usize>,
}

/// The rooms of a [`SegmentRequest`]'s map.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedRooms {
    /// Room per cell ([`p2x_core::rooms::segment::NO_ROOM`] outside rooms).
    pub room: Vec<u32>,
    /// Rooms with a frontier cell.
    pub open_rooms: u32,
    /// How long the segmentation took (ms), as the caller measured it.
    pub ms: f64,
}

impl ObservedRooms {
    /// The rooms of `seg` (a segmentation of `map`) with frontier cells `frontier`.
    pub fn of(map: &Grid, seg: &Segmentation, frontier: &[usize]) -> Self {
        let graph = RoomGraph::build(map, seg, frontier);
        let open_rooms = graph.graph.node_weights().filter(|r| r.has_frontier).count() as u32;
        Self { room: seg.room.clone(), open_rooms, ms: 0.0 }
    }
}

/// A copy of the merged map and its segmentation, brought up to date by
/// each [`SegmentRequest`] (the segmentation worker's state, or the
/// cycle's when it segments inline).
#[derive(Debug, Default)]
pub struct RoomSegmenter {
    kept: Option<(Grid, IncrementalSegmentation)>,
}

impl RoomSegmenter {
    /// Apply the request's update and return the rooms (`ms` left at 0 for
    /// the caller to fill in). Blocks before any whole map, or of another
    /// map's size, give no rooms: the coordinator refuses them and sends the
    /// whole map next.
    pub fn segment(&mut self, request: SegmentRequest) -> ObservedRooms {
        let (map, seg) = match (request.update, self.kept.as_mut()) {
            (MapUpdate::Whole(map), _) => {
                let seg = IncrementalSegmentation::new(&map, &SegmentParams::default());
                let (map, seg) = self.kept.insert((map, seg));
                (&*map, seg.segmentation())
            }
            (MapUpdate::Blocks(blocks), Some((map, seg))) => {
                for b in &blocks {
                    b.write(map);
                }
                let rects: Vec<_> = blocks.iter().map(|b| b.block).collect();
                (&*map, seg.update_blocks(map, &rects))
            }
            (MapUpdate::Blocks(_), None) => return ObservedRooms { room: Vec::new(), open_rooms: 0, ms: 0.0 },
        };
        ObservedRooms::of(map, seg, &request.frontier)
    }
}

impl Coordinator {
    /// Take the rooms found for an earlier map (a cycle old at most): kept
    /// only if they are of a map of this size (not of one replaced since);
    /// otherwise the next request sends the whole map.
    pub(super) fn take_rooms(&mut self, rooms: ObservedRooms) {
        self.segmenting = false;
        if self.merged.as_ref().is_none_or(|m| m.len() != rooms.room.len()) {
            self.derived.resync_segmenter();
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

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_core::rooms::segment::segment_rooms;

    #[test]
    fn a_block_is_copied_out_clipped_and_written_back_in_place() {
        let map = Grid::from_ascii("#....\n#.?..\n#####", 0.2).unwrap();
        let b = BlockCells::of(&map, (1, 1, 9, 9));
        assert_eq!(b.block, (1, 1, 4, 2), "clipped to the map");
        assert_eq!(b.cells.len(), 8);
        let mut blank = Grid::filled(5, 3, 0.2, Cell::Unknown).unwrap();
        b.write(&mut blank);
        assert_eq!(blank.to_ascii(), "?????\n?.?..\n?####\n");
    }

    #[test]
    fn blocks_bring_the_copy_to_the_rooms_of_the_whole_map() {
        let truth = Grid::from_ascii(
            "#############\n#.....#.....#\n#.....#.....#\n#...........#\n#.....#.....#\n#############",
            0.2,
        )
        .unwrap();
        let mut seen = Grid::filled(truth.width(), truth.height(), 0.2, Cell::Unknown).unwrap();
        let mut s = RoomSegmenter::default();
        let whole = s.segment(SegmentRequest { update: MapUpdate::Whole(seen.clone()), frontier: vec![] });
        assert_eq!(whole.room, segment_rooms(&seen, &SegmentParams::default()).room);
        for block in [(0, 0, 7, 6), (0, 7, 6, 3), (3, 7, 6, 3)] {
            let part = BlockCells::of(&truth, block);
            part.write(&mut seen);
            let got = s.segment(SegmentRequest { update: MapUpdate::Blocks(vec![part]), frontier: vec![] });
            assert_eq!(got.room, segment_rooms(&seen, &SegmentParams::default()).room, "after {block:?}");
        }
        assert_eq!(seen, truth);
        let mut fresh = RoomSegmenter::default();
        let orphan = fresh.segment(SegmentRequest { update: MapUpdate::Blocks(vec![]), frontier: vec![] });
        assert!(orphan.room.is_empty(), "blocks before a whole map give no rooms");
    }
}
