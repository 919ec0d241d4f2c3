//! Simulated 2-D LiDAR: rays from the centre of the robot's cell, traversed
//! cell by cell (Amanatides–Woo); every cell a ray passes within range is
//! seen, and a ray stops after the first non-free ground-truth cell. Non-free
//! ground truth (walls, furniture, outside) is observed as occupied.

use p2x_core::grid::rays::RayTable;
use p2x_core::{Cell, CellPos, Grid};

/// LiDAR settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarConfig {
    /// Maximum range (m).
    pub range_m: f64,
    /// Rays per revolution, evenly spaced.
    pub rays: u32,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self { range_m: 12.0, rays: 360 }
    }
}

/// Precomputed cell offsets of every ray for one grid resolution.
#[derive(Debug, Clone)]
pub struct Lidar {
    table: RayTable,
}

impl Lidar {
    /// Ray tables for `config` on cells of `resolution_m`.
    pub fn new(config: LidarConfig, resolution_m: f64) -> Self {
        Self { table: RayTable::new(config.range_m / resolution_m, config.rays) }
    }

    /// The offsets (row, col) of one ray, nearest first.
    pub fn ray(&self, k: usize) -> &[(i32, i32)] {
        self.table.ray(k)
    }

    /// Scan from `pos`: write what the rays see into `observed` (same size as
    /// `truth`). Returns how many free cells changed from unknown.
    pub fn scan(&self, truth: &Grid, observed: &mut Grid, pos: CellPos) -> usize {
        let t = truth.cells();
        let o = observed.cells_mut();
        let mut new = 0;
        self.table.cast(truth, pos, |i| {
            let v = if t[i] == Cell::Free { Cell::Free } else { Cell::Occupied };
            if o[i] == Cell::Unknown && v == Cell::Free {
                new += 1;
            }
            o[i] = v;
        });
        new
    }

    /// The linear indices of the cells one scan from `pos` sees (each once).
    pub fn visible(&self, truth: &Grid, pos: CellPos, out: &mut Vec<u32>, stamp: &mut [u32], mark: u32) {
        self.table.cast(truth, pos, |i| {
            if stamp[i] != mark {
                stamp[i] = mark;
                out.push(i as u32);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scan_stops_at_walls_and_marks_them() {
        let truth = Grid::from_ascii(
            "
            .........
            ....#....
            .........",
            0.2,
        )
        .unwrap();
        let mut obs = Grid::filled(9, 3, 0.2, Cell::Unknown).unwrap();
        let l = Lidar::new(LidarConfig { range_m: 1.0, rays: 360 }, 0.2);
        let new = l.scan(&truth, &mut obs, CellPos::new(1, 1));
        assert!(new > 0);
        assert_eq!(obs.get(CellPos::new(1, 4)), Some(Cell::Occupied));
        assert_eq!(obs.get(CellPos::new(1, 5)), Some(Cell::Unknown), "behind the wall stays unknown");
        assert_eq!(obs.get(CellPos::new(1, 3)), Some(Cell::Free));
        // out of range (6 cells away) stays unknown
        assert_eq!(obs.get(CellPos::new(1, 8)), Some(Cell::Unknown));
        // outside-the-building ground truth is seen as occupied
        let truth = Grid::from_ascii("..?\n", 0.2).unwrap();
        let mut obs = Grid::filled(3, 1, 0.2, Cell::Unknown).unwrap();
        l.scan(&truth, &mut obs, CellPos::new(0, 0));
        assert_eq!(obs.to_ascii(), "..#\n");
    }
}
