//! Room segmentation from the Euclidean distance transform of the
//! non-occupied space (paper Section II-B, after Best et al. 2024):
//!
//! 1. Obstacle components smaller than `max_clutter_m2` and not thin lines
//!    are ignored (furniture must not split a room; a drawn wall stays).
//! 2. The distance of every cell to the nearest remaining obstacle or unknown
//!    cell is computed exactly (Felzenszwalb–Huttenlocher).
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
pub const NO_ROOM: u32 = u32::MAX;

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
    /// Distance of every cell to the nearest non-clutter obstacle (m).
    pub clearance_m: Vec<f64>,
}

/// Squared Euclidean distance transform (in cells²) of `is_obstacle`.
pub fn squared_distance_transform(width: usize, height: usize, is_obstacle: &[bool]) -> Vec<f64> {
    const INF: f64 = 1e20;
    let mut d: Vec<f64> = is_obstacle.iter().map(|&o| if o { 0.0 } else { INF }).collect();
    let n = width.max(height);
    let mut f = vec![0.0; n];
    let mut out = vec![0.0; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0; n + 1];
    let mut pass = |f: &[f64], len: usize, out: &mut [f64]| {
        let mut k = 0usize;
        v[0] = 0;
        z[0] = -INF;
        z[1] = INF;
        for q in 1..len {
            loop {
                let p = v[k];
                let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64);
                if s <= z[k] && k > 0 {
                    k -= 1;
                    continue;
                }
                if s <= z[k] {
                    // k == 0 and the new parabola dominates from -inf
                    v[0] = q;
                    z[0] = -INF;
                    z[1] = INF;
                    break;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = INF;
                break;
            }
        }
        k = 0;
        for (q, o) in out.iter_mut().enumerate().take(len) {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let p = v[k];
            *o = ((q as f64 - p as f64).powi(2) + f[p]).min(INF);
        }
    };
    // columns in blocks of 16, gathered into a contiguous buffer so the
    // strided reads and writes stay in cache
    const BLOCK: usize = 16;
    let mut block = vec![0.0; height * BLOCK];
    for c0 in (0..width).step_by(BLOCK) {
        let bw = BLOCK.min(width - c0);
        for r in 0..height {
            block[r * BLOCK..r * BLOCK + bw].copy_from_slice(&d[r * width + c0..r * width + c0 + bw]);
        }
        for b in 0..bw {
            for r in 0..height {
                f[r] = block[r * BLOCK + b];
            }
            pass(&f, height, &mut out);
            for r in 0..height {
                block[r * BLOCK + b] = out[r];
            }
        }
        for r in 0..height {
            d[r * width + c0..r * width + c0 + bw].copy_from_slice(&block[r * BLOCK..r * BLOCK + bw]);
        }
    }
    for r in 0..height {
        f[..width].copy_from_slice(&d[r * width..(r + 1) * width]);
        pass(&f, width, &mut out);
        d[r * width..(r + 1) * width].copy_from_slice(&out[..width]);
    }
    d
}

/// 4-connected components of cells where `member` holds; returns labels
/// (`NO_ROOM` elsewhere) and sizes.
pub fn components4(width: usize, height: usize, member: &dyn Fn(usize) -> bool) -> (Vec<u32>, Vec<usize>) {
    let mut label = vec![NO_ROOM; width * height];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for s in 0..width * height {
        if label[s] != NO_ROOM || !member(s) {
            continue;
        }
        let id = sizes.len() as u32;
        label[s] = id;
        stack.push(s);
        let mut size = 0;
        while let Some(i) = stack.pop() {
            size += 1;
            let (r, c) = (i / width, i % width);
            let mut visit = |j: usize| {
                if label[j] == NO_ROOM && member(j) {
                    label[j] = id;
                    stack.push(j);
                }
            };
            if r > 0 {
                visit(i - width);
            }
            if r + 1 < height {
                visit(i + width);
            }
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < width {
                visit(i + 1);
            }
        }
        sizes.push(size);
    }
    (label, sizes)
}

