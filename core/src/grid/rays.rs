//! Ray tables for 2-D LiDAR-like visibility: the cells each ray from a cell
//! centre crosses (Amanatides–Woo), nearest first. Shared by the simulated
//! LiDAR and by planners that ask what a viewpoint would see.

use crate::grid::{Cell, CellPos, Grid};

/// Precomputed cell offsets (row, col) of evenly spaced rays.
#[derive(Debug, Clone)]
pub struct RayTable {
    rays: Vec<Vec<(i32, i32)>>,
}

impl RayTable {
    /// `rays` rays (at least one) of `range_cells` cells.
    pub fn new(range_cells: f64, rays: u32) -> Self {
        let n = rays.max(1);
        let rays =
            (0..n).map(|k| ray_cells(std::f64::consts::TAU * f64::from(k) / f64::from(n), range_cells)).collect();
        Self { rays }
    }

    /// The offsets (row, col) of ray `k`, nearest first.
    pub fn ray(&self, k: usize) -> &[(i32, i32)] {
        &self.rays[k]
    }

    /// Every ray.
    pub fn rays(&self) -> &[Vec<(i32, i32)>] {
        &self.rays
    }

    /// Visit the cells a scan from `pos` on `grid` reaches: each ray goes on
    /// through free cells and stops after the first cell that is not free
    /// (which is visited) or at the map's edge. `pos` itself is visited
    /// first; a cell crossed by several rays is visited once per ray.
    pub fn cast(&self, grid: &Grid, pos: CellPos, mut visit: impl FnMut(usize)) {
        let (w, h) = (i64::from(grid.width()), i64::from(grid.height()));
        let (r0, c0) = (i64::from(pos.row), i64::from(pos.col));
        if r0 >= h || c0 >= w {
            return;
        }
        let cells = grid.cells();
        visit((r0 * w + c0) as usize);
        for ray in &self.rays {
            for &(dr, dc) in ray {
                let (r, c) = (r0 + i64::from(dr), c0 + i64::from(dc));
                if r < 0 || c < 0 || r >= h || c >= w {
                    break;
                }
                let i = (r * w + c) as usize;
                visit(i);
                if cells[i] != Cell::Free {
                    break;
                }
            }
        }
    }
}

/// Cells crossed by a ray from (0.5, 0.5) in direction `angle` (x = column,
/// y = row) up to `range` cells, excluding the start cell.
pub fn ray_cells(angle: f64, range: f64) -> Vec<(i32, i32)> {
    let (dx, dy) = (angle.cos(), angle.sin());
    let (mut col, mut row) = (0i32, 0i32);
    let step_c = if dx > 0.0 { 1 } else { -1 };
    let step_r = if dy > 0.0 { 1 } else { -1 };
    let t_delta_x = if dx.abs() < 1e-12 { f64::INFINITY } else { 1.0 / dx.abs() };
    let t_delta_y = if dy.abs() < 1e-12 { f64::INFINITY } else { 1.0 / dy.abs() };
    let mut t_max_x = if dx.abs() < 1e-12 { f64::INFINITY } else { 0.5 * t_delta_x };
    let mut t_max_y = if dy.abs() < 1e-12 { f64::INFINITY } else { 0.5 * t_delta_y };
    let mut out = Vec::new();
    loop {
        let t = if t_max_x < t_max_y {
            let t = t_max_x;
            t_max_x += t_delta_x;
            col += step_c;
            t
        } else {
            let t = t_max_y;
            t_max_y += t_delta_y;
            row += step_r;
            t
        };
        if t > range {
            break;
        }
        out.push((row, col));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_rays_are_straight_and_bounded() {
        let l = RayTable::new(5.0, 4);
        // range 5 cells: entry distances 0.5, 1.5, 2.5, 3.5, 4.5
        assert_eq!(l.ray(0), &[(0, 1), (0, 2), (0, 3), (0, 4), (0, 5)]);
        assert_eq!(l.ray(1), &[(1, 0), (2, 0), (3, 0), (4, 0), (5, 0)]);
    }

    #[test]
    fn diagonal_ray_by_hand() {
        // 40° from (0.5,0.5): crosses x=1 at t=0.653, y=1 at 0.778, x=2 at
        // 1.958, y=2 at 2.333, x=3 at 3.264 (beyond a 3-cell range).
        let cells = ray_cells(40f64.to_radians(), 3.0);
        assert_eq!(cells, vec![(0, 1), (1, 1), (1, 2), (2, 2)]);
        // a shallow ray: tan = 0.25 from (0.5,0.5) crosses row 1 at x = 2.5
        let cells = ray_cells(0.25f64.atan(), 4.0);
        assert_eq!(cells, vec![(0, 1), (0, 2), (1, 2), (1, 3), (1, 4)]);
    }

    #[test]
    fn cast_stops_after_the_first_non_free_cell() {
        let g = Grid::from_ascii("..#.\n", 0.2).unwrap();
        let mut seen = Vec::new();
        RayTable::new(10.0, 4).cast(&g, CellPos::new(0, 0), |i| seen.push(i));
        assert_eq!(seen, vec![0, 1, 2], "the wall is seen, the cell behind it is not");
    }
}
