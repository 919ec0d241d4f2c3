//! A ground-truth world: the grid a robot explores plus the frame of the file
//! it came from, so start cells given in the file's own pixels can be mapped.

use p2x_core::{Cell, CellPos, Grid};

/// Every world format p2x reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WorldFormat {
    /// P² Explore PNG: gray > 200 free, < 10 occupied, else unknown; 0.2 m.
    P2Explore,
    /// IPA room-segmentation PNG: gray ≥ 250 free, else occupied; 0.05 m.
    Ipa,
    /// HouseExpo JSON: free-space polygon in metres.
    HouseExpo,
    /// Raster-to-Vector text: walls and doors in pixels.
    R2v,
    /// ROS map_server YAML plus PGM/PNG image.
    RosYaml,
    /// A bare PGM, read with ROS map_server defaults (0.05 m, thresholds 0.65/0.196).
    Pgm,
}

impl WorldFormat {
    /// The name used on the command line and in manifests.
    pub fn name(self) -> &'static str {
        match self {
            Self::P2Explore => "p2explore",
            Self::Ipa => "ipa",
            Self::HouseExpo => "houseexpo",
            Self::R2v => "r2v",
            Self::RosYaml => "ros",
            Self::Pgm => "pgm",
        }
    }
    /// Parse a format name (as printed by [`WorldFormat::name`]).
    pub fn parse(text: &str) -> Option<Self> {
        [Self::P2Explore, Self::Ipa, Self::HouseExpo, Self::R2v, Self::RosYaml, Self::Pgm]
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(text.trim()))
    }
}

/// A loaded world.
#[derive(Debug, Clone)]
pub struct World {
    /// Name (file stem or generator description).
    pub name: String,
    /// Format it was read from (`None` for generated worlds).
    pub format: Option<WorldFormat>,
    /// Ground truth at the requested resolution, with a one-cell unknown border.
    pub grid: Grid,
    /// Metres per pixel of the source file (1 for metric vector formats).
    pub native_m_per_px: f64,
    /// World position (m) of the corner of source pixel (0, 0), in the grid frame.
    pub native_origin_m: (f64, f64),
}

impl World {
    /// A world from a grid; pixels of the source are the grid's own cells.
    pub fn from_grid(name: impl Into<String>, grid: Grid) -> Self {
        let (res, origin) = (grid.resolution_m(), grid.origin_m());
        let grid = pad_unknown(&grid, 1);
        Self { name: name.into(), format: None, native_m_per_px: res, native_origin_m: origin, grid }
    }

    /// The grid cell under a source pixel (row, col), `None` outside.
    pub fn native_to_cell(&self, row: f64, col: f64) -> Option<CellPos> {
        let x = self.native_origin_m.0 + (col + 0.5) * self.native_m_per_px;
        let y = self.native_origin_m.1 + (row + 0.5) * self.native_m_per_px;
        self.grid.world_to_cell(x, y)
    }

    /// The source pixel (row, col) at the centre of a grid cell.
    pub fn cell_to_native(&self, pos: CellPos) -> (f64, f64) {
        let (x, y) = self.grid.cell_to_world(pos);
        (
            (y - self.native_origin_m.1) / self.native_m_per_px - 0.5,
            (x - self.native_origin_m.0) / self.native_m_per_px - 0.5,
        )
    }
}

/// A copy of `grid` with `border` unknown cells on every side (origin moved so
/// world coordinates of existing cells are unchanged).
pub fn pad_unknown(grid: &Grid, border: u32) -> Grid {
    let (w, h) = (grid.width() + 2 * border, grid.height() + 2 * border);
    let mut cells = vec![Cell::Unknown; w as usize * h as usize];
    for r in 0..grid.height() {
        let src = &grid.cells()[(r * grid.width()) as usize..((r + 1) * grid.width()) as usize];
        let start = ((r + border) * w + border) as usize;
        cells[start..start + src.len()].copy_from_slice(src);
    }
    let res = grid.resolution_m();
    #[allow(clippy::expect_used)]
    let mut out = Grid::from_cells(w, h, res, cells).expect("padded size is consistent");
    let (ox, oy) = grid.origin_m();
    out.set_origin_m((ox - border as f64 * res, oy - border as f64 * res));
    out
}

