//! Occupancy grid: three cell states, a resolution and a world origin.

pub mod frames;
pub mod merge;
pub mod raster;
pub mod rays;
pub mod scan;

use thiserror::Error;

/// The 8 neighbour offsets (row, col).
pub const NEIGHBOURS_8: [(i64, i64); 8] = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];

/// State of one grid cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum Cell {
    /// Not yet observed (or outside the building).
    #[default]
    Unknown = 0,
    /// Observed traversable space.
    Free = 1,
    /// Observed obstacle.
    Occupied = 2,
}

/// A cell position: row (down) and column (right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CellPos {
    /// Row index, growing downwards.
    pub row: u32,
    /// Column index, growing rightwards.
    pub col: u32,
}

impl CellPos {
    /// A cell position from row and column.
    pub const fn new(row: u32, col: u32) -> Self {
        Self { row, col }
    }
}

/// Errors building or addressing a grid.
#[derive(Debug, Error, PartialEq)]
pub enum GridError {
    /// The cell vector does not match `width * height`.
    #[error("grid of {width}x{height} needs {expected} cells, got {got}")]
    SizeMismatch {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// `width * height`.
        expected: usize,
        /// Cells supplied.
        got: usize,
    },
    /// Resolution is not a positive finite number.
    #[error("resolution must be positive and finite, got {0} m/cell")]
    BadResolution(f64),
    /// A grid with no cells.
    #[error("grid must have at least one row and one column")]
    Empty,
}

/// A row-major occupancy grid with a metric frame.
///
/// The world position of the *corner* of cell (0, 0) is `origin_m`; x grows
/// with the column and y with the row (image convention), so cell centres are
/// at `origin + (col + 0.5, row + 0.5) * resolution`.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    width: u32,
    height: u32,
    resolution_m: f64,
    origin_m: (f64, f64),
    cells: Vec<Cell>,
}

impl Grid {
    /// A grid filled with `fill`.
    pub fn filled(width: u32, height: u32, resolution_m: f64, fill: Cell) -> Result<Self, GridError> {
        Self::from_cells(width, height, resolution_m, vec![fill; width as usize * height as usize])
    }

