//! A seeded procedural building: horizontal strips of rooms on both sides of a
//! corridor, vertical corridors joining the strips, one door per room onto its
//! corridor (some rooms also open into a neighbour), then clutter. Scales from
//! a small office to a 1 km² campus floor.

use p2x_core::rng::SplitMix64;
use p2x_core::{Cell, CellPos, Grid};

use crate::clutter::{add_clutter, ClutterParams};

/// Generator settings. Lengths in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildingParams {
    /// Outer width (x).
    pub width_m: f64,
    /// Outer height (y).
    pub height_m: f64,
    /// Cell size.
    pub resolution_m: f64,
    /// Corridor width.
    pub corridor_m: f64,
    /// Room depth range (perpendicular to the corridor).
    pub room_depth_m: (f64, f64),
    /// Room width range (along the corridor).
    pub room_width_m: (f64, f64),
    /// Door opening width.
    pub door_m: f64,
    /// Distance between vertical corridors (range).
    pub spine_spacing_m: (f64, f64),
    /// Chance that a room also opens into its neighbour.
    pub connecting_door_p: f64,
    /// Chance that the wall to the next room is left out (open plan).
    pub open_plan_p: f64,
    /// Clutter, or `None` for an empty floor plan.
    pub clutter: Option<ClutterParams>,
}

impl BuildingParams {
    /// A building of the given outer size with default room sizes.
    pub fn sized(width_m: f64, height_m: f64) -> Self {
        Self {
            width_m,
            height_m,
            resolution_m: 0.2,
            corridor_m: 2.0,
            room_depth_m: (4.0, 7.0),
            room_width_m: (3.0, 8.0),
            door_m: 1.0,
            spine_spacing_m: (25.0, 45.0),
            connecting_door_p: 0.25,
            open_plan_p: 0.1,
            clutter: Some(ClutterParams::default()),
        }
    }

    /// Named presets: `small-office` (20×15 m), `office` (60×40 m), `campus` (1000×1000 m).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "small-office" => Some(Self::sized(20.0, 15.0)),
            "office" => Some(Self::sized(60.0, 40.0)),
            "large-office" => Some(Self::sized(200.0, 150.0)),
            "campus" => Some(Self::sized(1000.0, 1000.0)),
            _ => None,
        }
    }
}

struct Canvas {
    grid: Grid,
}

impl Canvas {
    fn set(&mut self, r: i64, c: i64, cell: Cell) {
        if r >= 0 && c >= 0 {
            self.grid.set(CellPos::new(r as u32, c as u32), cell);
        }
    }
    fn hline(&mut self, r: i64, c0: i64, c1: i64, cell: Cell) {
        for c in c0..c1 {
            self.set(r, c, cell);
        }
    }
    fn vline(&mut self, c: i64, r0: i64, r1: i64, cell: Cell) {
        for r in r0..r1 {
            self.set(r, c, cell);
        }
    }
    fn rect(&mut self, r0: i64, r1: i64, c0: i64, c1: i64, cell: Cell) {
        for r in r0..r1 {
            self.hline(r, c0, c1, cell);
        }
    }
}

