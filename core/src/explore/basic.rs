//! The frontier strategies that need no tour: the nearest cluster
//! ([`Nearest`]) and the next best view ([`Nbv`]).

use crate::grid::{Cell, CellPos, Grid};
use crate::plan::{Candidates, Strategy};

/// The frontier cluster with the smallest path cost.
#[derive(Debug, Default, Clone)]
pub struct Nearest;

impl Strategy for Nearest {
    fn name(&self) -> &'static str {
        "nearest"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        (0..c.clusters.len()).min_by_key(|&k| (c.robot_cost[k], k))
    }
    fn nearest_only(&self) -> Option<usize> {
        Some(1)
    }
}

/// Next best view after Umari & Mukhopadhyay (2017), as P² Explore uses it.
///
/// `utility(f) = gain_weight_per_m2 · IG(f) − C_N(f)`, where `IG(f)` is the
/// unknown area (m²) within `sensor_range_m` of the frontier representative
/// (counted whether or not it is visible from there) and `C_N` the path
/// length (m) on the known map. The frontier with the highest utility wins.
#[derive(Debug, Clone)]
pub struct Nbv {
    /// Radius (m) of the disc in which unknown cells count as gain.
    pub sensor_range_m: f64,
    /// Metres of path one square metre of unknown area is worth.
    pub gain_weight_per_m2: f64,
}

impl Default for Nbv {
    fn default() -> Self {
        Self { sensor_range_m: 12.0, gain_weight_per_m2: 0.1 }
    }
}

/// Counts of unknown cells per row prefix, for fast disc sums.
pub struct UnknownCounter {
    width: usize,
    height: usize,
    prefix: Vec<u32>,
}

impl UnknownCounter {
    /// Build the per-row prefix sums of cells equal to `target` (one pass).
    pub fn new(grid: &Grid, target: Cell) -> Self {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let mut prefix = vec![0u32; (w + 1) * h];
        for r in 0..h {
            let row = &grid.cells()[r * w..(r + 1) * w];
            let out = &mut prefix[r * (w + 1)..(r + 1) * (w + 1)];
            for c in 0..w {
                out[c + 1] = out[c] + u32::from(row[c] == target);
            }
        }
        Self { width: w, height: h, prefix }
    }

    /// Target cells within `radius` cells of `centre` (cells outside the grid
    /// not counted).
    pub fn disc(&self, centre: CellPos, radius: f64) -> u64 {
        let r = radius.floor() as i64;
        let (cr, cc) = (centre.row as i64, centre.col as i64);
        let mut total = 0u64;
        for dr in -r..=r {
            let row = cr + dr;
            if row < 0 || row >= self.height as i64 {
                continue;
            }
            let half = (radius * radius - (dr * dr) as f64).max(0.0).sqrt().floor() as i64;
            let lo = (cc - half).max(0) as usize;
            let hi = ((cc + half + 1).min(self.width as i64)).max(0) as usize;
            if lo < hi {
                let base = row as usize * (self.width + 1);
                total += (self.prefix[base + hi] - self.prefix[base + lo]) as u64;
            }
        }
        total
    }
}

impl Nbv {
    /// Utility of every candidate cluster, in metres.
    pub fn utilities(&self, c: &Candidates<'_>, unknown: &UnknownCounter) -> Vec<f64> {
        let res = c.map.resolution_m();
        let radius_cells = self.sensor_range_m / res;
        (0..c.clusters.len())
            .map(|k| {
                let gain_m2 = unknown.disc(c.clusters[k].representative, radius_cells) as f64 * res * res;
                self.gain_weight_per_m2 * gain_m2 - c.robot_cost_m(k)
            })
            .collect()
    }
}

impl Strategy for Nbv {
    fn name(&self) -> &'static str {
        "nbv"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        let unknown = UnknownCounter::new(c.map, Cell::Unknown);
        let u = self.utilities(c, &unknown);
        (0..u.len()).max_by(|&a, &b| u[a].total_cmp(&u[b]).then(b.cmp(&a)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{BlacklistDisc, FrontierParams};

    // Robot at (3,1). Two frontiers: a near dead-end pocket on the left
    // column top, and a wide-open unknown area on the far right.
    const MAP: &str = "
        #??#########
        #.........??
        #.........??
        #.........??
        ############";

    #[test]
    fn nearest_picks_the_cheapest() {
        let g = Grid::from_ascii(MAP, 0.2).unwrap();
        let c = Candidates::prepare(&g, CellPos::new(3, 1), &[], &FrontierParams::default(), 0);
        assert_eq!(c.clusters.len(), 2);
        let k = Nearest.choose(&c).unwrap();
        let rep = c.clusters[k].representative;
        assert!(rep.row == 1 && rep.col <= 3, "the pocket at the top left, got {rep:?}");
    }

    #[test]
    fn nbv_prefers_gain() {
        let g = Grid::from_ascii(MAP, 0.2).unwrap();
        let c = Candidates::prepare(&g, CellPos::new(3, 1), &[], &FrontierParams::default(), 0);
        let mut nbv = Nbv { sensor_range_m: 1.0, gain_weight_per_m2: 100.0 };
        let k = nbv.choose(&c).unwrap();
        assert!(c.clusters[k].representative.col >= 8, "{:?}", c.clusters[k]);
    }

    #[test]
    fn blacklist_and_unreachable_are_excluded() {
        let g = Grid::from_ascii("?..#..?\n", 0.2).unwrap();
        let c = Candidates::prepare(&g, CellPos::new(0, 1), &[], &FrontierParams::default(), 0);
        assert_eq!((c.clusters.len(), c.unreachable_clusters), (1, 1));
        let bl = [BlacklistDisc { centre: CellPos::new(0, 1), radius_cells: 1.5 }];
        let c = Candidates::prepare(&g, CellPos::new(0, 1), &bl, &FrontierParams::default(), 0);
        assert_eq!(c.clusters.len(), 0);
        assert!(Nearest.choose(&c).is_none());
    }

    #[test]
    fn unknown_disc_counts() {
        let g = Grid::from_ascii("???\n???\n???\n", 1.0).unwrap();
        let u = UnknownCounter::new(&g, Cell::Unknown);
        assert_eq!(u.disc(CellPos::new(1, 1), 1.0), 5);
        assert_eq!(u.disc(CellPos::new(1, 1), 1.5), 9);
        assert_eq!(u.disc(CellPos::new(0, 0), 0.0), 1);
    }
}