    /// A grid from row-major cells.
    pub fn from_cells(width: u32, height: u32, resolution_m: f64, cells: Vec<Cell>) -> Result<Self, GridError> {
        if width == 0 || height == 0 {
            return Err(GridError::Empty);
        }
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::BadResolution(resolution_m));
        }
        let expected = width as usize * height as usize;
        if cells.len() != expected {
            return Err(GridError::SizeMismatch { width, height, expected, got: cells.len() });
        }
        Ok(Self { width, height, resolution_m, origin_m: (0.0, 0.0), cells })
    }

    /// Parse an ASCII picture: `.` free, `#` occupied, `?` unknown (one row per line).
    ///
    /// Meant for tests and examples; every line must have the same length.
    pub fn from_ascii(text: &str, resolution_m: f64) -> Result<Self, GridError> {
        let rows: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        let width = rows.first().map_or(0, |r| r.chars().count()) as u32;
        let mut cells = Vec::with_capacity(width as usize * rows.len());
        for row in &rows {
            for ch in row.chars() {
                cells.push(match ch {
                    '#' => Cell::Occupied,
                    '?' => Cell::Unknown,
                    _ => Cell::Free,
                });
            }
        }
        Self::from_cells(width, rows.len() as u32, resolution_m, cells)
    }

    /// Columns.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }
    /// Whether the grid has no cells (never true for a constructed grid).
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
    /// Metres per cell side.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }
    /// World position of the corner of cell (0, 0).
    pub fn origin_m(&self) -> (f64, f64) {
        self.origin_m
    }
    /// Set the world position of the corner of cell (0, 0).
    pub fn set_origin_m(&mut self, origin_m: (f64, f64)) {
        self.origin_m = origin_m;
    }
    /// All cells, row-major.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }
    /// All cells, row-major, mutable.
    pub fn cells_mut(&mut self) -> &mut [Cell] {
        &mut self.cells
    }

    /// Linear index of a position (no bounds check beyond debug).
    pub fn index(&self, pos: CellPos) -> usize {
        pos.row as usize * self.width as usize + pos.col as usize
    }
    /// Position of a linear index.
    pub fn pos(&self, index: usize) -> CellPos {
        CellPos::new((index / self.width as usize) as u32, (index % self.width as usize) as u32)
    }
    /// Whether a signed (row, col) lies inside the grid.
    pub fn contains(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && row < self.height as i64 && col < self.width as i64
    }
    /// The cell at a position, `None` outside.
    pub fn get(&self, pos: CellPos) -> Option<Cell> {
        (pos.row < self.height && pos.col < self.width).then(|| self.cells[self.index(pos)])
    }
    /// The cell at a signed (row, col); outside the grid reads as unknown.
    pub fn get_signed(&self, row: i64, col: i64) -> Cell {
        if self.contains(row, col) {
            self.cells[row as usize * self.width as usize + col as usize]
        } else {
            Cell::Unknown
        }
    }
    /// Overwrite one cell; positions outside are ignored and reported as `false`.
    pub fn set(&mut self, pos: CellPos, cell: Cell) -> bool {
        if pos.row < self.height && pos.col < self.width {
            let i = self.index(pos);
            self.cells[i] = cell;
            true
        } else {
            false
        }
    }

    /// World coordinates (m) of a cell centre.
    pub fn cell_to_world(&self, pos: CellPos) -> (f64, f64) {
        (
            self.origin_m.0 + (pos.col as f64 + 0.5) * self.resolution_m,
            self.origin_m.1 + (pos.row as f64 + 0.5) * self.resolution_m,
        )
    }
    /// The cell containing a world point, `None` outside the grid.
    pub fn world_to_cell(&self, x_m: f64, y_m: f64) -> Option<CellPos> {
        let col = ((x_m - self.origin_m.0) / self.resolution_m).floor();
        let row = ((y_m - self.origin_m.1) / self.resolution_m).floor();
        (row.is_finite() && col.is_finite() && self.contains(row as i64, col as i64))
            .then(|| CellPos::new(row as u32, col as u32))
    }

    /// Number of cells in a given state.
    pub fn count(&self, cell: Cell) -> usize {
        self.cells.iter().filter(|&&c| c == cell).count()
    }

    /// Render as ASCII (`.`, `#`, `?`), the inverse of [`Grid::from_ascii`].
    pub fn to_ascii(&self) -> String {
        let mut out = String::with_capacity(self.cells.len() + self.height as usize);
        for row in self.cells.chunks(self.width as usize) {
            out.extend(row.iter().map(|c| match c {
                Cell::Free => '.',
                Cell::Occupied => '#',
                Cell::Unknown => '?',
            }));
            out.push('\n');
        }
        out
    }

    /// A copy in which every free cell within `radius_m` of an occupied cell
    /// becomes occupied (robot footprint). A radius of 0 returns a copy.
    pub fn inflated(&self, radius_m: f64) -> Grid {
        let r = (radius_m / self.resolution_m).ceil() as i64;
        let mut out = self.clone();
        if r <= 0 {
            return out;
        }
        let r2 = (radius_m / self.resolution_m).powi(2);
        let offsets: Vec<(i64, i64)> = (-r..=r)
            .flat_map(|dr| (-r..=r).map(move |dc| (dr, dc)))
            .filter(|&(dr, dc)| (dr * dr + dc * dc) as f64 <= r2 + 1e-9)
            .collect();
        for (i, &c) in self.cells.iter().enumerate() {
            if c != Cell::Occupied {
                continue;
            }
            let p = self.pos(i);
            for &(dr, dc) in &offsets {
                let (rr, cc) = (p.row as i64 + dr, p.col as i64 + dc);
                if self.contains(rr, cc) {
                    let j = rr as usize * self.width as usize + cc as usize;
                    if out.cells[j] == Cell::Free {
                        out.cells[j] = Cell::Occupied;
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_round_trip_and_frames() {
        let g = Grid::from_ascii("..#\n?.#\n", 0.2).unwrap();
        assert_eq!((g.width(), g.height()), (3, 2));
        assert_eq!(g.get(CellPos::new(0, 2)), Some(Cell::Occupied));
        assert_eq!(g.get(CellPos::new(1, 0)), Some(Cell::Unknown));
        assert_eq!(g.to_ascii(), "..#\n?.#\n");
        let (x, y) = g.cell_to_world(CellPos::new(1, 2));
        assert!((x - 0.5).abs() < 1e-12 && (y - 0.3).abs() < 1e-12);
        assert_eq!(g.world_to_cell(x, y), Some(CellPos::new(1, 2)));
        assert_eq!(g.world_to_cell(-0.01, 0.0), None);
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(matches!(Grid::from_cells(2, 2, 0.2, vec![]), Err(GridError::SizeMismatch { .. })));
        assert_eq!(Grid::filled(0, 2, 0.2, Cell::Free), Err(GridError::Empty));
        assert_eq!(Grid::filled(2, 2, 0.0, Cell::Free), Err(GridError::BadResolution(0.0)));
    }

    #[test]
    fn inflation_grows_walls_by_radius() {
        let g = Grid::from_ascii(".....\n.....\n..#..\n.....\n.....\n", 1.0).unwrap();
        assert_eq!(g.inflated(0.0), g);
        let i = g.inflated(1.0);
        assert_eq!(i.to_ascii(), ".....\n..#..\n.###.\n..#..\n.....\n");
    }
}