/// Generate a building. Deterministic for a given seed; the outside is unknown.
pub fn generate_building(params: &BuildingParams, seed: u64) -> Grid {
    let res = params.resolution_m;
    let cells = |m: f64| ((m / res).round() as i64).max(1);
    let (w, h) = (cells(params.width_m).max(12), cells(params.height_m).max(12));
    let mut rng = SplitMix64::new(seed);
    let range = |lo: f64, hi: f64, rng: &mut SplitMix64| cells(rng.range_f64(lo, hi.max(lo)));
    #[allow(clippy::expect_used)]
    let grid = Grid::filled(w as u32 + 2, h as u32 + 2, res, Cell::Unknown).expect("positive size");
    let mut cv = Canvas { grid };
    // outer wall on rows/cols 1..=h / 1..=w, interior free
    cv.rect(1, h + 1, 1, w + 1, Cell::Occupied);
    cv.rect(2, h, 2, w, Cell::Free);
    let (top, bottom, left, right) = (2i64, h, 2i64, w); // interior [top, bottom) x [left, right)
    let corridor = cells(params.corridor_m);
    let door = cells(params.door_m);

    // Vertical corridors (spines): x intervals.
    let mut spines: Vec<(i64, i64)> = Vec::new();
    let mut x = left + range(params.spine_spacing_m.0 * 0.3, params.spine_spacing_m.0 * 0.6, &mut rng);
    while x + corridor + 2 < right {
        spines.push((x, x + corridor));
        x += corridor + range(params.spine_spacing_m.0, params.spine_spacing_m.1, &mut rng);
    }

    // Strips: rooms A | corridor | rooms B, separated by walls.
    struct Row {
        r0: i64,
        r1: i64,
        door_side: i64, // the wall row between the room row and its corridor
    }
    let mut rows: Vec<Row> = Vec::new();
    let mut corridors: Vec<(i64, i64)> = Vec::new();
    let mut y = top;
    while y < bottom {
        let da = range(params.room_depth_m.0, params.room_depth_m.1, &mut rng);
        let db = range(params.room_depth_m.0, params.room_depth_m.1, &mut rng);
        let left_over = bottom - y;
        if left_over < da + corridor + 2 {
            // not enough room for a strip: extend the last room row instead
            if let Some(last) = rows.last_mut() {
                if last.r1 + 1 == y {
                    cv.hline(y - 1, left, right, Cell::Free);
                    last.r1 = bottom;
                }
            }
            break;
        }
        let a = Row { r0: y, r1: y + da, door_side: y + da };
        let c0 = y + da + 1;
        let c1 = c0 + corridor;
        cv.hline(y + da, left, right, Cell::Occupied);
        corridors.push((c0, c1));
        rows.push(a);
        if bottom - c1 > db {
            cv.hline(c1, left, right, Cell::Occupied);
            let b_end = if bottom - (c1 + 1 + db) < cells(params.room_depth_m.0) { bottom } else { c1 + 1 + db };
            rows.push(Row { r0: c1 + 1, r1: b_end, door_side: c1 });
            if b_end < bottom {
                cv.hline(b_end, left, right, Cell::Occupied);
            }
            y = b_end + 1;
        } else {
            y = bottom;
        }
    }
    if spines.is_empty() && corridors.len() > 1 {
        let x = left + (right - left) / 2;
        spines.push((x, x + corridor));
    }

    // Rooms within each row, between spines.
    let mut segments = Vec::new();
    let mut s0 = left;
    for &(a, b) in &spines {
        segments.push((s0, a - 1));
        s0 = b + 1;
    }
    segments.push((s0, right));
    for row in &rows {
        for &(x0, x1) in &segments {
            if x1 - x0 < 3 {
                continue;
            }
            let mut rx = x0;
            let mut prev_room: Option<(i64, i64)> = None;
            while rx < x1 {
                let mut rw = range(params.room_width_m.0, params.room_width_m.1, &mut rng);
                if x1 - (rx + rw) < cells(params.room_width_m.0) {
                    rw = x1 - rx;
                }
                let (a, b) = (rx, rx + rw);
                if b < x1 {
                    let open = rng.unit_f64() < params.open_plan_p;
                    if !open {
                        cv.vline(b, row.r0, row.r1, Cell::Occupied);
                    }
                }
                // door onto the corridor
                if b - a > door + 1 {
                    let d0 = a + 1 + rng.below((b - a - door - 1) as u64) as i64;
                    cv.hline(row.door_side, d0, d0 + door, Cell::Free);
                }
                // connecting door into the previous room
                if let Some((_, pb)) = prev_room {
                    if rng.unit_f64() < params.connecting_door_p && row.r1 - row.r0 > door + 2 {
                        let d0 = row.r0 + 1 + rng.below((row.r1 - row.r0 - door - 1) as u64) as i64;
                        cv.vline(pb, d0, d0 + door, Cell::Free);
                    }
                }
                prev_room = Some((a, b));
                rx = b + 1;
            }
        }
    }
    // Spines: free strips with walls along them inside room rows.
    for &(a, b) in &spines {
        cv.rect(top, bottom, a, b, Cell::Free);
        for row in &rows {
            cv.vline(a - 1, row.r0, row.r1, Cell::Occupied);
            cv.vline(b, row.r0, row.r1, Cell::Occupied);
        }
        // the walls between room rows and corridors are open across the spine
        for &(c0, c1) in &corridors {
            cv.rect(c0 - 1, c1 + 1, a, b, Cell::Free);
        }
    }
    let mut grid = cv.grid;
    if let Some(clutter) = &params.clutter {
        add_clutter(&mut grid, clutter, seed ^ 0xC1A7_7E12);
    }
    grid
}

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_core::nav::reachable_mask;

    fn largest_share(grid: &Grid) -> f64 {
        let free = grid.count(Cell::Free);
        let start = grid.cells().iter().position(|&c| c == Cell::Free).map(|i| grid.pos(i)).unwrap();
        let reach = reachable_mask(grid, start).iter().filter(|&&b| b).count();
        reach as f64 / free as f64
    }

    #[test]
    fn buildings_are_seeded_and_connected() {
        for (name, seed) in [("small-office", 1u64), ("office", 2), ("office", 3)] {
            let mut p = BuildingParams::preset(name).unwrap();
            p.clutter = None;
            let a = generate_building(&p, seed);
            assert_eq!(a, generate_building(&p, seed));
            let share = largest_share(&a);
            assert!(share > 0.97, "{name}/{seed}: only {share} of free space is connected");
            assert!(a.count(Cell::Free) as f64 * 0.04 > 0.5 * p.width_m * p.height_m, "{name}: mostly free inside");
        }
        let p = BuildingParams::preset("office").unwrap();
        assert_ne!(generate_building(&p, 1), generate_building(&p, 2));
    }

    #[test]
    fn campus_floor_is_a_square_kilometre_and_connected() {
        let p = BuildingParams::preset("campus").unwrap();
        let g = generate_building(&p, 11);
        assert_eq!((g.width(), g.height()), (5002, 5002));
        let free_km2 = g.count(Cell::Free) as f64 * 0.04 / 1e6;
        assert!(free_km2 > 0.6, "{free_km2} km² free");
        assert!(largest_share(&g) > 0.97);
    }
}
