//! Floor-plan prediction around frontiers and the paper's Algorithm 1.
//!
//! Windows are `size`×`size` cells centred on a frontier, one byte per cell:
//! 0 = unknown (also outside the map: windows are padded with unknown, here
//! and in the training set alike), 1 = free, 2 = occupied. A [`Predictor`]
//! (FPUNet through ONNX in the `p2x-onnx` crate) maps a
//! batch of windows to predicted codes; [`merge_predictions`] writes them
//! into the global map, filling only cells that are unknown in the observed
//! map (Algorithm 1): an observation is never overwritten.

pub mod calibration;
mod context;
mod prediction;

pub use context::{context_window, model_input, predict_inputs, CONTEXT_FACTOR};
pub use prediction::{PredictedMap, Prediction, WindowPlan};

use crate::grid::{Cell, CellPos, Grid};

/// Window side used by FPUNet (12.8 m at 0.2 m per cell).
pub const WINDOW_CELLS: u32 = 128;

/// Errors of map prediction.
#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    /// The model file is missing, unreadable or not a valid model.
    #[error("model {path}: {reason}")]
    Model {
        /// The model file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// No inference backend could be set up.
    #[error("inference backend: {0}")]
    Backend(String),
    /// Running the model failed or it returned an unexpected shape.
    #[error("inference: {0}")]
    Inference(String),
}

/// Byte of a cell in a window.
pub fn cell_code(c: Cell) -> u8 {
    match c {
        Cell::Unknown => 0,
        Cell::Free => 1,
        Cell::Occupied => 2,
    }
}

/// Cell of a window byte (anything above 2 reads as occupied).
pub fn code_cell(code: u8) -> Cell {
    match code {
        0 => Cell::Unknown,
        1 => Cell::Free,
        _ => Cell::Occupied,
    }
}

/// The `size`×`size` window of `grid` centred on `centre` (row-major codes):
/// window cell (size/2, size/2) is `centre`; cells outside the grid are
/// unknown (0).
pub fn window(grid: &Grid, centre: CellPos, size: u32) -> Vec<u8> {
    let half = i64::from(size / 2);
    let mut out = Vec::with_capacity((size * size) as usize);
    for r in 0..i64::from(size) {
        for c in 0..i64::from(size) {
            out.push(cell_code(grid.get_signed(i64::from(centre.row) - half + r, i64::from(centre.col) - half + c)));
        }
    }
    out
}

/// A floor-plan predictor: batched windows in, predicted codes out.
pub trait Predictor: Send {
    /// Short description (model and backend) for logs and reports.
    fn describe(&self) -> String;
    /// Window side the model takes.
    fn window_cells(&self) -> u32 {
        WINDOW_CELLS
    }
    /// Predicted codes for `n` windows laid end to end in `windows`
    /// (`n`·size² bytes), in the same layout.
    fn predict(&mut self, windows: &[u8], n: usize) -> Result<Vec<u8>, PredictError>;
    /// The codes of [`Predictor::predict`] and, where the predictor has
    /// them, its per-cell class probabilities: for each window three planes
    /// of size² (unknown, free, occupied), windows end to end. The default:
    /// the codes and no probabilities.
    fn predict_probabilities(&mut self, windows: &[u8], n: usize) -> Result<Predicted, PredictError> {
        Ok(Predicted { codes: self.predict(windows, n)?, probabilities: None })
    }
    /// Predicted codes for the windows of `centres` (laid end to end in
    /// `windows`, as [`window`] cuts them). A model looks only at the input;
    /// [`GroundTruth`] looks at the centres.
    fn predict_at(&mut self, windows: &[u8], centres: &[CellPos]) -> Result<Vec<u8>, PredictError> {
        self.predict(windows, centres.len())
    }
    /// [`Predictor::predict_at`] with the probabilities where the predictor
    /// has them (a model: [`Predictor::predict_probabilities`]); the
    /// default: the codes alone.
    fn predict_at_probabilities(&mut self, windows: &[u8], centres: &[CellPos]) -> Result<Predicted, PredictError> {
        Ok(Predicted { codes: self.predict_at(windows, centres)?, probabilities: None })
    }
    /// Side of the coarse surroundings ([`context_window`], cells of
    /// [`CONTEXT_FACTOR`] map cells) the model takes with each window; 0
    /// (the default): none.
    fn context_cells(&self) -> u32 {
        0
    }
    /// [`Predictor::predict_at_probabilities`] with each window's coarse
    /// surroundings (`context_cells()`² bytes a window, end to end, as
    /// [`context_window`] cuts them). The default, for predictors without a
    /// context input: the windows alone.
    fn predict_with_context(
        &mut self,
        windows: &[u8],
        _contexts: &[u8],
        centres: &[CellPos],
    ) -> Result<Predicted, PredictError> {
        self.predict_at_probabilities(windows, centres)
    }
    /// Whether this predictor knows the ground truth (evaluation only).
    fn is_ground_truth(&self) -> bool {
        false
    }
    /// How sure its occupied calls on unknown cells are (0–1): the share
    /// of them that are walls. 0 (the default) where it is not known, as
    /// for a model's argmax; the ground truth is sure (1).
    fn wall_confidence(&self) -> f64 {
        0.0
    }
}

