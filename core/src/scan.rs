//! Integrating a real range scan (a robot's LiDAR, as a bridge publishes it)
//! into an occupancy grid: every cell a ray crosses before its end is free
//! (unless already seen occupied), the end cell of a ray that hit something
//! (range below the sensor's maximum) is occupied.

use crate::grid::{Cell, CellPos, Grid};

/// One planar range scan in the grid's world frame.
#[derive(Debug, Clone, Copy)]
pub struct RangeScan<'a> {
    /// Sensor position (m, world frame).
    pub x_m: f64,
    /// Sensor position (m, world frame).
    pub y_m: f64,
    /// Heading of the sensor (rad, counter-clockwise from +x).
    pub yaw_rad: f64,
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
    let origin = grid.world_to_cell(scan.x_m, scan.y_m)?;
    let step_m = grid.resolution_m() / 2.0;
    grid.set(origin, merge_free(grid.get(origin)));
    for (k, &r) in scan.ranges_m.iter().enumerate() {
        let hit = r.is_finite() && r > 0.0 && (r as f64) < scan.range_max_m;
        let length = if r.is_finite() && r > 0.0 { (r as f64).min(scan.range_max_m) } else { scan.range_max_m };
        let angle = scan.yaw_rad + scan.angle_min_rad + k as f64 * scan.angle_increment_rad;
        let (dx, dy) = (angle.cos(), angle.sin());
        let mut last = origin;
        let steps = (length / step_m).floor() as usize;
        for s in 1..=steps {
            let d = s as f64 * step_m;
            let Some(cell) = grid.world_to_cell(scan.x_m + d * dx, scan.y_m + d * dy) else { break };
            if cell != last {
                grid.set(cell, merge_free(grid.get(cell)));
                last = cell;
            }
        }
        if hit {
            // the return lies on the obstacle's surface: step a quarter cell
            // into it so rounding never marks the free cell before it
            let into = length + grid.resolution_m() / 4.0;
            if let Some(end) = grid.world_to_cell(scan.x_m + into * dx, scan.y_m + into * dy) {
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
            x_m: x,
            y_m: y,
            yaw_rad: 0.0,
            angle_min_rad: 0.0,
            angle_increment_rad: std::f64::consts::PI,
            range_max_m: 6.0,
            ranges_m: &ranges,
        };
        assert_eq!(integrate_scan(&mut g, &scan), Some(CellPos::new(2, 1)));
        let row: String = g.to_ascii().lines().nth(2).unwrap().to_string();
        // +x: free up to the hit at 4 m, occupied there; -x: free to the border (no return)
        assert_eq!(row, ".....#????", "{row}");
        assert!(integrate_scan(&mut g, &RangeScan { x_m: -5.0, ..scan }).is_none());
    }
}
