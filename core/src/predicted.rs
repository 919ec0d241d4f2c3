//! Strategies that plan on the predicted floor plan.
//!
//! - [`P2`]: the paper's method — FPUNet predicts around every frontier
//!   cluster, Algorithm 1 merges the windows into the predicted global map,
//!   and room guidance (segmentation, room graph, open-TSP room order,
//!   `C(f) = exp(λ·u)·C_N`) runs on it. Path costs stay on the observed map.
//! - [`Prebased`]: Shrestha et al. 2019 as the paper compares against — NBV
//!   whose information gain is the area, within sensor range of the
//!   frontier, that is unknown in the observed map and predicted free.
//!
//! When inference fails during a run the decision is taken on the observed
//! map and counted in `failures`; a predictor that cannot be built at all
//! never gets here (the caller refuses to start).

use std::borrow::Cow;
use std::collections::HashMap;

use crate::grid::{Cell, CellPos, Grid};
use crate::p2::RoomGuidance;
use crate::predict::{merge_predictions, select_centres, window, Predictor};
use crate::strategy::{Candidates, Nbv, Strategy, UnknownCounter};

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

    /// The predicted global map around the candidates' frontier clusters:
    /// the one the decision's pass shares when there is one
    /// ([`crate::fleet::PlanContext::predicted`]), else predicted here (the
    /// observed map itself when inference fails).
    pub fn predicted_map<'c>(&mut self, c: &Candidates<'c>) -> Cow<'c, Grid> {
        if let Some(shared) = c.shared.predicted {
            return Cow::Borrowed(shared);
        }
        let reps: Vec<CellPos> = c.clusters.iter().map(|k| k.representative).collect();
        Cow::Owned(self.predict_around(c.map, &reps).unwrap_or_else(|| c.map.clone()))
    }

    /// The predicted global map of `map` around the frontier
    /// representatives `reps` (Algorithm 1), or `None` when inference
    /// fails (counted in `failures`; the cache is dropped).
    pub fn predict_around(&mut self, map: &Grid, reps: &[CellPos]) -> Option<Grid> {
        let size = self.predictor.window_cells();
        let spacing = (f64::from(size) * self.plan.spacing_of_window).round() as u32;
        let centres = select_centres(reps, spacing.max(1));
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
        let windows: Vec<(CellPos, &[u8])> =
            centres.iter().filter_map(|p| fresh.get(p).map(|(_, pred)| (*p, pred.as_slice()))).collect();
        let out = merge_predictions(map, size, &windows);
        self.cache = fresh;
        Some(out)
    }
}

/// Strategy `p2`: room guidance on the predicted global map.
pub struct P2 {
    /// Room guidance settings (λ, segmentation, solver).
    pub guidance: RoomGuidance,
    /// The floor-plan predictor.
    pub prediction: Prediction,
}

impl P2 {
    /// `p2` with `guidance` and `predictor`.
    pub fn new(guidance: RoomGuidance, predictor: Box<dyn Predictor>) -> Self {
        Self { guidance, prediction: Prediction::new(predictor) }
    }
}

impl Strategy for P2 {
    fn name(&self) -> &'static str {
        "p2"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        if c.clusters.is_empty() {
            return None;
        }
        if let (Some(predicted), Some(rooms)) = (c.shared.predicted, c.shared.rooms) {
            return self.guidance.choose_in(c, predicted, rooms);
        }
        let predicted = self.prediction.predicted_map(c);
        self.guidance.choose(c, &predicted)
    }
}

/// Strategy `prebased`: NBV with the information gain counted on the
/// predicted map.
pub struct Prebased {
    /// Sensor range and gain weight.
    pub nbv: Nbv,
    /// The floor-plan predictor.
    pub prediction: Prediction,
}

impl Prebased {
    /// `prebased` with the default NBV settings.
    pub fn new(predictor: Box<dyn Predictor>) -> Self {
        Self { nbv: Nbv::default(), prediction: Prediction::new(predictor) }
    }
}