/// What [`Predictor::predict_probabilities`] gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    /// One code per cell (0 unknown, 1 free, 2 occupied).
    pub codes: Vec<u8>,
    /// Three probability planes per window (unknown, free, occupied), when known.
    pub probabilities: Option<Vec<f32>>,
}

/// One predictor used through many handles, each call under a lock: one
/// model session for a whole fleet instead of one per robot.
#[derive(Clone)]
pub struct SharedPredictor(std::sync::Arc<std::sync::Mutex<Box<dyn Predictor>>>);

impl SharedPredictor {
    /// Share `predictor`.
    pub fn new(predictor: Box<dyn Predictor>) -> Self {
        Self(std::sync::Arc::new(std::sync::Mutex::new(predictor)))
    }

    fn with<T>(&self, f: impl FnOnce(&mut dyn Predictor) -> T) -> Result<T, PredictError> {
        let mut guard = self.0.lock().map_err(|_| PredictError::Inference("a shared predictor panicked".into()))?;
        Ok(f(guard.as_mut()))
    }
}

impl Predictor for SharedPredictor {
    fn describe(&self) -> String {
        self.with(|p| p.describe()).unwrap_or_else(|e| e.to_string())
    }
    fn window_cells(&self) -> u32 {
        self.with(|p| p.window_cells()).unwrap_or(WINDOW_CELLS)
    }
    fn predict(&mut self, windows: &[u8], n: usize) -> Result<Vec<u8>, PredictError> {
        self.with(|p| p.predict(windows, n))?
    }
    fn predict_probabilities(&mut self, windows: &[u8], n: usize) -> Result<Predicted, PredictError> {
        self.with(|p| p.predict_probabilities(windows, n))?
    }
    fn predict_at(&mut self, windows: &[u8], centres: &[CellPos]) -> Result<Vec<u8>, PredictError> {
        self.with(|p| p.predict_at(windows, centres))?
    }
    fn predict_at_probabilities(&mut self, windows: &[u8], centres: &[CellPos]) -> Result<Predicted, PredictError> {
        self.with(|p| p.predict_at_probabilities(windows, centres))?
    }
    fn context_cells(&self) -> u32 {
        self.with(|p| p.context_cells()).unwrap_or(0)
    }
    fn predict_with_context(
        &mut self,
        windows: &[u8],
        contexts: &[u8],
        centres: &[CellPos],
    ) -> Result<Predicted, PredictError> {
        self.with(|p| p.predict_with_context(windows, contexts, centres))?
    }
    fn is_ground_truth(&self) -> bool {
        self.with(|p| p.is_ground_truth()).unwrap_or(false)
    }
    fn wall_confidence(&self) -> f64 {
        self.with(|p| p.wall_confidence()).unwrap_or(0.0)
    }
}

/// The most optimistic predictor, for evaluation only: every window is the
/// world's true floor plan (clutter included; anything not free reads as
/// occupied, as the LiDAR sees it). With the same windows and the same
/// Algorithm 1 merge it fills only cells unknown in the observed map, so a
/// predictive strategy run with it shows what perfect prediction is worth.
pub struct GroundTruth {
    truth: Grid,
    size: u32,
}

impl GroundTruth {
    /// Windows of `size` cells cut from `truth`.
    pub fn new(truth: Grid, size: u32) -> Self {
        Self { truth, size }
    }
}

