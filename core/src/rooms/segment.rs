//! Room segmentation from the Euclidean distance transform of the
//! non-occupied space (paper Section II-B, after Best et al. 2024):
//!
//! 1. Obstacle components smaller than `max_clutter_m2` and not thin lines
//!    are ignored (furniture must not split a room; a drawn wall stays).
//! 2. The distance of every cell to the nearest remaining obstacle or unknown
//!    cell is computed, exactly up to just above the seed threshold (a capped
//!    column sweep and a windowed row minimum; beyond it only "far" matters).
//! 3. Room seeds are the connected regions of free cells farther than
//!    `door_half_width_m` from any obstacle: the distance field's high ground,
//!    cut apart wherever free space narrows below a door's width (its saddles).
//! 4. Seeds grow back over all free cells, highest distance first (a
//!    watershed), so every free cell gets the room of the seed it drains to.
//! 5. Rooms under `min_room_m2` merge into the neighbour they share most
//!    boundary with; free cells where two rooms meet are door cells. An
//!    isolated free speck under `min_room_m2` (no neighbouring room) is no room.
//!
//! Unknown cells belong to no room, so partially observed maps work.

use std::collections::BTreeMap;

pub use crate::grid::raster::components4;
use crate::grid::raster::{capped_squared_distances, runs4, SquaredDistance};
use crate::grid::{Cell, Grid};

/// Segmentation parameters, in metres so they hold at any resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentParams {
    /// Free space narrower than twice this is a door, not a room.
    pub door_half_width_m: f64,
    /// Obstacle blobs smaller than this (m²) are clutter, ignored…
    pub max_clutter_m2: f64,
    /// …unless they are thin lines (mean width = area / longest side below
    /// this, m, and never below 1.5 cells): drawn walls between doors are
    /// thin, furniture is not.
    pub min_clutter_width_m: f64,
    /// Rooms smaller than this (m²) merge into a neighbour.
    pub min_room_m2: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self { door_half_width_m: 0.7, max_clutter_m2: 4.0, min_clutter_width_m: 0.15, min_room_m2: 3.0 }
    }
}

/// Label of a cell in no room.
pub const NO_ROOM: u32 = crate::grid::raster::NO_LABEL;

/// The result: a room id per cell and door cells between rooms.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// Room id per cell (`0..rooms`), [`NO_ROOM`] for non-free cells and
    /// isolated specks smaller than a room.
    pub room: Vec<u32>,
    /// Number of rooms.
    pub rooms: usize,
    /// Cells where two different rooms touch (the room side of each
    /// boundary), with the pair `(a, b)`, `a < b`.
    pub door_cells: Vec<(usize, u32, u32)>,
    /// The rows that may hold a room: every cell of every other row is
    /// [`NO_ROOM`] (on a large map mostly unknown, readers skip them).
    pub rows: std::ops::Range<usize>,
}

/// Each squared distance looked up in `key_of`.
fn levels<T: SquaredDistance>(d2: Vec<T>, key_of: &[u16]) -> Vec<u16> {
    d2.into_iter().map(|d| key_of[Into::<u64>::into(d) as usize]).collect()
}

/// Segment the free space of `grid` into rooms.
///
/// Works on the bounding box of the free cells plus a margin of
/// `max(2·door_half_width, 1 m)` (maps often have wide margins of outside),
/// framed by one unknown cell so no neighbour lookup leaves the box.
pub fn segment_rooms(grid: &Grid, params: &SegmentParams) -> Segmentation {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let free_cols: Vec<(usize, usize)> = grid.cells().chunks_exact(w.max(1)).map(free_span).collect();
    let Some(frame) = SegmentBox::around(&free_cols, grid, params) else {
        return Segmentation { room: vec![NO_ROOM; w * h], rooms: 0, door_cells: vec![], rows: 0..0 };
    };
    let part = frame.segment(&frame.framed_cells(grid), grid.resolution_m(), params);
    let mut room = vec![NO_ROOM; w * h];
    frame.write_rooms(&part, &mut room, w);
    Segmentation { room, rooms: part.rooms, door_cells: frame.door_cells(&part, w), rows: frame.rows() }
}

