//! A grid as wire tiles: [`MapFrame`] from a [`Grid`], one tile's states,
//! and tile states back to cells.

use p2x_core::{Cell, Grid};
use p2x_protocol::msg::{pack_cells, MapFrame, WireState, TILE_CELLS};

/// The frame of `grid`.
pub fn frame_of(grid: &Grid) -> MapFrame {
    let (ox, oy) = grid.origin_m();
    MapFrame {
        width: grid.width(),
        height: grid.height(),
        resolution_m: grid.resolution_m(),
        origin_x_m: ox,
        origin_y_m: oy,
    }
}

/// Wire state of a cell.
pub fn to_wire(c: Cell) -> WireState {
    match c {
        Cell::Unknown => WireState::Unknown,
        Cell::Free => WireState::Free,
        Cell::Occupied => WireState::Occupied,
    }
}

/// Cell of a wire state.
pub fn from_wire(s: WireState) -> Cell {
    match s {
        WireState::Unknown => Cell::Unknown,
        WireState::Free => Cell::Free,
        WireState::Occupied => Cell::Occupied,
    }
}

/// Cells of tile (`tx`, `ty`) of `grid`, row-major.
pub fn tile_cells(grid: &Grid, tx: u32, ty: u32) -> Vec<Cell> {
    let (w, h) = frame_of(grid).tile_size(tx, ty);
    let (r0, c0) = (ty * TILE_CELLS, tx * TILE_CELLS);
    let mut out = Vec::with_capacity((w * h) as usize);
    for r in r0..r0 + h {
        let start = (r * grid.width() + c0) as usize;
        out.extend_from_slice(&grid.cells()[start..start + w as usize]);
    }
    out
}

/// Tile (`tx`, `ty`) of `grid` packed for the wire.
pub fn pack_tile(grid: &Grid, tx: u32, ty: u32) -> Vec<u8> {
    let states: Vec<WireState> = tile_cells(grid, tx, ty).into_iter().map(to_wire).collect();
    pack_cells(&states)
}

/// Tiles (tx, ty) that a square of half-side `radius` cells around
/// (`row`, `col`) touches.
pub fn tiles_around(frame: &MapFrame, row: u32, col: u32, radius: u32) -> impl Iterator<Item = (u32, u32)> {
    let (tiles_x, tiles_y) = frame.tiles();
    let tx0 = col.saturating_sub(radius) / TILE_CELLS;
    let ty0 = row.saturating_sub(radius) / TILE_CELLS;
    let tx1 = ((col + radius) / TILE_CELLS).min(tiles_x.saturating_sub(1));
    let ty1 = ((row + radius) / TILE_CELLS).min(tiles_y.saturating_sub(1));
    (ty0..=ty1).flat_map(move |ty| (tx0..=tx1).map(move |tx| (tx, ty)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_protocol::msg::unpack_cells;

    #[test]
    fn a_tile_round_trips_through_the_wire() {
        let g = Grid::from_ascii(&format!("{}\n{}", "#.?".repeat(30), ".".repeat(90)), 0.2).unwrap();
        let frame = frame_of(&g);
        assert_eq!(frame.tiles(), (2, 1));
        assert_eq!(frame.tile_size(1, 0), (26, 2));
        let packed = pack_tile(&g, 1, 0);
        let cells: Vec<Cell> = unpack_cells(&packed, 52).unwrap().into_iter().map(from_wire).collect();
        assert_eq!(cells, tile_cells(&g, 1, 0));
        assert_eq!(cells[0], g.cells()[64]);
        assert_eq!(tiles_around(&frame, 1, 63, 2).collect::<Vec<_>>(), vec![(0, 0), (1, 0)]);
    }
}