/// Resample a grid to `target_res_m` so that walls survive: a coarse cell with
/// any occupied source cell is occupied; otherwise it is free when at least
/// half its source cells are free, else unknown. Upsampling takes the nearest
/// source cell.
pub fn resample(grid: &Grid, target_res_m: f64) -> Grid {
    let src_res = grid.resolution_m();
    if (src_res - target_res_m).abs() < 1e-9 {
        return grid.clone();
    }
    let scale = target_res_m / src_res; // source cells per target cell
    let w = ((grid.width() as f64 / scale).ceil() as u32).max(1);
    let h = ((grid.height() as f64 / scale).ceil() as u32).max(1);
    let mut cells = Vec::with_capacity(w as usize * h as usize);
    for r in 0..h {
        let r0 = ((r as f64 * scale).floor() as u32).min(grid.height() - 1);
        let r1 = (((r + 1) as f64 * scale).ceil() as u32).clamp(r0 + 1, grid.height());
        for c in 0..w {
            let c0 = ((c as f64 * scale).floor() as u32).min(grid.width() - 1);
            let c1 = (((c + 1) as f64 * scale).ceil() as u32).clamp(c0 + 1, grid.width());
            let (mut free, mut occ, mut total) = (0u32, 0u32, 0u32);
            for rr in r0..r1 {
                for cc in c0..c1 {
                    match grid.cells()[(rr * grid.width() + cc) as usize] {
                        Cell::Free => free += 1,
                        Cell::Occupied => occ += 1,
                        Cell::Unknown => {}
                    }
                    total += 1;
                }
            }
            cells.push(if occ > 0 {
                Cell::Occupied
            } else if free * 2 >= total {
                Cell::Free
            } else {
                Cell::Unknown
            });
        }
    }
    #[allow(clippy::expect_used)]
    let mut out = Grid::from_cells(w, h, target_res_m, cells).expect("resampled size is consistent");
    out.set_origin_m(grid.origin_m());
    out
}

/// Occupied cells with no free 8-neighbour become unknown (outside the
/// building): walls keep the cells that face a room, the rest of a solid
/// exterior reads as outside, as in P² Explore's maps.
pub fn exterior_to_unknown(grid: &mut Grid) {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let snapshot = grid.clone();
    for r in 0..h {
        for c in 0..w {
            if snapshot.get_signed(r, c) != Cell::Occupied {
                continue;
            }
            let near_free = (-1..=1).any(|dr| (-1..=1).any(|dc| snapshot.get_signed(r + dr, c + dc) == Cell::Free));
            if !near_free {
                grid.cells_mut()[(r * w + c) as usize] = Cell::Unknown;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thin_walls_survive_downsampling() {
        // a 1-cell wall at 0.05 m becomes a wall at 0.2 m
        let mut text = String::new();
        for _ in 0..8 {
            text.push_str(".....#..\n");
        }
        let g = Grid::from_ascii(&text, 0.05).unwrap();
        let r = resample(&g, 0.2);
        assert_eq!((r.width(), r.height()), (2, 2));
        assert_eq!(r.to_ascii(), ".#\n.#\n");
    }

    #[test]
    fn padding_keeps_world_frame() {
        let g = Grid::from_ascii("..\n.#\n", 0.2).unwrap();
        let w = World::from_grid("t", g.clone());
        assert_eq!((w.grid.width(), w.grid.height()), (4, 4));
        let cell = w.native_to_cell(1.0, 1.0).unwrap();
        assert_eq!(w.grid.get(cell), Some(Cell::Occupied));
        let (r, c) = w.cell_to_native(cell);
        assert!((r - 1.0).abs() < 1e-9 && (c - 1.0).abs() < 1e-9);
        assert_eq!(w.grid.get(CellPos::new(0, 0)), Some(Cell::Unknown));
    }
}