impl Predictor for GroundTruth {
    fn describe(&self) -> String {
        "ground truth (evaluation only)".into()
    }
    fn window_cells(&self) -> u32 {
        self.size
    }
    fn predict(&mut self, _windows: &[u8], _n: usize) -> Result<Vec<u8>, PredictError> {
        Err(PredictError::Inference("the ground-truth predictor needs the window centres".into()))
    }
    fn predict_at(&mut self, windows: &[u8], centres: &[CellPos]) -> Result<Vec<u8>, PredictError> {
        let cells = (self.size * self.size) as usize;
        if windows.len() != centres.len() * cells {
            return Err(PredictError::Inference(format!("{} bytes for {} windows", windows.len(), centres.len())));
        }
        let half = i64::from(self.size / 2);
        let mut out = Vec::with_capacity(windows.len());
        for &centre in centres {
            for r in 0..i64::from(self.size) {
                for c in 0..i64::from(self.size) {
                    let (row, col) = (i64::from(centre.row) - half + r, i64::from(centre.col) - half + c);
                    out.push(match self.truth.contains(row, col) {
                        false => 0, // outside the world: nothing to predict
                        true if self.truth.get_signed(row, col) == Cell::Free => 1,
                        true => 2,
                    });
                }
            }
        }
        Ok(out)
    }
    fn is_ground_truth(&self) -> bool {
        true
    }
    fn wall_confidence(&self) -> f64 {
        1.0
    }
}

/// Window centres for the frontier representatives `reps`: a greedy cover.
/// A representative closer than `min_spacing` cells (Chebyshev) to a
/// centre is covered by that window; centres are representatives, each in
/// turn the one that covers the most representatives not yet covered (the
/// first in `reps` among equals), until every one is covered. Each
/// representative's neighbours are found once and the counts kept up to
/// date as representatives are covered: O(n²) for n representatives.
pub fn select_centres(reps: &[CellPos], min_spacing: u32) -> Vec<CellPos> {
    let near = |p: CellPos, q: CellPos| p.row.abs_diff(q.row) < min_spacing && p.col.abs_diff(q.col) < min_spacing;
    let neighbours: Vec<Vec<usize>> =
        reps.iter().map(|&p| (0..reps.len()).filter(|&j| near(p, reps[j])).collect()).collect();
    // per representative: how many not yet covered its window would cover
    let mut gain: Vec<usize> = neighbours.iter().map(Vec::len).collect();
    let mut covered = vec![false; reps.len()];
    let mut chosen: Vec<CellPos> = Vec::new();
    loop {
        let mut best: Option<usize> = None;
        for (i, &g) in gain.iter().enumerate() {
            if g > best.map_or(0, |b| gain[b]) {
                best = Some(i);
            }
        }
        let Some(centre) = best else { return chosen };
        chosen.push(reps[centre]);
        for &q in &neighbours[centre] {
            if !std::mem::replace(&mut covered[q], true) {
                // near is symmetric: q's neighbours are the windows that counted q
                for &p in &neighbours[q] {
                    gain[p] -= 1;
                }
            }
        }
    }
}

/// Algorithm 1: the predicted global map. Starts from `observed`; for every
/// window (centre, predicted codes) each cell the prediction calls free or
/// occupied is written where `observed` is unknown. Observed cells are never
/// changed; later windows overwrite earlier predictions only in cells still
/// unknown in `observed` (the last word wins, as in the paper).
pub fn merge_predictions(observed: &Grid, size: u32, windows: &[(CellPos, &[u8])]) -> Grid {
    let mut out = observed.clone();
    merged_cells(observed, size, windows, false, |i, k, j| out.cells_mut()[i] = code_cell(windows[k].1[j]));
    out
}