/// The first and last free column of a row, `(usize::MAX, 0)` without one.
/// Chunks are tested whole (a fold without an early exit vectorises), so
/// a row of unknown cells costs a fraction of a cell-by-cell search.
pub(crate) fn free_span(row: &[Cell]) -> (usize, usize) {
    const CHUNK: usize = 64;
    let has_free = |chunk: &[Cell]| chunk.iter().fold(false, |any, &c| any | (c == Cell::Free));
    let Some(first_chunk) = row.chunks(CHUNK).position(has_free) else {
        return (usize::MAX, 0);
    };
    let last_chunk = row.chunks(CHUNK).rposition(has_free).unwrap_or(first_chunk);
    let first = row[first_chunk * CHUNK..].iter().position(|&c| c == Cell::Free).unwrap_or(0);
    let last_start = last_chunk * CHUNK;
    let last = row[last_start..(last_start + CHUNK).min(row.len())].iter().rposition(|&c| c == Cell::Free).unwrap_or(0);
    (first_chunk * CHUNK + first, last_start + last)
}

/// The part of a map a segmentation works on: the free cells' bounding box
/// grown by the margin and clipped to the map (rows `r0..r1`, columns
/// `c0..c1`), segmented framed by one unknown cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct SegmentBox {
    r0: usize,
    r1: usize,
    c0: usize,
    c1: usize,
}

impl SegmentBox {
    /// The box of a map whose rows have the free spans `free_cols` (as
    /// [`free_span`] gives them), `None` without a free cell.
    pub(crate) fn around(free_cols: &[(usize, usize)], grid: &Grid, params: &SegmentParams) -> Option<Self> {
        let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
        for (r, &(first, last)) in free_cols.iter().enumerate() {
            if first != usize::MAX {
                (r0, r1) = (r0.min(r), r);
                (c0, c1) = (c0.min(first), c1.max(last));
            }
        }
        if r0 == usize::MAX {
            return None;
        }
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let margin = ((2.0 * params.door_half_width_m).max(1.0) / grid.resolution_m()).ceil() as usize + 2;
        Some(Self {
            r0: r0.saturating_sub(margin),
            r1: (r1 + margin + 1).min(h),
            c0: c0.saturating_sub(margin),
            c1: (c1 + margin + 1).min(w),
        })
    }

    /// The rows of the map the box covers.
    pub(crate) fn rows(&self) -> std::ops::Range<usize> {
        self.r0..self.r1
    }

    /// Width and height of the framed box.
    fn framed_size(&self) -> (usize, usize) {
        (self.c1 - self.c0 + 2, self.r1 - self.r0 + 2)
    }

    /// The box's cells of `grid`, framed by one unknown cell.
    pub(crate) fn framed_cells(&self, grid: &Grid) -> Vec<Cell> {
        let (w, cw) = (grid.width() as usize, self.c1 - self.c0);
        let (sw, sh) = self.framed_size();
        let mut sub = vec![Cell::Unknown; sw * sh];
        for r in 0..self.r1 - self.r0 {
            sub[(r + 1) * sw + 1..][..cw].copy_from_slice(&grid.cells()[(self.r0 + r) * w + self.c0..][..cw]);
        }
        sub
    }

    /// Segment the framed cells (from [`Self::framed_cells`]).
    pub(crate) fn segment(&self, framed: &[Cell], res: f64, params: &SegmentParams) -> Segmentation {
        let (sw, sh) = self.framed_size();
        segment_framed(sw, sh, framed, res, params)
    }

    /// Copy the box's room labels from `part` into a map-sized `room`
    /// array of rows of `w` cells.
    pub(crate) fn write_rooms(&self, part: &Segmentation, room: &mut [u32], w: usize) {
        let (cw, sw) = (self.c1 - self.c0, self.framed_size().0);
        for r in 0..self.r1 - self.r0 {
            room[(self.r0 + r) * w + self.c0..][..cw].copy_from_slice(&part.room[(r + 1) * sw + 1..][..cw]);
        }
    }

    /// Set every cell of the box in a map-sized `room` array to [`NO_ROOM`].
    pub(crate) fn clear_rooms(&self, room: &mut [u32], w: usize) {
        for r in self.r0..self.r1 {
            room[r * w + self.c0..r * w + self.c1].fill(NO_ROOM);
        }
    }

    /// `part`'s door cells as indices of a map of rows of `w` cells.
    pub(crate) fn door_cells(&self, part: &Segmentation, w: usize) -> Vec<(usize, u32, u32)> {
        let sw = self.framed_size().0;
        part.door_cells.iter().map(|&(i, a, b)| ((self.r0 + i / sw - 1) * w + self.c0 + i % sw - 1, a, b)).collect()
    }
}

