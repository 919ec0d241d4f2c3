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

use crate::explore::{Nbv, RoomGuidance, UnknownCounter};
use crate::grid::{Cell, Grid};
use crate::plan::{Candidates, Strategy};
use crate::predict::{Prediction, Predictor};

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
        let predicted = c.predicted_map(&mut self.prediction);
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
        let predicted = c.predicted_map(&mut self.prediction);
        let gain = UnknownCounter::new(&predicted_gain_grid(c.map, &predicted), Cell::Free);
        let u = self.nbv.utilities(c, &gain);
        (0..u.len()).max_by(|&a, &b| u[a].total_cmp(&u[b]).then(b.cmp(&a)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::CellPos;
    use crate::plan::FrontierParams;
    use crate::predict::PredictError;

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
        let first = c.predicted_map(&mut cached);
        let second = c.predicted_map(&mut cached);
        assert_eq!(first, second);
        assert!(cached.windows >= 2 && cached.inferred == cached.windows / 2, "{} {}", cached.windows, cached.inferred);
        let mut plain = Prediction::new(Box::new(OpenSpace));
        assert_eq!(c.predicted_map(&mut plain), second);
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