/// Call `f(map cell, window, window cell)` for every cell a merge takes
/// from a window, in window order (a later call for a cell overrides an
/// earlier one): the cells unknown in `observed` that the window predicts
/// (code ≠ 0), all of the window ([`merge_predictions`]) or, with `tiles`,
/// its half-lattice tile ([`merge_tiles`]).
pub fn merged_cells(
    observed: &Grid,
    size: u32,
    windows: &[(CellPos, &[u8])],
    tiles: bool,
    mut f: impl FnMut(usize, usize, usize),
) {
    let half = i64::from(size / 2);
    let stride = i64::from((size / 2).max(1));
    let (h, w) = (i64::from(observed.height()), i64::from(observed.width()));
    let obs = observed.cells();
    for (k, &(centre, pred)) in windows.iter().enumerate() {
        let (cr, cc) = (i64::from(centre.row), i64::from(centre.col));
        let (r0, c0) = (cr - half, cc - half);
        let (rows, cols) = match tiles {
            true => ((cr - stride / 2, cr - stride / 2 + stride), (cc - stride / 2, cc - stride / 2 + stride)),
            false => ((r0, r0 + i64::from(size)), (c0, c0 + i64::from(size))),
        };
        for r in rows.0.max(0)..rows.1.min(h) {
            for c in cols.0.max(0)..cols.1.min(w) {
                let j = ((r - r0) * i64::from(size) + (c - c0)) as usize;
                let i = (r * w + c) as usize;
                if pred[j] != 0 && obs[i] == Cell::Unknown {
                    f(i, k, j);
                }
            }
        }
    }
}

/// Each window cell's P(occupied) as a byte (0–255): from the
/// probabilities (three planes of `cells` per window) where there are
/// some, else `confidence` (0–1) for the cells predicted occupied and 0
/// for the others.
pub fn wall_bytes(codes: &[u8], probabilities: Option<&[f32]>, cells: usize, confidence: f64) -> Vec<u8> {
    let byte = |p: f64| (p.clamp(0.0, 1.0) * 255.0).round() as u8;
    match probabilities.filter(|p| cells > 0 && p.len() == 3 * codes.len()) {
        Some(p) => (0..codes.len()).map(|i| byte(f64::from(p[(i / cells * 3 + 2) * cells + i % cells]))).collect(),
        None => codes.iter().map(|&code| if code == 2 { byte(confidence) } else { 0 }).collect(),
    }
}

/// Window centres that tile the whole floor of `map`: on a lattice of
/// half a window (fixed to the map, so that a window keeps its centre from
/// map to map and its cached prediction), every centre whose
/// half-window tile ([`merge_tiles`]) lies within one window of an
/// observed cell, and whose window holds an observed cell. Row-major order.
pub fn floor_centres(map: &Grid, size: u32) -> Vec<CellPos> {
    let stride = (size / 2).max(1);
    let (w, h) = (map.width(), map.height());
    // the observed cells' bounding box
    let (mut r0, mut r1, mut c0, mut c1) = (u32::MAX, 0u32, u32::MAX, 0u32);
    for (i, &cell) in map.cells().iter().enumerate() {
        if cell != Cell::Unknown {
            let p = map.pos(i);
            (r0, r1, c0, c1) = (r0.min(p.row), r1.max(p.row), c0.min(p.col), c1.max(p.col));
        }
    }
    if r0 > r1 {
        return Vec::new();
    }
    // tile k of a row or column spans [k·stride, (k+1)·stride), its centre
    // in the middle; the tiles within one window of the box
    let tiles = |lo: u32, hi: u32, len: u32| {
        let (lo, hi) = (lo.saturating_sub(size), hi.saturating_add(size).min(len.saturating_sub(1)));
        (lo / stride..=hi / stride).map(move |k| k * stride + stride / 2)
    };
    let half = i64::from(size / 2);
    let holds_observed = |r: i64, c: i64| {
        (r - half..r + half).any(|rr| (c - half..c + half).any(|cc| map.get_signed(rr, cc) != Cell::Unknown))
    };
    let mut out = Vec::new();
    for row in tiles(r0, r1, h) {
        for col in tiles(c0, c1, w) {
            if holds_observed(i64::from(row), i64::from(col)) {
                out.push(CellPos::new(row, col));
            }
        }
    }
    out
}

/// The whole-floor predicted map: `observed` with every unknown cell that a
/// window's tile holds set to that window's prediction, a window's tile being
/// the cells nearer its centre than half the lattice step (`size / 4` on
/// each side, so each cell is taken from the window that sees most around
/// it). Observed cells never change.
pub fn merge_tiles(observed: &Grid, size: u32, windows: &[(CellPos, &[u8])]) -> Grid {
    let mut out = observed.clone();
    merged_cells(observed, size, windows, true, |i, k, j| out.cells_mut()[i] = code_cell(windows[k].1[j]));
    out
}

