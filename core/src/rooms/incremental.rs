//! Room segmentation kept from map to map and brought up to date from the
//! blocks that changed, equal to [`segment_rooms`](crate::rooms::segment::segment_rooms) of the new map.
//!
//! [`segment_rooms`](crate::rooms::segment::segment_rooms) scans every row of the map for free cells and fills a
//! map-sized label array; on a large map that is mostly unknown (the 1 km²
//! campus: 25 M cells around a few thousand m² seen) those two passes are
//! most of its time. [`IncrementalSegmentation`] keeps each row's free
//! span and the label array: a change rescans only the rows its blocks
//! cover, and the labels are rewritten only inside the last and the new
//! segmentation box. When the box's cells are the same as last time the
//! segmentation is kept as it is; otherwise the box is segmented again (the
//! watershed is not local: a change can move a room boundary far away).

use crate::grid::{Cell, Grid};
use crate::rooms::segment::{free_span, SegmentBox, SegmentParams, Segmentation, NO_ROOM};

/// A map's segmentation, kept up to date from the blocks that change.
#[derive(Debug, Clone)]
pub struct IncrementalSegmentation {
    params: SegmentParams,
    /// Width, height and resolution of the map segmented.
    shape: (u32, u32, f64),
    /// Per row: the first and last free column, `(usize::MAX, 0)` without.
    free_cols: Vec<(usize, usize)>,
    /// The last box and its framed cells.
    last: Option<(SegmentBox, Vec<Cell>)>,
    seg: Segmentation,
    /// Updates that segmented the box again.
    pub segmented: u64,
    /// Updates whose box was unchanged (the segmentation kept).
    pub kept: u64,
}

impl IncrementalSegmentation {
    /// The segmentation of `grid` with `params`.
    pub fn new(grid: &Grid, params: &SegmentParams) -> Self {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let mut out = Self {
            params: *params,
            shape: (grid.width(), grid.height(), grid.resolution_m()),
            free_cols: grid.cells().chunks_exact(w.max(1)).map(free_span).collect(),
            last: None,
            seg: Segmentation { room: vec![NO_ROOM; w * h], rooms: 0, door_cells: vec![], rows: 0..0 },
            segmented: 0,
            kept: 0,
        };
        out.resegment(grid);
        out
    }

    /// The current segmentation.
    pub fn segmentation(&self) -> &Segmentation {
        &self.seg
    }

    /// Bring the segmentation up to date with `grid`, which differs from the
    /// last map only inside `blocks` (row, column, width, height in cells).
    /// A map of another size or resolution is segmented from scratch.
    pub fn update_blocks(&mut self, grid: &Grid, blocks: &[(u32, u32, u32, u32)]) -> &Segmentation {
        if self.shape != (grid.width(), grid.height(), grid.resolution_m()) {
            *self = Self::new(grid, &self.params);
            return &self.seg;
        }
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let mut rows: Vec<usize> =
            blocks.iter().flat_map(|&(r, _, _, bh)| r as usize..(r as usize + bh as usize).min(h)).collect();
        rows.sort_unstable();
        rows.dedup();
        for r in rows {
            self.free_cols[r] = free_span(&grid.cells()[r * w..(r + 1) * w]);
        }
        self.resegment(grid);
        &self.seg
    }