/// Segment the free space of `grid` into rooms.
///
/// Works on the bounding box of the free cells plus a margin of
/// `max(2·door_half_width, 1 m)` (maps often have wide margins of outside);
/// `clearance_m` is filled in for that box and 0 beyond it.
pub fn segment_rooms(grid: &Grid, params: &SegmentParams) -> Segmentation {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let res = grid.resolution_m();
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for (i, &c) in grid.cells().iter().enumerate() {
        if c == Cell::Free {
            let (r, cc) = (i / w, i % w);
            r0 = r0.min(r);
            r1 = r1.max(r);
            c0 = c0.min(cc);
            c1 = c1.max(cc);
        }
    }
    if r0 == usize::MAX {
        return Segmentation {
            room: vec![NO_ROOM; w * h],
            rooms: 0,
            door_cells: vec![],
            clearance_m: vec![0.0; w * h],
        };
    }
    let margin = ((2.0 * params.door_half_width_m).max(1.0) / res).ceil() as usize + 2;
    let (r0, c0) = (r0.saturating_sub(margin), c0.saturating_sub(margin));
    let (r1, c1) = ((r1 + margin + 1).min(h), (c1 + margin + 1).min(w));
    let (sw, sh) = (c1 - c0, r1 - r0);
    if sw * sh * 10 > w * h * 9 {
        return segment_whole(grid, params);
    }
    let sub_cells: Vec<Cell> = (r0..r1).flat_map(|r| grid.cells()[r * w + c0..r * w + c1].iter().copied()).collect();
    let Ok(sub) = Grid::from_cells(sw as u32, sh as u32, res, sub_cells) else {
        return segment_whole(grid, params);
    };
    let part = segment_whole(&sub, params);
    let full_index = |i: usize| (r0 + i / sw) * w + c0 + i % sw;
    let mut room = vec![NO_ROOM; w * h];
    let mut clearance_m = vec![0.0; w * h];
    for i in 0..sw * sh {
        room[full_index(i)] = part.room[i];
        clearance_m[full_index(i)] = part.clearance_m[i];
    }
    let door_cells = part.door_cells.iter().map(|&(i, a, b)| (full_index(i), a, b)).collect();
    Segmentation { room, rooms: part.rooms, door_cells, clearance_m }
}

