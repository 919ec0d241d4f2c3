//! How far a predictor's probabilities can be taken at their word: a
//! reliability table (predictions binned by their probability, each bin's
//! mean probability against how often it came true) and its expected
//! calibration error (the bins' gaps weighted by their share of the cells).

use serde::Serialize;

/// Bins of a [`Reliability`] table, of equal width over [0, 1].
pub const BINS: usize = 10;

/// A reliability table being filled.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reliability {
    /// Per bin: predictions, their summed probability, how many came true.
    bins: [(u64, f64, u64); BINS],
}

/// One bin of a reliability table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReliabilityBin {
    /// The probabilities it holds, from (inclusive).
    pub from: f64,
    /// To (exclusive; the last bin includes 1).
    pub to: f64,
    /// Predictions in it.
    pub count: u64,
    /// Their mean probability.
    pub mean_probability: f64,
    /// The share of them that came true.
    pub observed: f64,
}

impl Reliability {
    /// Count one prediction made with probability `p` (clamped to [0, 1];
    /// a non-finite one is not counted) that came true or not.
    pub fn add(&mut self, p: f32, came_true: bool) {
        if !p.is_finite() {
            return;
        }
        let p = f64::from(p).clamp(0.0, 1.0);
        let k = ((p * BINS as f64) as usize).min(BINS - 1);
        let b = &mut self.bins[k];
        *b = (b.0 + 1, b.1 + p, b.2 + u64::from(came_true));
    }

    /// Add another table's counts.
    pub fn merge(&mut self, other: &Reliability) {
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            *a = (a.0 + b.0, a.1 + b.1, a.2 + b.2);
        }
    }

    /// Predictions counted.
    pub fn count(&self) -> u64 {
        self.bins.iter().map(|b| b.0).sum()
    }

    /// The non-empty bins.
    pub fn table(&self) -> Vec<ReliabilityBin> {
        self.bins
            .iter()
            .enumerate()
            .filter(|(_, b)| b.0 > 0)
            .map(|(k, &(n, sum_p, hits))| ReliabilityBin {
                from: k as f64 / BINS as f64,
                to: (k + 1) as f64 / BINS as f64,
                count: n,
                mean_probability: sum_p / n as f64,
                observed: hits as f64 / n as f64,
            })
            .collect()
    }

    /// Expected calibration error: Σ (bin's share of the predictions) ×
    /// |its mean probability − the share that came true|; 0 with nothing counted.
    pub fn ece(&self) -> f64 {
        let total = self.count();
        if total == 0 {
            return 0.0;
        }
        self.table().iter().map(|b| b.count as f64 / total as f64 * (b.mean_probability - b.observed).abs()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_predictor_right_as_often_as_it_says_has_no_calibration_error() {
        let mut r = Reliability::default();
        // 0.25 right one time in four, 0.95 nineteen times in twenty
        for k in 0..400 {
            r.add(0.25, k % 4 == 0);
            r.add(0.95, k % 20 != 0);
        }
        assert!(r.ece() < 1e-6, "{}", r.ece());
        let t = r.table();
        assert_eq!(t.len(), 2);
        assert_eq!((t[0].from, t[0].count, t[0].observed), (0.2, 400, 0.25));
        assert!((t[1].to - 1.0).abs() < 1e-12 && t[1].count == 400);
    }

    #[test]
    fn an_overconfident_predictor_has_the_gap_as_its_error() {
        let mut r = Reliability::default();
        // says 0.9, right half of the time; says 0.1 (bin 1), never right
        for k in 0..100 {
            r.add(0.9, k % 2 == 0);
            r.add(0.1, false);
        }
        // half the predictions off by 0.4, half by 0.1
        assert!((r.ece() - 0.25).abs() < 1e-6, "{}", r.ece());
        // 1.0 goes in the last bin; non-finite probabilities are not counted
        r.add(1.0, true);
        r.add(f32::NAN, true);
        assert_eq!(r.count(), 201);
        let mut twice = r.clone();
        twice.merge(&r);
        assert_eq!(twice.count(), 402);
        assert!((twice.ece() - r.ece()).abs() < 1e-12);
    }
}