/// Segmentation of a `w`×`h` grid whose border cells are not free, so the
/// four neighbours of a free cell are always inside.
fn segment_framed(w: usize, h: usize, cells: &[Cell], res: f64, params: &SegmentParams) -> Segmentation {
    let n = w * h;
    let cell_m2 = res * res;
    let neighbours = |i: usize| [i - w, i + w, i - 1, i + 1];
    // 1. obstacles without small clutter blobs
    let (obs_runs, blobs) = runs4(w, h, |i| cells[i] == Cell::Occupied);
    let max_clutter_cells = (params.max_clutter_m2 / cell_m2).ceil() as usize;
    // size and bounding box (cells) of each blob: thin lines are walls, not clutter
    let mut size = vec![0usize; blobs];
    let mut bbox = vec![(usize::MAX, 0usize, usize::MAX, 0usize); blobs];
    for &(s, e, l) in &obs_runs {
        size[l as usize] += e - s;
        let b = &mut bbox[l as usize];
        let (r, c) = (s / w, s % w);
        *b = (b.0.min(r), b.1.max(r), b.2.min(c), b.3.max(c + e - s - 1));
    }
    // a line one cell thick is always thin, whatever the resolution
    let min_width_cells = (params.min_clutter_width_m / res).max(1.5);
    let is_clutter: Vec<bool> = size
        .iter()
        .zip(&bbox)
        .map(|(&size, b)| {
            let extent = (b.1 - b.0 + 1).max(b.3 - b.2 + 1) as f64;
            size <= max_clutter_cells && size as f64 / extent >= min_width_cells
        })
        .collect();
    // unknown space bounds rooms like a wall: on a partial map a door whose
    // far wall is unseen is still a narrowing
    let mut obstacle: Vec<bool> = cells.iter().map(|&c| c == Cell::Unknown).collect();
    for &(s, e, l) in &obs_runs {
        if !is_clutter[l as usize] {
            obstacle[s..e].fill(true);
        }
    }
    // 2. clearance to the nearest non-clutter obstacle, exact up to just
    // above the seed threshold: every cell above it is a seed, so higher
    // clearances never order the growth
    let seed_cells = params.door_half_width_m / res;
    let cap_cells = seed_cells.ceil() as usize + 2;
    // per squared distance: the growth order key in 1/16 cells, or SEED
    let top = (seed_cells * 16.0) as u16 + 1;
    let seed_key = top + 1;
    let key_of: Vec<u16> = (0..=2 * cap_cells * cap_cells)
        .map(|d| {
            let clearance_cells = (d as f64).sqrt();
            if clearance_cells * res > params.door_half_width_m {
                seed_key
            } else {
                ((clearance_cells * 16.0) as u16).min(top)
            }
        })
        .collect();
    let level = if 2 * cap_cells * cap_cells <= u16::MAX as usize {
        levels(capped_squared_distances(w, h, &obstacle, cap_cells as u16), &key_of)
    } else {
        levels(capped_squared_distances(w, h, &obstacle, cap_cells as u32), &key_of)
    };
    // 3. seeds
    let (mut room, _) = components4(w, h, |i| cells[i] == Cell::Free && level[i] == seed_key);
    // 4. watershed growth over free cells, highest clearance first: a bucket
    // queue, first in first out within a bucket (growth stays breadth-first)
    // A cell's key is its own, so of all pushes of a cell the first is popped
    // first: labelling it when first pushed is the same and pushes it once.
    // buckets[k] is read from heads[k] on: first in first out
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); top as usize + 1];
    let mut heads = vec![0usize; top as usize + 1];
    let mut bucket = 0usize; // the highest bucket that may hold cells
    let grow = |room: &mut [u32], buckets: &mut [Vec<u32>], bucket: &mut usize, i: usize| {
        for j in neighbours(i) {
            if cells[j] == Cell::Free && room[j] == NO_ROOM {
                room[j] = room[i];
                let k = level[j] as usize;
                buckets[k].push(j as u32);
                *bucket = (*bucket).max(k);
            }
        }
    };
    for i in 0..n {
        // only seed cells are labelled yet
        if room[i] != NO_ROOM && level[i] == seed_key {
            grow(&mut room, &mut buckets, &mut bucket, i);
        }
    }
    loop {
        let Some(&i) = buckets[bucket].get(heads[bucket]) else {
            if bucket == 0 {
                break;
            }
            bucket -= 1;
            continue;
        };
        heads[bucket] += 1;
        grow(&mut room, &mut buckets, &mut bucket, i as usize);
    }
    // free pockets that reach no seed become rooms of their own
    if (0..n).any(|i| cells[i] == Cell::Free && room[i] == NO_ROOM) {
        let (pockets, _) = runs4(w, h, |i| cells[i] == Cell::Free && room[i] == NO_ROOM);
        let base = room.iter().filter(|&&l| l != NO_ROOM).max().map_or(0, |&m| m + 1);
        for (s, e, l) in pockets {
            room[s..e].fill(base + l);
        }
    }
    let rooms = merge_small_rooms(w, &mut room, (params.min_room_m2 / cell_m2).ceil() as usize);
    let mut door_cells = Vec::new();
    for i in 0..n {
        let a = room[i];
        if a == NO_ROOM {
            continue;
        }
        for j in [i + w, i + 1] {
            let b = room[j];
            if b != NO_ROOM && b != a {
                door_cells.push((i, a.min(b), a.max(b)));
            }
        }
    }
    Segmentation { room, rooms, door_cells, rows: 0..h }
}

