//! Integrating a real range scan (a robot's LiDAR, as a bridge publishes it)
//! into an occupancy grid: every cell a ray crosses before its end is free
//! (unless already seen occupied), the end cell of a ray that hit something
//! (range below the sensor's maximum) is occupied.

use nalgebra::{Isometry2, Point2};

use crate::grid::frames::MapGeometry;
use crate::grid::{Cell, CellPos, Grid};

/// One planar range scan in the grid's world frame.
#[derive(Debug, Clone, Copy)]
pub struct RangeScan<'a> {
    /// The sensor's pose in the world frame (its rays leave along its +x,
    /// turned by their angle counter-clockwise).
    pub sensor: Isometry2<f64>,
    /// Angle of the first ray relative to the heading (rad).
    pub angle_min_rad: f64,
    /// Angle between consecutive rays (rad).
    pub angle_increment_rad: f64,
    /// Ranges at or beyond this (m) hit nothing.
    pub range_max_m: f64,
    /// Measured range per ray (m); non-finite or non-positive = no return.
    pub ranges_m: &'a [f32],
}

/// Integrate `scan` into `grid`; returns the sensor's cell, `None` (and no
/// change) when it lies outside the grid.
pub fn integrate_scan(grid: &mut Grid, scan: &RangeScan<'_>) -> Option<CellPos> {
    let geo = MapGeometry::of(grid);
    let at = |d: f64, angle: f64| geo.cell_of(&(scan.sensor * Point2::new(d * angle.cos(), d * angle.sin())));
    let origin = at(0.0, 0.0)?;
    let step_m = grid.resolution_m() / 2.0;
    grid.set(origin, merge_free(grid.get(origin)));
    for (k, &r) in scan.ranges_m.iter().enumerate() {
        let hit = r.is_finite() && r > 0.0 && (r as f64) < scan.range_max_m;
        let length = if r.is_finite() && r > 0.0 { (r as f64).min(scan.range_max_m) } else { scan.range_max_m };
        let angle = scan.angle_min_rad + k as f64 * scan.angle_increment_rad;
        let mut last = origin;
        let steps = (length / step_m).floor() as usize;
        for s in 1..=steps {
            let Some(cell) = at(s as f64 * step_m, angle) else { break };
            if cell != last {
                grid.set(cell, merge_free(grid.get(cell)));
                last = cell;
            }
        }
        if hit {
            // the return lies on the obstacle's surface: step a quarter cell
            // into it so rounding never marks the free cell before it
            if let Some(end) = at(length + grid.resolution_m() / 4.0, angle) {
                grid.set(end, Cell::Occupied);
            }
        }
    }
    Some(origin)
}

/// A ray's free observation never clears an obstacle already seen.
fn merge_free(c: Option<Cell>) -> Cell {
    match c {
        Some(Cell::Occupied) => Cell::Occupied,
        _ => Cell::Free,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_clear_free_space_and_mark_what_they_hit() {
        let mut g = Grid::filled(10, 5, 1.0, Cell::Unknown).unwrap();
        // sensor in cell (2, 1), looking along +x with one ray hitting at 4 m and one without return
        let (x, y) = g.cell_to_world(CellPos::new(2, 1));
        let ranges = [4.0f32, f32::INFINITY];
        let scan = RangeScan {
            sensor: crate::grid::frames::pose(x, y, 0.0),
            angle_min_rad: 0.0,
            angle_increment_rad: std::f64::consts::PI,
            range_max_m: 6.0,
            ranges_m: &ranges,
        };
        assert_eq!(integrate_scan(&mut g, &scan), Some(CellPos::new(2, 1)));
        let row: String = g.to_ascii().lines().nth(2).unwrap().to_string();
        // +x: free up to the hit at 4 m, occupied there; -x: free to the border (no return)
        assert_eq!(row, ".....#????", "{row}");
        assert!(
            integrate_scan(&mut g, &RangeScan { sensor: crate::grid::frames::pose(-5.0, y, 0.0), ..scan }).is_none()
        );
        // the same rays from a sensor turned half a turn see the other way
        let mut h = Grid::filled(10, 5, 1.0, Cell::Unknown).unwrap();
        let turned = RangeScan { sensor: crate::grid::frames::pose(x, y, std::f64::consts::PI), ..scan };
        integrate_scan(&mut h, &RangeScan { ranges_m: &[f32::INFINITY, 4.0], ..turned });
        assert_eq!(h.to_ascii().lines().nth(2).unwrap(), ".....#????");
    }
}
