//! Seeded clutter: furniture-like boxes dropped on the free space of a floor
//! plan that has none.

use p2x_core::rng::SplitMix64;
use p2x_core::{Cell, CellPos, Grid};

/// How much clutter to add.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutterParams {
    /// Boxes per 100 m² of free area (min, max); the count is drawn uniformly.
    pub boxes_per_100m2: (f64, f64),
    /// Box side lengths (m), drawn uniformly per side.
    pub size_m: (f64, f64),
    /// Free margin (m) a box keeps from any other obstacle, so that passages stay open.
    pub clearance_m: f64,
}

impl Default for ClutterParams {
    fn default() -> Self {
        Self { boxes_per_100m2: (1.0, 3.0), size_m: (0.4, 1.6), clearance_m: 0.6 }
    }
}

/// Add boxes to `grid` in place; returns how many were placed. Deterministic
/// for a given seed. A box is placed only where it and its clearance ring are
/// entirely free.
pub fn add_clutter(grid: &mut Grid, params: &ClutterParams, seed: u64) -> usize {
    let res = grid.resolution_m();
    let free: Vec<usize> = grid.cells().iter().enumerate().filter(|(_, c)| **c == Cell::Free).map(|(i, _)| i).collect();
    if free.is_empty() {
        return 0;
    }
    let mut rng = SplitMix64::new(seed);
    let area_100 = free.len() as f64 * res * res / 100.0;
    let density = rng.range_f64(params.boxes_per_100m2.0, params.boxes_per_100m2.1.max(params.boxes_per_100m2.0));
    let target = (density * area_100).round() as usize;
    let margin = (params.clearance_m / res).ceil() as i64;
    let mut placed = 0;
    for _ in 0..target * 30 {
        if placed >= target {
            break;
        }
        let centre = grid.pos(free[rng.below(free.len() as u64) as usize]);
        let side = |rng: &mut SplitMix64| {
            ((rng.range_f64(params.size_m.0, params.size_m.1.max(params.size_m.0)) / res).round() as i64).max(1)
        };
        let (h, w) = (side(&mut rng), side(&mut rng));
        let (r0, c0) = (centre.row as i64 - h / 2, centre.col as i64 - w / 2);
        let clear = (r0 - margin..r0 + h + margin)
            .all(|r| (c0 - margin..c0 + w + margin).all(|c| grid.get_signed(r, c) == Cell::Free));
        if !clear {
            continue;
        }
        for r in r0..r0 + h {
            for c in c0..c0 + w {
                grid.set(CellPos::new(r as u32, c as u32), Cell::Occupied);
            }
        }
        placed += 1;
    }
    placed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clutter_is_seeded_and_keeps_clearance() {
        let mut a = Grid::filled(100, 100, 0.2, Cell::Free).unwrap();
        let mut b = a.clone();
        let p = ClutterParams::default();
        let na = add_clutter(&mut a, &p, 3);
        let nb = add_clutter(&mut b, &p, 3);
        assert_eq!(na, nb);
        assert_eq!(a, b);
        assert!(na > 0);
        // the outer ring of 3 cells (0.6 m clearance to the unknown outside) stays free
        for i in 0..100u32 {
            for j in [0u32, 1, 2, 97, 98, 99] {
                assert_eq!(a.get(CellPos::new(i, j)), Some(Cell::Free));
                assert_eq!(a.get(CellPos::new(j, i)), Some(Cell::Free));
            }
        }
        let mut c = Grid::filled(100, 100, 0.2, Cell::Free).unwrap();
        add_clutter(&mut c, &p, 4);
        assert_ne!(a, c);
    }
}
