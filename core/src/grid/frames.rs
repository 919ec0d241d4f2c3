//! Frames with `nalgebra`: the map's origin, sensor and robot poses as
//! [`Isometry2`], and the yaw of a ROS pose's [`UnitQuaternion`].
//!
//! The world frame is the fleet's map frame: x grows with the grid's
//! column and y with its row (see [`Grid`]), the map origin is the world
//! pose of cell (0, 0)'s corner. A ROS 2 `OccupancyGrid` in this frame has
//! its rows in the grid's order, with no flip.

use nalgebra::{Isometry2, Point2, UnitQuaternion, Vector2, Vector3};

use crate::grid::{CellPos, Grid};

/// A planar pose: `x_m`, `y_m` and a heading counter-clockwise from +x.
pub fn pose(x_m: f64, y_m: f64, yaw_rad: f64) -> Isometry2<f64> {
    Isometry2::new(Vector2::new(x_m, y_m), yaw_rad)
}

/// The heading of a planar pose (rad, in (−π, π]).
pub fn yaw_of(pose: &Isometry2<f64>) -> f64 {
    pose.rotation.angle()
}

/// The yaw (rotation about +z) of a 3-D orientation, as a ROS pose carries it.
pub fn yaw_of_quaternion(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().2
}

/// The orientation of a planar heading, for a ROS pose.
pub fn quaternion_of_yaw(yaw_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
}

/// Where a grid lies in the world: the pose of cell (0, 0)'s corner and the cell side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapGeometry {
    /// World pose of the corner of cell (0, 0) (the grid's axes along its x and y).
    pub origin: Isometry2<f64>,
    /// Cell side (m).
    pub resolution_m: f64,
    /// Cells across.
    pub width: u32,
    /// Cells down.
    pub height: u32,
}

impl MapGeometry {
    /// The geometry of `grid` (its origin unrotated, as grids are).
    pub fn of(grid: &Grid) -> Self {
        let (x, y) = grid.origin_m();
        Self { origin: pose(x, y, 0.0), resolution_m: grid.resolution_m(), width: grid.width(), height: grid.height() }
    }

    /// World position of a cell's centre.
    pub fn cell_centre(&self, cell: CellPos) -> Point2<f64> {
        let r = self.resolution_m;
        self.origin * Point2::new((cell.col as f64 + 0.5) * r, (cell.row as f64 + 0.5) * r)
    }

    /// The cell holding a world point, `None` outside the grid (or for a non-finite point).
    pub fn cell_of(&self, world: &Point2<f64>) -> Option<CellPos> {
        let local = self.origin.inverse_transform_point(world);
        let col = (local.x / self.resolution_m).floor();
        let row = (local.y / self.resolution_m).floor();
        let inside = col.is_finite()
            && row.is_finite()
            && col >= 0.0
            && row >= 0.0
            && col < f64::from(self.width)
            && row < f64::from(self.height);
        inside.then(|| CellPos::new(row as u32, col as u32))
    }

    /// The world pose of a robot standing on `cell` facing `yaw_rad`.
    pub fn robot_pose(&self, cell: CellPos, yaw_rad: f64) -> Isometry2<f64> {
        let c = self.cell_centre(cell);
        pose(c.x, c.y, yaw_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_world_points_agree_with_the_grid() {
        let mut g = Grid::from_ascii("....\n....\n....\n", 0.5).unwrap();
        g.set_origin_m((2.0, -1.0));
        let geo = MapGeometry::of(&g);
        for row in 0..3 {
            for col in 0..4 {
                let cell = CellPos::new(row, col);
                let p = geo.cell_centre(cell);
                let (x, y) = g.cell_to_world(cell);
                assert!((p.x - x).abs() < 1e-9 && (p.y - y).abs() < 1e-9);
                assert_eq!(geo.cell_of(&p), Some(cell));
                assert_eq!(g.world_to_cell(p.x, p.y), Some(cell));
            }
        }
        assert_eq!(geo.cell_of(&Point2::new(1.99, 0.0)), None);
        assert_eq!(geo.cell_of(&Point2::new(f64::NAN, 0.0)), None);
    }

    #[test]
    fn a_ros_quaternion_gives_back_its_yaw() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 2.5] {
            let q = quaternion_of_yaw(yaw);
            assert!((yaw_of_quaternion(&q) - yaw).abs() < 1e-12);
            assert!((yaw_of(&pose(1.0, 2.0, yaw)) - yaw).abs() < 1e-12);
        }
        // a pose tilted a little out of the plane keeps its heading
        let tilted = UnitQuaternion::from_euler_angles(0.05, -0.03, 1.2);
        assert!((yaw_of_quaternion(&tilted) - 1.2).abs() < 1e-9);
    }
}
