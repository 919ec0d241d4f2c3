//! A predictor with its window plan, a cache of the last windows and
//! counters ([`Prediction`]): the predicted global map of a map around its
//! frontier representatives.

use std::collections::HashMap;

use super::{
    code_cell, floor_centres, merged_cells, model_input, predict_inputs, select_centres, wall_bytes, Predicted,
    Predictor,
};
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
    /// At most this many windows a call whose input changed since their
    /// cached prediction are inferred again, those with the most changed
    /// cells first; the others keep their cached prediction until a later
    /// call (it fills only cells still unknown). Windows never predicted
    /// are always inferred. 0: no limit.
    pub max_refreshed: usize,
}

impl Default for WindowPlan {
    /// Batches of 16, and at most 16 windows refreshed a call: a planning
    /// pass of a fleet that reveals more than that costs what a robot's
    /// does, its older windows refreshed in the passes after.
    fn default() -> Self {
        Self { batch: 16, spacing_of_window: 0.25, max_refreshed: 16 }
    }
}

/// A predictor with its window plan, a cache and counters.
///
/// The cache keeps the previous decision's predictions by window centre and
/// input content: a window whose centre and every input cell are unchanged
/// (frontiers far from the robot, whose surroundings it did not scan) gets
/// the same prediction without running the model again. Results are
/// identical to predicting every window while at most
/// [`WindowPlan::max_refreshed`] windows a call have changed; beyond that
/// the least changed keep their last prediction for a call or more.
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
    /// Windows whose input changed that kept their cached prediction
    /// ([`WindowPlan::max_refreshed`]), counted per call.
    pub deferred: u64,
    /// Per window centre: its input (the window, then its context when the
    /// model takes one), predicted codes and P(occupied) bytes.
    cache: HashMap<CellPos, CachedWindow>,
}

/// A window's input, its predicted codes and each cell's P(occupied) as a byte.
type CachedWindow = (Vec<u8>, Vec<u8>, Vec<u8>);
/// A window's centre, predicted codes and P(occupied) bytes, borrowed from the cache.
type WindowPrediction<'a> = (CellPos, &'a [u8], &'a [u8]);

/// A predicted map and each cell's P(occupied) as a byte (0–255; 0 where
/// nothing was predicted): from the model's probabilities where it gives
/// them, else its [`Predictor::wall_confidence`] for the cells it calls
/// occupied (the ground truth: 255).
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedMap {
    /// The observed map with the predicted cells written in.
    pub map: Grid,
    /// P(occupied) × 255 per cell, rounded.
    pub wall_p: Vec<u8>,
}

impl Prediction {
    /// Wrap `predictor` with the default window plan.
    pub fn new(predictor: Box<dyn Predictor>) -> Self {
        Self {
            predictor,
            plan: WindowPlan::default(),
            failures: 0,
            windows: 0,
            inferred: 0,
            deferred: 0,
            cache: HashMap::new(),
        }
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
        self.predict_around_walls(map, reps).map(|p| p.map)
    }

    /// [`Prediction::predict_around`] with each cell's P(occupied).
    pub fn predict_around_walls(&mut self, map: &Grid, reps: &[CellPos]) -> Option<PredictedMap> {
        let size = self.predictor.window_cells();
        let spacing = (f64::from(size) * self.plan.spacing_of_window).round() as u32;
        let centres = select_centres(reps, spacing.max(1));
        self.merged(map, &centres, false)
    }

    /// The predicted map of the whole floor: every unknown cell within one
    /// window of an observed one, tiled with windows overlapping by half
    /// ([`floor_centres`]), each cell taken from the window whose centre
    /// is nearest ([`merge_tiles`]). Windows whose input is unchanged come
    /// from the cache; `None` when inference fails (counted in `failures`).
    pub fn predict_floor(&mut self, map: &Grid) -> Option<Grid> {
        self.predict_floor_walls(map).map(|p| p.map)
    }

    /// [`Prediction::predict_floor`] with each cell's P(occupied).
    pub fn predict_floor_walls(&mut self, map: &Grid) -> Option<PredictedMap> {
        let centres = floor_centres(map, self.predictor.window_cells());
        self.merged(map, &centres, true)
    }