fn segment_whole(grid: &Grid, params: &SegmentParams) -> Segmentation {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let cells = grid.cells();
    let res = grid.resolution_m();
    let cell_m2 = res * res;
    // 1. obstacles without small clutter blobs
    let (obs_label, obs_size) = components4(w, h, &|i| cells[i] == Cell::Occupied);
    let max_clutter_cells = (params.max_clutter_m2 / cell_m2).ceil() as usize;
    // extent (cells) of each blob's bounding box: thin lines are walls, not clutter
    let mut bbox = vec![(usize::MAX, 0usize, usize::MAX, 0usize); obs_size.len()];
    for (i, &l) in obs_label.iter().enumerate() {
        if l != NO_ROOM {
            let b = &mut bbox[l as usize];
            let (r, c) = (i / w, i % w);
            *b = (b.0.min(r), b.1.max(r), b.2.min(c), b.3.max(c));
        }
    }
    // a line one cell thick is always thin, whatever the resolution
    let min_width_cells = (params.min_clutter_width_m / res).max(1.5);
    let is_clutter: Vec<bool> = obs_size
        .iter()
        .zip(&bbox)
        .map(|(&n, b)| {
            let extent = (b.1 - b.0 + 1).max(b.3 - b.2 + 1) as f64;
            n <= max_clutter_cells && n as f64 / extent >= min_width_cells
        })
        .collect();
    // unknown space bounds rooms like a wall: on a partial map a door whose
    // far wall is unseen is still a narrowing
    let obstacle: Vec<bool> = obs_label
        .iter()
        .zip(cells)
        .map(|(&l, &c)| c == Cell::Unknown || (l != NO_ROOM && !is_clutter[l as usize]))
        .collect();
    // 2. clearance
    let clearance_m: Vec<f64> = squared_distance_transform(w, h, &obstacle).iter().map(|d2| d2.sqrt() * res).collect();
    // 3. seeds
    let (seed, _) = components4(w, h, &|i| cells[i] == Cell::Free && clearance_m[i] > params.door_half_width_m);
    // 4. watershed growth over free cells, highest clearance first
    let mut room = seed;
    let neighbours = |i: usize| {
        let (r, c) = (i / w, i % w);
        [(r > 0).then(|| i - w), (r + 1 < h).then(|| i + w), (c > 0).then(|| i - 1), (c + 1 < w).then(|| i + 1)]
            .into_iter()
            .flatten()
    };
    // a bucket queue on clearance in 1/16 cells, highest first, first in
    // first out within a bucket (growth stays breadth-first)
    let key = |i: usize| (clearance_m[i] / res * 16.0) as usize;
    let top = (0..w * h).filter(|&i| cells[i] == Cell::Free).map(key).max().unwrap_or(0);
    let mut buckets: Vec<std::collections::VecDeque<(u32, u32)>> = vec![std::collections::VecDeque::new(); top + 1];
    let mut current = 0usize;
    for i in 0..w * h {
        if room[i] != NO_ROOM {
            for j in neighbours(i) {
                if cells[j] == Cell::Free && room[j] == NO_ROOM {
                    let k = key(j);
                    buckets[k].push_back((j as u32, room[i]));
                    current = current.max(k);
                }
            }
        }
    }
    loop {
        let Some((i, label)) = buckets[current].pop_front() else {
            if current == 0 {
                break;
            }
            current -= 1;
            continue;
        };
        let i = i as usize;
        if room[i] != NO_ROOM {
            continue;
        }
        room[i] = label;
        for j in neighbours(i) {
            if cells[j] == Cell::Free && room[j] == NO_ROOM {
                let k = key(j);
                buckets[k].push_back((j as u32, label));
                current = current.max(k);
            }
        }
    }
    // free pockets that reach no seed become rooms of their own
    let orphan: Vec<bool> = (0..w * h).map(|i| cells[i] == Cell::Free && room[i] == NO_ROOM).collect();
    if orphan.iter().any(|&o| o) {
        let (lab, _) = components4(w, h, &|i| orphan[i]);
        let base = room.iter().filter(|&&l| l != NO_ROOM).max().map_or(0, |&m| m + 1);
        for i in 0..w * h {
            if lab[i] != NO_ROOM {
                room[i] = base + lab[i];
            }
        }
    }
    // 5. merge small rooms into the neighbour they share most boundary with,
    // smallest first (union–find over labels; isolated pockets are kept)
    let labels = room.iter().filter(|&&l| l != NO_ROOM).max().map_or(0, |&m| m as usize + 1);
    let mut size = vec![0usize; labels];
    let mut border: Vec<BTreeMap<u32, usize>> = vec![BTreeMap::new(); labels];
    for i in 0..w * h {
        let a = room[i];
        if a == NO_ROOM {
            continue;
        }
        size[a as usize] += 1;
        for j in neighbours(i) {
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
    let min_cells = (params.min_room_m2 / cell_m2).ceil() as usize;
    let mut small: Vec<u32> =
        (0..labels as u32).filter(|&l| size[l as usize] > 0 && size[l as usize] < min_cells).collect();
    small.sort_by_key(|&l| (size[l as usize], l));
    for l in small {
        let l = find(&mut parent, l);
        if size[l as usize] >= min_cells {
            continue;
        }
        let mut best: Option<(usize, u32)> = None;
        let mut merged: BTreeMap<u32, usize> = BTreeMap::new();
        for (&b, &n) in &border[l as usize] {
            let b = find(&mut parent, b);
            if b != l {
                *merged.entry(b).or_default() += n;
            }
        }
        for (&b, &n) in &merged {
            if best.is_none_or(|(bn, bl)| n > bn || (n == bn && b < bl)) {
                best = Some((n, b));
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
        for (b, n) in moved {
            *border[into as usize].entry(b).or_default() += n;
        }
    }
    // final dense ids, numbered in order of first appearance (row-major)
    let root: Vec<u32> = (0..labels as u32).map(|l| find(&mut parent, l)).collect();
    let mut dense = vec![NO_ROOM; labels];
    let mut rooms = 0usize;
    for l in room.iter_mut() {
        if *l == NO_ROOM {
            continue;
        }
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
    let mut door_cells = Vec::new();
    for i in 0..w * h {
        let a = room[i];
        if a == NO_ROOM {
            continue;
        }
        let (r, c) = (i / w, i % w);
        for j in [(r + 1 < h).then(|| i + w), (c + 1 < w).then(|| i + 1)].into_iter().flatten() {
            let b = room[j];
            if b != NO_ROOM && b != a {
                door_cells.push((i, a.min(b), a.max(b)));
            }
        }
    }
    Segmentation { room, rooms, door_cells, clearance_m }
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
    fn distance_transform_by_hand() {
        let obs = [true, false, false, false, false];
        let d = squared_distance_transform(5, 1, &obs);
        assert_eq!(d, vec![0.0, 1.0, 4.0, 9.0, 16.0]);
        let obs = [false, false, false, false, true, false, false, false, false];
        let d = squared_distance_transform(3, 3, &obs);
        assert_eq!(d, vec![2.0, 1.0, 2.0, 1.0, 0.0, 1.0, 2.0, 1.0, 2.0]);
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
}
