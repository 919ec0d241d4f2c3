//! A window's coarse surroundings, the second input of a context model, and
//! the model inputs laid end to end (window, then context).

use super::{cell_code, window, PredictError, Predicted, Predictor};
use crate::grid::{CellPos, Grid};

/// Cells of the fine map per side of a context cell: a context cell is 4 × 4
/// map cells (0.8 m at 0.2 m).
pub const CONTEXT_FACTOR: u32 = 4;

/// The coarse surroundings of the `window`×`window` window of `grid` centred
/// on `centre`: `size`×`size` context cells of `factor`×`factor` map cells
/// each (row-major codes), concentric with the window, so that the window is
/// the middle `window / factor` context cells. A context cell takes the
/// highest code of its map cells (occupied over free over unknown: a wall
/// one cell thick survives); outside the grid is unknown.
///
/// `None` when the window is not a whole number of context cells or does
/// not sit in the middle of `size` (`size − window / factor` odd or
/// negative).
pub fn context_window(grid: &Grid, centre: CellPos, window: u32, size: u32, factor: u32) -> Option<Vec<u8>> {
    if factor == 0
        || !window.is_multiple_of(factor)
        || size < window / factor
        || !(size - window / factor).is_multiple_of(2)
    {
        return None;
    }
    let margin = i64::from((size - window / factor) / 2);
    let f = i64::from(factor);
    let top = i64::from(centre.row) - i64::from(window / 2) - margin * f;
    let left = i64::from(centre.col) - i64::from(window / 2) - margin * f;
    let mut out = Vec::with_capacity((size * size) as usize);
    for r in 0..i64::from(size) {
        for c in 0..i64::from(size) {
            let mut code = 0;
            for dr in 0..f {
                for dc in 0..f {
                    code = code.max(cell_code(grid.get_signed(top + r * f + dr, left + c * f + dc)));
                }
            }
            out.push(code);
        }
    }
    Some(out)
}

/// What a predictor taking `context_cells` of surroundings is fed for the
/// window of `map` at `centre`: the window's codes, then (when
/// `context_cells` > 0) its [`context_window`]. A context that cannot hold
/// the window is all unknown.
pub fn model_input(map: &Grid, centre: CellPos, size: u32, context_cells: u32) -> Vec<u8> {
    let mut input = window(map, centre, size);
    if context_cells > 0 {
        let context = context_window(map, centre, size, context_cells, CONTEXT_FACTOR)
            .unwrap_or_else(|| vec![0; (context_cells * context_cells) as usize]);
        input.extend(context);
    }
    input
}

/// Run `predictor` on model inputs laid end to end ([`model_input`]: each
/// window, then its context when the predictor takes one) for `centres`.
pub fn predict_inputs(
    predictor: &mut dyn Predictor,
    inputs: &[u8],
    centres: &[CellPos],
) -> Result<Predicted, PredictError> {
    let size = predictor.window_cells() as usize;
    let context = predictor.context_cells() as usize;
    if context == 0 {
        return predictor.predict_at_probabilities(inputs, centres);
    }
    let (cells, per) = (size * size, size * size + context * context);
    if inputs.len() != per * centres.len() {
        return Err(PredictError::Inference(format!("{} input bytes for {} windows", inputs.len(), centres.len())));
    }
    let mut windows = Vec::with_capacity(cells * centres.len());
    let mut contexts = Vec::with_capacity((per - cells) * centres.len());
    for input in inputs.chunks(per) {
        windows.extend_from_slice(&input[..cells]);
        contexts.extend_from_slice(&input[cells..]);
    }
    predictor.predict_with_context(&windows, &contexts, centres)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_is_the_coarse_surroundings_concentric_with_the_window() {
        let g = Grid::from_ascii("????????\n??????#?\n..??????\n..??????\n........\n........\n........\n........", 0.2)
            .unwrap();
        // a 4-cell window on (4, 4) spans rows and cols 2..6; 4 context cells
        // of 2 × 2 reach one context cell (2 map cells) further each side
        let c = context_window(&g, CellPos::new(4, 4), 4, 4, 2).unwrap();
        assert_eq!(c, vec![0, 0, 0, 2, 1, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1], "a wall beats free beats unknown");
        // outside the grid is unknown
        let c = context_window(&g, CellPos::new(0, 0), 4, 4, 2).unwrap();
        assert_eq!(&c[..8], &[0; 8]);
        assert_eq!(context_window(&g, CellPos::new(4, 4), 5, 4, 2), None, "window not a whole number of context cells");
        assert_eq!(context_window(&g, CellPos::new(4, 4), 4, 3, 2), None, "window off the middle");
        assert_eq!(context_window(&g, CellPos::new(4, 4), 4, 1, 2), None, "context smaller than the window");
    }
}