/// Cells unknown in `observed` and free in `predicted`, as free cells of a
/// grid of the same frame (everything else unknown).
pub fn predicted_gain_grid(observed: &Grid, predicted: &Grid) -> Grid {
    let mut out = observed.clone();
    for (o, (&obs, &pred)) in out.cells_mut().iter_mut().zip(observed.cells().iter().zip(predicted.cells())) {
        *o = if obs == Cell::Unknown && pred == Cell::Free { Cell::Free } else { Cell::Unknown };
    }
    out
}

impl Strategy for Prebased {
    fn name(&self) -> &'static str {
        "prebased"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        if c.clusters.is_empty() {
            return None;
        }
        let predicted = self.prediction.predicted_map(c);
        let gain = UnknownCounter::new(&predicted_gain_grid(c.map, &predicted), Cell::Free);
        let u = self.nbv.utilities(c, &gain);
        (0..u.len()).max_by(|&a, &b| u[a].total_cmp(&u[b]).then(b.cmp(&a)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predict::PredictError;
    use crate::strategy::FrontierParams;

    /// Predicts free everywhere the window is unknown (a test double for
    /// the contract, not FPUNet).
    struct OpenSpace;
    impl Predictor for OpenSpace {
        fn describe(&self) -> String {
            "open space".into()
        }
        fn window_cells(&self) -> u32 {
            16
        }
        fn predict(&mut self, w: &[u8], _n: usize) -> Result<Vec<u8>, PredictError> {
            Ok(w.iter().map(|&b| if b == 0 { 1 } else { b }).collect())
        }
    }

    struct Broken;
    impl Predictor for Broken {
        fn describe(&self) -> String {
            "broken".into()
        }
        fn predict(&mut self, _w: &[u8], _n: usize) -> Result<Vec<u8>, PredictError> {
            Err(PredictError::Inference("no".into()))
        }
    }

    fn corridor() -> Grid {
        // robot at the left; an unknown pocket up, a long unknown corridor right
        Grid::from_ascii(
            "###???########################\n\
             #...................??????????\n\
             #...................??????????\n\
             ##############################",
            0.2,
        )
        .unwrap()
    }

    #[test]
    fn prebased_counts_gain_on_the_prediction_only() {
        let g = corridor();
        let c = Candidates::prepare(&g, CellPos::new(1, 1), &[], &FrontierParams::default(), 0);
        assert!(c.clusters.len() >= 2, "{:?}", c.clusters);
        let mut s = Prebased::new(Box::new(OpenSpace));
        s.nbv = Nbv { sensor_range_m: 0.6, gain_weight_per_m2: 100.0 };
        let k = s.choose(&c).unwrap();
        assert!(c.clusters[k].representative.col >= 15, "the big predicted-free area wins: {:?}", c.clusters[k]);
        assert_eq!(s.prediction.failures, 0);
        assert!(s.prediction.windows >= 1);
        let gain = predicted_gain_grid(&g, &merge_all_free(&g));
        assert_eq!(gain.count(Cell::Free), g.count(Cell::Unknown));
    }

    fn merge_all_free(g: &Grid) -> Grid {
        let mut out = g.clone();
        for c in out.cells_mut() {
            if *c == Cell::Unknown {
                *c = Cell::Free;
            }
        }
        out
    }

    #[test]
    fn unchanged_windows_come_from_the_cache_with_the_same_result() {
        let g = corridor();
        let c = Candidates::prepare(&g, CellPos::new(1, 1), &[], &FrontierParams::default(), 0);
        let mut cached = Prediction::new(Box::new(OpenSpace));
        let first = cached.predicted_map(&c);
        let second = cached.predicted_map(&c);
        assert_eq!(first, second);
        assert!(cached.windows >= 2 && cached.inferred == cached.windows / 2, "{} {}", cached.windows, cached.inferred);
        let mut plain = Prediction::new(Box::new(OpenSpace));
        assert_eq!(plain.predicted_map(&c), second);
    }

    #[test]
    fn failed_inference_falls_back_to_the_observed_map_and_is_counted() {
        let g = corridor();
        let c = Candidates::prepare(&g, CellPos::new(1, 1), &[], &FrontierParams::default(), 0);
        let mut s = P2::new(RoomGuidance::default(), Box::new(Broken));
        assert!(s.choose(&c).is_some());
        assert_eq!(s.prediction.failures, 1);
    }
}