/// Predict around `centres` in batches of at most `batch` windows and merge
/// (Algorithm 1). Returns the predicted global map.
pub fn predict_map(
    observed: &Grid,
    centres: &[CellPos],
    predictor: &mut dyn Predictor,
    batch: usize,
) -> Result<Grid, PredictError> {
    let size = predictor.window_cells();
    let context = predictor.context_cells();
    let cells = (size * size) as usize;
    let mut preds = Vec::with_capacity(centres.len() * cells);
    for chunk in centres.chunks(batch.max(1)) {
        let out = if context == 0 {
            let input: Vec<u8> = chunk.iter().flat_map(|&p| window(observed, p, size)).collect();
            predictor.predict_at(&input, chunk)?
        } else {
            let input: Vec<u8> = chunk.iter().flat_map(|&p| model_input(observed, p, size, context)).collect();
            predict_inputs(predictor, &input, chunk)?.codes
        };
        if out.len() != chunk.len() * cells {
            return Err(PredictError::Inference(format!(
                "{} codes for {} windows of {size}×{size}",
                out.len(),
                chunk.len()
            )));
        }
        preds.extend(out);
    }
    let windows: Vec<(CellPos, &[u8])> = centres.iter().copied().zip(preds.chunks(cells)).collect();
    Ok(merge_predictions(observed, size, &windows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn windows_pad_with_unknown() {
        let g = Grid::from_ascii("#.\n..", 0.2).unwrap();
        let w = window(&g, CellPos::new(0, 0), 4);
        // centre (0, 0) sits at (2, 2) of the window
        assert_eq!(&w[8..12], &[0, 0, 2, 1]);
        assert_eq!(&w[12..16], &[0, 0, 1, 1]);
        assert!(w[..8].iter().all(|&b| b == 0), "outside the map is unknown");
    }

    #[test]
    fn predictions_fill_unknown_cells_only() {
        let g = Grid::from_ascii("#..?\n#.??\n####", 0.2).unwrap();
        // a 4×4 window centred on (1, 2) covers rows -1..3 and cols 0..4
        let pred: Vec<u8> = vec![2; 16];
        let out = merge_predictions(&g, 4, &[(CellPos::new(1, 2), &pred)]);
        assert_eq!(out.to_ascii(), "#..#\n#.##\n####\n");
        // unknown predictions leave unknown cells alone
        let out = merge_predictions(&g, 4, &[(CellPos::new(1, 2), &[0; 16])]);
        assert_eq!(out, g);
    }

    #[test]
    fn nearby_frontiers_share_a_window() {
        let reps = [CellPos::new(50, 50), CellPos::new(60, 40), CellPos::new(50, 90), CellPos::new(10, 10)];
        assert_eq!(select_centres(&reps, 32), vec![CellPos::new(50, 50), CellPos::new(50, 90), CellPos::new(10, 10)]);
        // the middle one of three in a row covers all three: one window,
        // where taking them in order needs two
        let row = [CellPos::new(0, 0), CellPos::new(0, 20), CellPos::new(0, 40)];
        assert_eq!(select_centres(&row, 32), vec![CellPos::new(0, 20)]);
        assert!(select_centres(&[], 32).is_empty());
    }

    #[test]
    fn the_floor_tiles_cover_every_cell_within_a_window_of_the_observed_ones() {
        // 8-cell windows, tiles of 4: a 40 × 40 map with one observed cell at (20, 20)
        let mut g = Grid::filled(40, 40, 0.2, Cell::Unknown).unwrap();
        g.set(CellPos::new(20, 20), Cell::Free);
        let centres = floor_centres(&g, 8);
        assert_eq!(centres.len(), 4, "{centres:?}");
        // every cell in a tile whose window holds the observed cell, each once
        for r in 16..24u32 {
            for c in 16..24u32 {
                let in_tile = |x: u32, centre: u32| x + 2 >= centre && x < centre + 2;
                let tiles = centres.iter().filter(|p| in_tile(r, p.row) && in_tile(c, p.col)).count();
                assert_eq!(tiles, 1, "cell ({r}, {c}) in {tiles} tiles of {centres:?}");
            }
        }
        // and every window holds the observed cell
        let holds = |centre: u32| centre > 16 && centre <= 24;
        assert!(centres.iter().all(|p| holds(p.row) && holds(p.col)), "{centres:?}");
        assert!(floor_centres(&Grid::filled(9, 9, 0.2, Cell::Unknown).unwrap(), 8).is_empty(), "nothing observed");
    }

    #[test]
    fn the_whole_floor_comes_from_the_ground_truth_around_what_was_seen() {
        let truth = Grid::from_ascii(
            "
            ##########
            #........#
            #..####..#
            #........#
            ##########",
            0.2,
        )
        .unwrap();
        let mut seen = Grid::filled(truth.width(), truth.height(), 0.2, Cell::Unknown).unwrap();
        for (r, c) in [(1, 1), (3, 1), (3, 8)] {
            seen.set(CellPos::new(r, c), Cell::Free);
        }
        seen.set(CellPos::new(0, 0), Cell::Occupied);
        let mut p = super::prediction::Prediction::new(Box::new(GroundTruth::new(truth.clone(), 8)));
        let floor = p.predict_floor(&seen).unwrap();
        assert_eq!(floor, truth, "every cell within a window of the seen ones is the truth");
        let inferred = p.inferred;
        assert_eq!(p.predict_floor(&seen).unwrap(), truth);
        assert_eq!(p.inferred, inferred, "unchanged windows come from the cache");
    }

    /// Predicts occupied everywhere (a test double for the contract, not FPUNet).
    struct AllWalls;
    impl Predictor for AllWalls {
        fn describe(&self) -> String {
            "all walls".into()
        }
        fn window_cells(&self) -> u32 {
            8
        }
        fn predict(&mut self, _w: &[u8], n: usize) -> Result<Vec<u8>, PredictError> {
            Ok(vec![2; n * 64])
        }
    }

    fn grid_strategy() -> impl Strategy<Value = Grid> {
        (3u32..20, 3u32..20).prop_flat_map(|(w, h)| {
            proptest::collection::vec(0u8..3, (w * h) as usize).prop_map(move |codes| {
                let mut g = Grid::filled(w, h, 0.2, Cell::Unknown).unwrap();
                for (i, c) in codes.into_iter().enumerate() {
                    g.set(CellPos::new(i as u32 / w, i as u32 % w), code_cell(c));
                }
                g
            })
        })
    }

    proptest! {
        /// Every representative lies within the spacing of a centre, every
        /// centre is a representative, and every window covers one that no
        /// earlier window covers.
        #[test]
        fn the_centres_cover_every_representative_without_a_wasted_window(
            reps in proptest::collection::vec((0u32..200, 0u32..200), 0..40),
            spacing in 1u32..64,
        ) {
            let reps: Vec<CellPos> = reps.into_iter().map(|(r, c)| CellPos::new(r, c)).collect();
            let near = |p: CellPos, q: CellPos| p.row.abs_diff(q.row) < spacing && p.col.abs_diff(q.col) < spacing;
            let centres = select_centres(&reps, spacing);
            for &p in &reps {
                prop_assert!(centres.iter().any(|&c| near(c, p)), "{:?} uncovered", p);
            }
            for (k, &c) in centres.iter().enumerate() {
                prop_assert!(reps.contains(&c));
                prop_assert!(reps.iter().any(|&p| near(c, p) && !centres[..k].iter().any(|&e| near(e, p))));
            }
            // the same cover as counting every representative's gain afresh each round
            let mut plain: Vec<CellPos> = Vec::new();
            loop {
                let uncovered = |p: CellPos| !plain.iter().any(|&c| near(c, p));
                let gain = |c: CellPos| reps.iter().filter(|&&p| uncovered(p) && near(c, p)).count();
                let Some(best) = reps.iter().copied().rev().max_by_key(|&c| gain(c)).filter(|&c| gain(c) > 0) else { break };
                plain.push(best);
            }
            prop_assert_eq!(centres, plain);
        }

        #[test]
        fn algorithm_1_never_changes_an_observed_cell(
            g in grid_strategy(),
            centres in proptest::collection::vec((0u32..20, 0u32..20), 1..6),
            batch in 1usize..4,
        ) {
            let centres: Vec<CellPos> = centres.into_iter().map(|(r, c)| CellPos::new(r, c)).collect();
            let out = predict_map(&g, &centres, &mut AllWalls, batch).unwrap();
            for (i, (&o, &p)) in g.cells().iter().zip(out.cells()).enumerate() {
                if o != Cell::Unknown {
                    prop_assert_eq!(o, p, "observed cell {} changed", i);
                } else {
                    prop_assert!(p == Cell::Unknown || p == Cell::Occupied);
                }
            }
        }
    }
}