/// Step 5: rooms under `min_cells` merge into the neighbour they share most
/// boundary with, smallest first (union–find over labels); an isolated speck
/// becomes no room. Relabels densely in row-major order of first appearance
/// and returns the number of rooms. `room` is framed like `segment_framed`'s.
fn merge_small_rooms(w: usize, room: &mut [u32], min_cells: usize) -> usize {
    let labels = room.iter().filter(|&&l| l != NO_ROOM).max().map_or(0, |&m| m as usize + 1);
    let mut size = vec![0usize; labels];
    let mut border: Vec<BTreeMap<u32, usize>> = vec![BTreeMap::new(); labels];
    for &a in room.iter().filter(|&&a| a != NO_ROOM) {
        size[a as usize] += 1;
    }
    // only rooms that start small are ever merged, so only their borders count
    for i in 0..room.len() {
        let a = room[i];
        if a == NO_ROOM || size[a as usize] >= min_cells {
            continue;
        }
        for j in [i - w, i + w, i - 1, i + 1] {
            let b = room[j];
            if b != NO_ROOM && b != a {
                *border[a as usize].entry(b).or_default() += 1;
            }
        }
    }
    let mut parent: Vec<u32> = (0..labels as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    let mut small: Vec<u32> =
        (0..labels as u32).filter(|&l| size[l as usize] > 0 && size[l as usize] < min_cells).collect();
    small.sort_by_key(|&l| (size[l as usize], l));
    for l in small {
        let l = find(&mut parent, l);
        if size[l as usize] >= min_cells {
            continue;
        }
        let mut merged: BTreeMap<u32, usize> = BTreeMap::new();
        for (&b, &count) in &border[l as usize] {
            let b = find(&mut parent, b);
            if b != l {
                *merged.entry(b).or_default() += count;
            }
        }
        let mut best: Option<(usize, u32)> = None;
        for (&b, &count) in &merged {
            if best.is_none_or(|(bn, bl)| count > bn || (count == bn && b < bl)) {
                best = Some((count, b));
            }
        }
        let Some((_, into)) = best else {
            // an isolated free speck smaller than a room: no room at all
            size[l as usize] = 0;
            continue;
        };
        parent[l as usize] = into;
        size[into as usize] += size[l as usize];
        let moved = std::mem::take(&mut border[l as usize]);
        for (b, count) in moved {
            *border[into as usize].entry(b).or_default() += count;
        }
    }
    let root: Vec<u32> = (0..labels as u32).map(|l| find(&mut parent, l)).collect();
    let mut dense = vec![NO_ROOM; labels];
    let mut rooms = 0usize;
    for l in room.iter_mut().filter(|l| **l != NO_ROOM) {
        let r = root[*l as usize] as usize;
        if size[r] == 0 {
            *l = NO_ROOM;
            continue;
        }
        if dense[r] == NO_ROOM {
            dense[r] = rooms as u32;
            rooms += 1;
        }
        *l = dense[r];
    }
    rooms
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Three 4 m rooms in a row at 0.2 m, joined by two 1 m doors (rows 8..13
    /// of the interior), walls one cell thick; `edit(row, cells)` may change
    /// each interior row (0..20) before it is parsed. Shared by the room tests.
    pub(crate) fn three_room_floor(edit: impl Fn(usize, &mut [char])) -> Grid {
        let mut rows = vec!["#".repeat(61)];
        for r in 0..20 {
            let mut row: Vec<char> = ".".repeat(61).chars().collect();
            row[0] = '#';
            row[60] = '#';
            for wall in [20, 40] {
                if !(8..13).contains(&r) {
                    row[wall] = '#';
                }
            }
            edit(r, &mut row);
            rows.push(row.into_iter().collect());
        }
        rows.push("#".repeat(61));
        Grid::from_ascii(&rows.join("\n"), 0.2).unwrap()
    }

    fn three_rooms(clutter: bool) -> Grid {
        three_room_floor(|r, row| {
            if clutter && (5..8).contains(&r) {
                row[8..12].fill('#'); // a table in room 0
            }
        })
    }

    #[test]
    fn three_rooms_two_doors() {
        for clutter in [false, true] {
            let g = three_rooms(clutter);
            let s = segment_rooms(&g, &SegmentParams::default());
            assert_eq!(s.rooms, 3, "clutter {clutter}");
            let pairs: std::collections::BTreeSet<(u32, u32)> = s.door_cells.iter().map(|&(_, a, b)| (a, b)).collect();
            assert_eq!(pairs.len(), 2, "{pairs:?}");
            // every free cell has a room (no specks here)
            for (i, &c) in g.cells().iter().enumerate() {
                assert_eq!(c == Cell::Free, s.room[i] != NO_ROOM);
            }
            // the room ids split left / middle / right
            let at = |r: u32, c: u32| s.room[g.index(crate::CellPos::new(r, c))];
            assert_ne!(at(3, 5), at(3, 30));
            assert_ne!(at(3, 30), at(3, 50));
            assert_eq!(at(3, 5), at(18, 15), "clutter must not split a room");
        }
    }

    #[test]
    fn deterministic_and_unknown_is_no_room() {
        let mut g = three_rooms(true);
        for c in 52..60 {
            for r in 1..21 {
                g.set(crate::CellPos::new(r, c), Cell::Unknown);
            }
        }
        let a = segment_rooms(&g, &SegmentParams::default());
        let b = segment_rooms(&g, &SegmentParams::default());
        assert_eq!(a, b);
        assert_eq!(a.room[g.index(crate::CellPos::new(5, 55))], NO_ROOM);
        assert_eq!(a.rooms, 3);
    }

    proptest::proptest! {
        /// The chunked free-span search finds what a cell-by-cell one finds.
        #[test]
        fn free_spans_match_a_plain_search(codes in proptest::collection::vec(0u8..6, 0..300)) {
            // mostly unknown, as large maps are
            let row: Vec<Cell> = codes.iter().map(|&c| match c { 1 => Cell::Free, 2 => Cell::Occupied, _ => Cell::Unknown }).collect();
            let plain = match row.iter().position(|&c| c == Cell::Free) {
                Some(first) => (first, row.iter().rposition(|&c| c == Cell::Free).unwrap()),
                None => (usize::MAX, 0),
            };
            proptest::prop_assert_eq!(free_span(&row), plain);
        }
    }

    /// Rooms lie within `rows`, which is narrower than the map when the
    /// map has wide unknown margins above and below.
    #[test]
    fn rooms_lie_within_their_rows() {
        let floor = three_rooms(true);
        let (w, h) = (floor.width(), floor.height());
        let mut g = Grid::from_cells(w, h + 60, 0.2, vec![Cell::Unknown; (w * (h + 60)) as usize]).unwrap();
        for i in 0..floor.len() {
            let p = floor.pos(i);
            g.set(crate::CellPos::new(p.row + 30, p.col), floor.cells()[i]);
        }
        let s = segment_rooms(&g, &SegmentParams::default());
        assert_eq!(s.rooms, 3);
        assert!(s.rows.start > 0 && s.rows.end < g.height() as usize, "{:?}", s.rows);
        for (i, &l) in s.room.iter().enumerate() {
            if !s.rows.contains(&(i / w as usize)) {
                assert_eq!(l, NO_ROOM, "cell {i}");
            }
        }
        let empty =
            segment_rooms(&Grid::from_cells(4, 4, 0.2, vec![Cell::Unknown; 16]).unwrap(), &SegmentParams::default());
        assert_eq!(empty.rows, 0..0);
    }
}