    /// Segment `grid`'s box again unless its cells are the last box's.
    fn resegment(&mut self, grid: &Grid) {
        let w = grid.width() as usize;
        let frame = SegmentBox::around(&self.free_cols, grid, &self.params);
        let framed = frame.map(|b| b.framed_cells(grid));
        if let (Some(b), Some(cells), Some((last_b, last_cells))) = (frame, &framed, &self.last) {
            if b == *last_b && cells == last_cells {
                self.kept += 1;
                return;
            }
        }
        self.segmented += 1;
        if let Some((last_b, _)) = self.last.take() {
            last_b.clear_rooms(&mut self.seg.room, w);
        }
        let (Some(b), Some(cells)) = (frame, framed) else {
            self.seg.rooms = 0;
            self.seg.door_cells.clear();
            self.seg.rows = 0..0;
            return;
        };
        let part = b.segment(&cells, grid.resolution_m(), &self.params);
        b.write_rooms(&part, &mut self.seg.room, w);
        self.seg.rooms = part.rooms;
        self.seg.door_cells = b.door_cells(&part, w);
        self.seg.rows = b.rows();
        self.last = Some((b, cells));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rooms::segment::segment_rooms;
    use crate::rooms::segment::tests::three_room_floor;
    use crate::CellPos;
    use proptest::prelude::*;

    /// The three-room floor inside a wider map of unknown margins, so the
    /// box lies well inside it.
    fn floor_in_margins() -> Grid {
        let floor = three_room_floor(|_, _| {});
        let (w, h) = (floor.width(), floor.height());
        let mut g = Grid::filled(w + 40, h + 30, 0.2, Cell::Unknown).unwrap();
        for i in 0..floor.len() {
            let p = floor.pos(i);
            g.set(CellPos::new(p.row + 10, p.col + 20), floor.cells()[i]);
        }
        g
    }

    #[test]
    fn an_unchanged_box_keeps_its_segmentation_and_a_change_resegments() {
        let mut g = floor_in_margins();
        let mut inc = IncrementalSegmentation::new(&g, &SegmentParams::default());
        assert_eq!(inc.segmentation().rooms, 3);
        // a change far outside the box (one unknown cell made occupied)
        g.set(CellPos::new(0, 0), Cell::Occupied);
        inc.update_blocks(&g, &[(0, 0, 1, 1)]);
        assert_eq!((inc.segmented, inc.kept), (1, 1));
        assert_eq!(inc.segmentation(), &fresh(&g));
        // a wall closing the first door: the box's cells changed
        for r in 19..24 {
            g.set(CellPos::new(r, 40), Cell::Occupied);
        }
        inc.update_blocks(&g, &[(19, 40, 1, 5)]);
        assert_eq!(inc.segmented, 2);
        assert_eq!(inc.segmentation(), &fresh(&g));
        // every free cell unknown: no rooms, no labels left behind
        let blank = Grid::filled(g.width(), g.height(), 0.2, Cell::Unknown).unwrap();
        let seg = inc.update_blocks(&blank, &[(0, 0, g.width(), g.height())]);
        assert_eq!((seg.rooms, seg.rows.clone()), (0, 0..0));
        assert!(seg.room.iter().all(|&l| l == NO_ROOM));
        assert_eq!(inc.segmentation(), &fresh(&blank));
        // a map of another size starts again
        let small = three_room_floor(|_, _| {});
        assert_eq!(inc.update_blocks(&small, &[]).rooms, 3);
        assert_eq!(inc.segmentation(), &fresh(&small));
    }

    /// A random edit: a rectangle (row, col, height, width) set to one
    /// cell kind, or to a pattern of kinds.
    fn edit_strategy() -> impl Strategy<Value = (u32, u32, u32, u32, u8)> {
        (0u32..40, 0u32..100, 1u32..16, 1u32..24, 0u8..5)
    }

    fn apply(g: &mut Grid, (r0, c0, bh, bw, kind): (u32, u32, u32, u32, u8)) -> (u32, u32, u32, u32) {
        let (bh, bw) = (bh.min(g.height() - r0), bw.min(g.width() - c0));
        for r in r0..r0 + bh {
            for c in c0..c0 + bw {
                let cell = match kind {
                    0 => Cell::Unknown,
                    1 | 2 => Cell::Free,
                    3 => Cell::Occupied,
                    // a pattern: walls every fourth column, free between
                    _ if c % 4 == 0 => Cell::Occupied,
                    _ => Cell::Free,
                };
                g.set(CellPos::new(r, c), cell);
            }
        }
        (r0, c0, bw, bh)
    }

    /// The full recomputation the kept segmentation must equal.
    fn fresh(grid: &Grid) -> Segmentation {
        segment_rooms(grid, &SegmentParams::default())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// On random edit sequences (rooms revealed, walls drawn, free
        /// space hidden again, the box growing and shrinking) the kept
        /// segmentation equals a fresh one after every edit.
        #[test]
        fn incremental_segmentation_equals_a_full_recomputation(
            edits in proptest::collection::vec(edit_strategy(), 1..14),
            start_blank in any::<bool>(),
        ) {
            let mut g = floor_in_margins();
            if start_blank {
                g = Grid::filled(g.width(), g.height(), 0.2, Cell::Unknown).unwrap();
            }
            let mut inc = IncrementalSegmentation::new(&g, &SegmentParams::default());
            prop_assert_eq!(inc.segmentation(), &fresh(&g));
            for edit in edits {
                let block = apply(&mut g, edit);
                inc.update_blocks(&g, &[block]);
                prop_assert_eq!(inc.segmentation(), &fresh(&g));
            }
        }
    }
}