    /// The windows at `centres` merged into `map` ([`merged_cells`]: whole
    /// windows, or with `tiles` their tiles), codes and wall bytes alike.
    fn merged(&mut self, map: &Grid, centres: &[CellPos], tiles: bool) -> Option<PredictedMap> {
        let size = self.predictor.window_cells();
        let windows = self.infer(map, centres)?;
        let codes: Vec<(CellPos, &[u8])> = windows.iter().map(|&(p, codes, _)| (p, codes)).collect();
        let mut out = PredictedMap { map: map.clone(), wall_p: vec![0; map.len()] };
        merged_cells(map, size, &codes, tiles, |i, k, j| {
            out.map.cells_mut()[i] = code_cell(windows[k].1[j]);
            out.wall_p[i] = windows[k].2[j];
        });
        Some(out)
    }

    /// Predictions of the windows at `centres` into the cache (which then
    /// holds those alone), the model run only on windows whose input
    /// changed; returns each centre with its prediction.
    fn infer(&mut self, map: &Grid, centres: &[CellPos]) -> Option<Vec<WindowPrediction<'_>>> {
        let size = self.predictor.window_cells();
        let context = self.predictor.context_cells();
        self.windows += centres.len() as u64;
        // the window, then its coarse surroundings when the model takes them
        let inputs: Vec<Vec<u8>> = centres.iter().map(|&p| model_input(map, p, size, context)).collect();
        let mut fresh: HashMap<CellPos, CachedWindow> = HashMap::with_capacity(centres.len());
        let mut todo: Vec<usize> = Vec::new();
        // windows predicted before whose input changed: (changed cells, index)
        let mut stale: Vec<(usize, usize)> = Vec::new();
        let confidence = self.predictor.wall_confidence();
        for (k, (&p, input)) in centres.iter().zip(&inputs).enumerate() {
            match self.cache.remove(&p) {
                Some(hit) if hit.0 == *input => {
                    fresh.insert(p, hit);
                }
                Some(old) => {
                    stale.push((old.0.iter().zip(input).filter(|(a, b)| a != b).count(), k));
                    fresh.insert(p, old);
                }
                None => todo.push(k),
            }
        }
        let limit = match self.plan.max_refreshed {
            0 => stale.len(),
            n => n.min(stale.len()),
        };
        // the most changed first; among equals the first centre
        stale.sort_by_key(|&(changed, k)| (std::cmp::Reverse(changed), k));
        self.deferred += (stale.len() - limit) as u64;
        todo.extend(stale.iter().take(limit).map(|&(_, k)| k));
        todo.sort_unstable();
        let cells = (size * size) as usize;
        for chunk in todo.chunks(self.plan.batch.max(1)) {
            let batch: Vec<u8> = chunk.iter().flat_map(|&k| inputs[k].iter().copied()).collect();
            let at: Vec<CellPos> = chunk.iter().map(|&k| centres[k]).collect();
            match predict_inputs(self.predictor.as_mut(), &batch, &at) {
                Ok(Predicted { codes, probabilities }) if codes.len() == chunk.len() * cells => {
                    self.inferred += chunk.len() as u64;
                    let walls = wall_bytes(&codes, probabilities.as_deref(), cells, confidence);
                    for ((&k, pred), wall) in chunk.iter().zip(codes.chunks(cells)).zip(walls.chunks(cells)) {
                        fresh.insert(centres[k], (inputs[k].clone(), pred.to_vec(), wall.to_vec()));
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
        let cached = |p: &CellPos| self.cache.get(p).map(|(_, pred, wall)| (*p, pred.as_slice(), wall.as_slice()));
        Some(centres.iter().filter_map(cached).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Cell;
    use crate::predict::{GroundTruth, PredictError};

    /// Walls everywhere, P(occupied) 0.95 in a window's left half and 0.5 in
    /// its right half (a test double for the contract, not FPUNet).
    struct HalfSure;
    impl Predictor for HalfSure {
        fn describe(&self) -> String {
            "half sure".into()
        }
        fn window_cells(&self) -> u32 {
            8
        }
        fn predict(&mut self, _w: &[u8], n: usize) -> Result<Vec<u8>, PredictError> {
            Ok(vec![2; n * 64])
        }
        fn predict_probabilities(&mut self, w: &[u8], n: usize) -> Result<Predicted, PredictError> {
            let wall = |i: usize| if i % 8 < 4 { 0.95 } else { 0.5 };
            let planes: Vec<f32> = (0..n)
                .flat_map(|_| {
                    let w: Vec<f32> = (0..64).map(wall).collect();
                    let rest: Vec<f32> = w.iter().map(|p| (1.0 - p) / 2.0).collect();
                    rest.clone().into_iter().chain(rest).chain(w)
                })
                .collect();
            Ok(Predicted { codes: self.predict(w, n)?, probabilities: Some(planes) })
        }
        fn predict_at_probabilities(&mut self, w: &[u8], at: &[CellPos]) -> Result<Predicted, PredictError> {
            self.predict_probabilities(w, at.len())
        }
    }

    /// Free everywhere; records the coarse surroundings it is given (a test
    /// double for a model with a context input).
    #[derive(Default)]
    struct ContextEcho(std::sync::Arc<std::sync::Mutex<Vec<Vec<u8>>>>);
    impl Predictor for ContextEcho {
        fn describe(&self) -> String {
            "context echo".into()
        }
        fn window_cells(&self) -> u32 {
            8
        }
        fn context_cells(&self) -> u32 {
            6
        }
        fn predict(&mut self, _w: &[u8], _n: usize) -> Result<Vec<u8>, PredictError> {
            Err(PredictError::Inference("takes a context".into()))
        }
        fn predict_with_context(&mut self, w: &[u8], c: &[u8], at: &[CellPos]) -> Result<Predicted, PredictError> {
            assert_eq!((w.len(), c.len()), (64 * at.len(), 36 * at.len()));
            self.0.lock().unwrap().extend(c.chunks(36).map(<[u8]>::to_vec));
            Ok(Predicted { codes: vec![1; w.len()], probabilities: None })
        }
    }

    #[test]
    fn a_context_model_gets_each_windows_surroundings_and_reruns_when_only_they_change() {
        let mut seen = Grid::filled(32, 32, 0.2, Cell::Unknown).unwrap();
        seen.set(CellPos::new(12, 12), Cell::Free);
        seen.set(CellPos::new(1, 22), Cell::Occupied); // outside the window, inside its context
        let echo = ContextEcho::default();
        let got = echo.0.clone();
        let mut p = Prediction::new(Box::new(echo));
        let centre = CellPos::new(12, 12);
        assert!(p.predict_around(&seen, &[centre]).is_some());
        let expect = crate::predict::context_window(&seen, centre, 8, 6, 4).unwrap();
        assert_eq!(expect[5], 2, "the far wall is in the context's corner");
        assert_eq!(got.lock().unwrap().as_slice(), &[expect]);
        // a change outside the context: the cache answers
        seen.set(CellPos::new(28, 28), Cell::Free);
        assert!(p.predict_around(&seen, &[centre]).is_some());
        assert_eq!((p.inferred, got.lock().unwrap().len()), (1, 1));
        // a change in the context alone: inferred again
        seen.set(CellPos::new(22, 1), Cell::Occupied);
        assert!(p.predict_around(&seen, &[centre]).is_some());
        assert_eq!((p.inferred, got.lock().unwrap().len()), (2, 2));
        assert_eq!(got.lock().unwrap()[1][30], 2);
    }

    #[test]
    fn wall_probabilities_come_from_the_model_else_from_its_wall_confidence() {
        // one observed cell in the corner of an unknown 8 × 8 map: one window at (4, 4)
        let mut seen = Grid::filled(8, 8, 0.2, Cell::Unknown).unwrap();
        seen.set(CellPos::new(0, 0), Cell::Free);
        let p = Prediction::new(Box::new(HalfSure)).predict_around_walls(&seen, &[CellPos::new(4, 4)]).unwrap();
        assert_eq!(p.wall_p[0], 0, "observed: nothing predicted");
        assert_eq!((p.wall_p[1], p.wall_p[4], p.wall_p[8 * 7 + 7]), (242, 128, 128));
        assert_eq!(p.map.get(CellPos::new(7, 7)), Some(Cell::Occupied));
        // the ground truth is sure of its walls (255), of nothing else (0)
        let truth = Grid::from_ascii("########\n#......#\n#......#\n########\n", 0.2).unwrap();
        let mut seen = Grid::filled(8, 4, 0.2, Cell::Unknown).unwrap();
        seen.set(CellPos::new(1, 3), Cell::Free);
        let mut gt = Prediction::new(Box::new(GroundTruth::new(truth.clone(), 8)));
        let p = gt.predict_floor_walls(&seen).unwrap();
        assert_eq!(p.map, truth);
        for (i, (&w, &cell)) in p.wall_p.iter().zip(truth.cells()).enumerate() {
            let expect = if i == 11 {
                0
            } else if cell == Cell::Occupied {
                255
            } else {
                0
            };
            assert_eq!(w, expect, "cell {i}");
        }
        // from the cache, the same
        assert_eq!(gt.predict_floor_walls(&seen).unwrap(), p);
    }

    #[test]
    fn wall_bytes_read_each_windows_occupied_plane() {
        // two windows of two cells: planes [unknown, free, occupied] each
        let probs = [0.1, 0.2, 0.1, 0.2, 0.8, 0.6, /* second */ 0.0, 0.0, 0.0, 1.0, 1.0, 0.0];
        assert_eq!(wall_bytes(&[2, 2, 2, 1], Some(&probs), 2, 0.0), vec![204, 153, 255, 0]);
        // no probabilities: the confidence on the occupied codes; a wrong length reads as none
        assert_eq!(wall_bytes(&[2, 1, 0, 2], None, 2, 1.0), vec![255, 0, 0, 255]);
        assert_eq!(wall_bytes(&[2, 1], Some(&probs[..5]), 2, 0.5), vec![128, 0]);
    }

    #[test]
    fn at_most_max_refreshed_changed_windows_are_inferred_a_call_and_the_rest_follow() {
        // a 64 × 16 floor: a corridor of free cells between walls
        let rows: Vec<String> =
            (0..16).map(|r| if r == 0 || r == 15 { "#".repeat(64) } else { format!("#{}#", ".".repeat(62)) }).collect();
        let truth = Grid::from_ascii(&rows.join("\n"), 0.2).unwrap();
        let mut seen = Grid::filled(64, 16, 0.2, Cell::Unknown).unwrap();
        let reveal = |seen: &mut Grid, cols: std::ops::Range<u32>, rows: std::ops::Range<u32>| {
            for r in rows {
                for c in cols.clone() {
                    seen.set(CellPos::new(r, c), truth.get(CellPos::new(r, c)).unwrap());
                }
            }
        };
        reveal(&mut seen, 0..64, 7..9);
        let gt = || Box::new(GroundTruth::new(truth.clone(), 8));
        let mut limited = Prediction::new(gt());
        limited.plan.max_refreshed = 1;
        let first = limited.predict_floor_walls(&seen).unwrap();
        let windows = limited.inferred;
        assert!(windows > 4 && limited.deferred == 0, "every window is new: all inferred ({windows})");
        // every window's input changes; one is inferred again, the others wait
        reveal(&mut seen, 0..64, 5..7);
        let mut unlimited = Prediction::new(gt());
        unlimited.plan.max_refreshed = 0;
        let whole = unlimited.predict_floor_walls(&seen).unwrap();
        limited.predict_floor_walls(&seen).unwrap();
        let stale = limited.deferred;
        assert!(stale >= 3, "{stale} windows kept their last prediction");
        assert_eq!(limited.inferred - windows, unlimited.inferred - stale, "only the others were inferred");
        assert_ne!(first, whole);
        // one more a call, until none is left: then as if every window had been inferred
        let mut calls = 0;
        let result = loop {
            let before = limited.deferred;
            let p = limited.predict_floor_walls(&seen).unwrap();
            calls += 1;
            if limited.deferred == before {
                break p;
            }
        };
        assert_eq!(calls as u64, stale, "one window refreshed a call");
        assert_eq!(result, whole);
    }
}
