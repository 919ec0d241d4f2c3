//! A predictor with its window plan, a cache of the last windows and
//! counters ([`Prediction`]): the predicted global map of a map around its
//! frontier representatives.

use std::collections::HashMap;

use super::{floor_centres, merge_predictions, merge_tiles, select_centres, window, Predictor};
use crate::grid::{CellPos, Grid};

/// How the windows of one decision are chosen and batched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowPlan {
    /// Windows per inference call.
    pub batch: usize,
    /// Frontier representatives closer than this share of the window side
    /// to a chosen window centre share its window (they keep at least a
    /// quarter window of predicted context around them at 0.25).
    pub spacing_of_window: f64,
}

impl Default for WindowPlan {
    fn default() -> Self {
        Self { batch: 16, spacing_of_window: 0.25 }
    }
}

/// A predictor with its window plan, a cache and counters.
///
/// The cache keeps the previous decision's predictions by window centre and
/// input content: a window whose centre and every input cell are unchanged
/// (frontiers far from the robot, whose surroundings it did not scan) gets
/// the same prediction without running the model again. Results are
/// identical to predicting every window.
pub struct Prediction {
    predictor: Box<dyn Predictor>,
    /// Window choice and batching.
    pub plan: WindowPlan,
    /// Decisions whose inference failed (taken on the observed map).
    pub failures: u64,
    /// Windows used so far (predicted or from the cache).
    pub windows: u64,
    /// Windows run through the model so far.
    pub inferred: u64,
    cache: HashMap<CellPos, (Vec<u8>, Vec<u8>)>,
}

impl Prediction {
    /// Wrap `predictor` with the default window plan.
    pub fn new(predictor: Box<dyn Predictor>) -> Self {
        Self { predictor, plan: WindowPlan::default(), failures: 0, windows: 0, inferred: 0, cache: HashMap::new() }
    }

    /// The predictor's description.
    pub fn describe(&self) -> String {
        self.predictor.describe()
    }

    /// Whether the predictor is the ground truth (evaluation only).
    pub fn is_ground_truth(&self) -> bool {
        self.predictor.is_ground_truth()
    }

    /// How sure the predictor's occupied calls are ([`Predictor::wall_confidence`]).
    pub fn wall_confidence(&self) -> f64 {
        self.predictor.wall_confidence()
    }

    /// The predicted global map of `map` around the frontier
    /// representatives `reps` (Algorithm 1), or `None` when inference
    /// fails (counted in `failures`; the cache is dropped).
    pub fn predict_around(&mut self, map: &Grid, reps: &[CellPos]) -> Option<Grid> {
        let size = self.predictor.window_cells();
        let spacing = (f64::from(size) * self.plan.spacing_of_window).round() as u32;
        let centres = select_centres(reps, spacing.max(1));
        let windows = self.infer(map, &centres)?;
        Some(merge_predictions(map, size, &windows))
    }

    /// The predicted map of the whole floor: every unknown cell within one
    /// window of an observed one, tiled with windows overlapping by half
    /// ([`floor_centres`]), each cell taken from the window whose centre
    /// is nearest ([`merge_tiles`]). Windows whose input is unchanged come
    /// from the cache; `None` when inference fails (counted in `failures`).
    pub fn predict_floor(&mut self, map: &Grid) -> Option<Grid> {
        let size = self.predictor.window_cells();
        let centres = floor_centres(map, size);
        let windows = self.infer(map, &centres)?;
        Some(merge_tiles(map, size, &windows))
    }

    /// Predictions of the windows at `centres` into the cache (which then
    /// holds those alone), the model run only on windows whose input
    /// changed; returns each centre with its prediction.
    fn infer(&mut self, map: &Grid, centres: &[CellPos]) -> Option<Vec<(CellPos, &[u8])>> {
        let size = self.predictor.window_cells();
        self.windows += centres.len() as u64;
        let inputs: Vec<Vec<u8>> = centres.iter().map(|&p| window(map, p, size)).collect();
        let mut fresh: HashMap<CellPos, (Vec<u8>, Vec<u8>)> = HashMap::with_capacity(centres.len());
        let mut todo: Vec<usize> = Vec::new();
        for (k, (&p, input)) in centres.iter().zip(&inputs).enumerate() {
            match self.cache.remove(&p).filter(|(cached, _)| cached == input) {
                Some(hit) => {
                    fresh.insert(p, hit);
                }
                None => todo.push(k),
            }
        }
        let cells = (size * size) as usize;
        for chunk in todo.chunks(self.plan.batch.max(1)) {
            let batch: Vec<u8> = chunk.iter().flat_map(|&k| inputs[k].iter().copied()).collect();
            let at: Vec<CellPos> = chunk.iter().map(|&k| centres[k]).collect();
            match self.predictor.predict_at(&batch, &at) {
                Ok(out) if out.len() == chunk.len() * cells => {
                    self.inferred += chunk.len() as u64;
                    for (&k, pred) in chunk.iter().zip(out.chunks(cells)) {
                        fresh.insert(centres[k], (inputs[k].clone(), pred.to_vec()));
                    }
                }
                _ => {
                    self.failures += 1;
                    self.cache.clear();
                    return None;
                }
            }
        }
        self.cache = fresh;
        Some(centres.iter().filter_map(|p| self.cache.get(p).map(|(_, pred)| (*p, pred.as_slice()))).collect())
    }
}
