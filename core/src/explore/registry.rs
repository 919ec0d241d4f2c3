//! The strategy registry: every exploration strategy by name, and what the
//! predictive ones are built with (a floor-plan predictor). The daemon, the
//! benchmarks and the simulator build their strategies here.

use std::sync::Arc;

use serde::Serialize;

use crate::explore::tour::{P2Tour, TourParams};
use crate::explore::{FrontierTsp, Nbv, Nearest, P2Observed, Prebased, RoomGuidance, P2};

use crate::grid::Grid;
use crate::plan::{PassSpec, Strategy};
use crate::predict::{GroundTruth, PredictError, Prediction, Predictor, SharedPredictor, WINDOW_CELLS};

/// Errors naming or building a strategy.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// A strategy name that does not exist.
    #[error("unknown strategy `{0}` (known: nearest, nbv, tsp, p2-observed, p2, prebased, p2-tour, oracle)")]
    UnknownStrategy(String),
    /// A strategy that needs the floor-plan predictor was asked for without one.
    #[error("strategy `{0}` needs the FPUNet model (--model); it does not run without prediction")]
    NeedsModel(&'static str),
    /// The predictor could not be built.
    #[error("strategy `{0}`: {1}")]
    Predictor(&'static str, PredictError),
    /// The ground-truth predictor was asked for where no ground truth exists.
    #[error("strategy `{0}`: the ground-truth predictor is evaluation only and needs a simulated world (p2x bench)")]
    NoGroundTruth(&'static str),
}

/// Builds a fresh predictor for every `p2` / `prebased` strategy instance.
pub type PredictorFactory = Arc<dyn Fn() -> Result<Box<dyn Predictor>, PredictError> + Send + Sync>;

/// Where the predictive strategies get their predictions.
#[derive(Clone)]
pub enum PredictorSource {
    /// A model (FPUNet): a fresh session per strategy instance.
    Model(PredictorFactory),
    /// The world's true floor plan in every window: evaluation only.
    GroundTruth,
}

impl PredictorSource {
    /// Whether this is the ground truth (labelled in every output).
    pub fn is_ground_truth(&self) -> bool {
        matches!(self, Self::GroundTruth)
    }
}

/// What strategies are built with.
#[derive(Clone)]
pub struct StrategyOptions {
    /// Room-order weight λ of `p2-observed` and `p2` (paper: 0.08).
    pub lambda: f64,
    /// The floor-plan predictor of `p2`, `prebased` and `p2-tour`.
    pub predictor: Option<PredictorSource>,
    /// Path-cost searches run at once by the tour strategies and a fleet's
    /// planning pass (1: one after another; the costs are the same).
    pub search_threads: usize,
    /// Settings of `p2-tour`.
    pub tour: TourParams,
}

impl Default for StrategyOptions {
    fn default() -> Self {
        Self { lambda: 0.08, predictor: None, search_threads: 1, tour: TourParams::default() }
    }
}

impl StrategyOptions {
    /// The room guidance of `p2-observed` and `p2`.
    pub fn guidance(&self) -> RoomGuidance {
        RoomGuidance { lambda: self.lambda, ..Default::default() }
    }

    /// A predictor from this source, for `who` (named in errors); the
    /// ground truth reads `truth`.
    fn predictor(&self, who: &'static str, truth: Option<&Grid>) -> Result<Box<dyn Predictor>, RegistryError> {
        match self.predictor.as_ref().ok_or(RegistryError::NeedsModel(who))? {
            PredictorSource::Model(factory) => factory().map_err(|e| RegistryError::Predictor(who, e)),
            PredictorSource::GroundTruth => {
                let truth = truth.ok_or(RegistryError::NoGroundTruth(who))?;
                Ok(Box::new(GroundTruth::new(truth.clone(), WINDOW_CELLS)))
            }
        }
    }

    /// For a fleet planned in shared passes: these options with one model
    /// session that every strategy made from them uses (instead of one per
    /// robot), and the pass's own prediction on that session. `None` for the
    /// prediction without a predictor; the ground truth reads `truth`.
    pub fn for_fleet(&self, truth: Option<&Grid>) -> Result<(Self, Option<Prediction>), RegistryError> {
        const WHO: &str = "fleet prediction";
        match &self.predictor {
            None => Ok((self.clone(), None)),
            Some(PredictorSource::GroundTruth) => {
                Ok((self.clone(), Some(Prediction::new(self.predictor(WHO, truth)?))))
            }
            Some(PredictorSource::Model(_)) => {
                let session = SharedPredictor::new(self.predictor(WHO, truth)?);
                let handle = session.clone();
                let factory: PredictorFactory = Arc::new(move || Ok(Box::new(handle.clone())));
                let options = Self { predictor: Some(PredictorSource::Model(factory)), ..self.clone() };
                Ok((options, Some(Prediction::new(Box::new(session)))))
            }
        }
    }
}

impl std::fmt::Debug for StrategyOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StrategyOptions")
            .field("lambda", &self.lambda)
            .field("search_threads", &self.search_threads)
            .field(
                "predictor",
                &self.predictor.as_ref().map(|p| if p.is_ground_truth() { "ground truth" } else { "model" }),
            )
            .finish()
    }
}

/// An exploration strategy, by its name in every command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StrategyKind {
    /// Nearest frontier.
    Nearest,
    /// Next best view.
    Nbv,
    /// Frontier TSP.
    Tsp,
    /// Room guidance on the observed map (P² Explore without prediction).
    P2Observed,
    /// P² Explore: room guidance on the FPUNet-predicted map.
    P2,
    /// NBV with the information gain counted on the predicted map.
    Prebased,
    /// Viewpoint cover of the predicted map, toured (the predictive planner).
    P2Tour,
    /// Ground-truth oracle (evaluation only).
    Oracle,
}

impl StrategyKind {
    /// Parse a comma-separated list of names.
    pub fn parse_list(text: &str) -> Result<Vec<Self>, RegistryError> {
        text.split(',').map(str::trim).filter(|s| !s.is_empty()).map(Self::parse).collect()
    }
    /// Parse one name.
    pub fn parse(name: &str) -> Result<Self, RegistryError> {
        match name {
            "nearest" => Ok(Self::Nearest),
            "nbv" => Ok(Self::Nbv),
            "tsp" => Ok(Self::Tsp),
            "p2-observed" => Ok(Self::P2Observed),
            "p2" => Ok(Self::P2),
            "prebased" => Ok(Self::Prebased),
            "p2-tour" => Ok(Self::P2Tour),
            "oracle" => Ok(Self::Oracle),
            other => Err(RegistryError::UnknownStrategy(other.into())),
        }
    }
    /// The name [`StrategyKind::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Self::Oracle => "oracle",
            other => other.label(),
        }
    }
    /// Name as in reports; the oracle is marked as evaluation only.
    pub fn label(self) -> &'static str {
        match self {
            Self::Nearest => "nearest",
            Self::Nbv => "nbv",
            Self::Tsp => "tsp",
            Self::P2Observed => "p2-observed",
            Self::P2 => "p2",
            Self::Prebased => "prebased",
            Self::P2Tour => "p2-tour",
            Self::Oracle => "oracle (eval only)",
        }
    }
    /// Whether the strategy plans on the predicted map.
    pub fn needs_model(self) -> bool {
        matches!(self, Self::P2 | Self::Prebased | Self::P2Tour)
    }

    /// What a planning pass predicts for this strategy: the rooms of the
    /// prediction for `p2`'s room guidance (the others use no rooms), the
    /// whole floor for `p2-tour` (as it predicts alone).
    pub fn pass_spec(self, options: &StrategyOptions) -> PassSpec {
        PassSpec {
            rooms: (self == Self::P2).then(|| options.guidance().segment),
            whole_floor: self == Self::P2Tour && options.tour.whole_floor,
        }
    }

    /// A fresh strategy object (`None` for the oracle, which is not one).
    /// Predictive strategies fail without a predictor or when it cannot be
    /// built: they never run without prediction. `truth` is the simulated
    /// world, which only the ground-truth predictor reads.
    pub fn make(
        self,
        options: &StrategyOptions,
        truth: Option<&Grid>,
    ) -> Result<Option<Box<dyn Strategy>>, RegistryError> {
        let guidance = options.guidance();
        let predictor = || options.predictor(self.label(), truth);
        Ok(match self {
            Self::Nearest => Some(Box::new(Nearest)),
            Self::Nbv => Some(Box::new(Nbv::default())),
            Self::Tsp => Some(Box::new(FrontierTsp::default().with_search_threads(options.search_threads))),
            Self::P2Observed => Some(Box::new(P2Observed { guidance })),
            Self::P2 => Some(Box::new(P2::new(guidance, predictor()?))),
            Self::Prebased => Some(Box::new(Prebased::new(predictor()?))),
            Self::P2Tour => Some(Box::new(P2Tour::with_params(predictor()?, options.tour.clone()))),
            Self::Oracle => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_predictive_strategies_need_a_predictor() {
        let kinds = StrategyKind::parse_list("nearest, nbv,tsp,p2-observed,p2,prebased,p2-tour,oracle").unwrap();
        assert_eq!(kinds.len(), 8);
        for kind in kinds {
            assert_eq!(StrategyKind::parse(kind.label().trim_end_matches(" (eval only)")).unwrap(), kind);
            let made = kind.make(&StrategyOptions::default(), None);
            match (kind, kind.needs_model()) {
                (StrategyKind::Oracle, _) => assert!(matches!(made, Ok(None))),
                (_, true) => assert!(matches!(made, Err(RegistryError::NeedsModel(_)))),
                (_, false) => assert_eq!(made.unwrap().unwrap().name(), kind.label()),
            }
        }
        assert!(matches!(StrategyKind::parse("p3"), Err(RegistryError::UnknownStrategy(_))));
    }

    #[test]
    fn a_fleet_shares_one_predictor_and_the_ground_truth_needs_a_world() {
        let options = StrategyOptions { predictor: Some(PredictorSource::GroundTruth), ..Default::default() };
        assert!(matches!(options.for_fleet(None), Err(RegistryError::NoGroundTruth(_))));
        let world = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
        let (fleet, prediction) = options.for_fleet(Some(&world)).unwrap();
        assert!(prediction.unwrap().is_ground_truth());
        assert!(fleet.predictor.unwrap().is_ground_truth());
        assert!(matches!(StrategyOptions::default().for_fleet(None), Ok((_, None))));
    }

    #[test]
    fn every_strategy_of_a_fleet_uses_the_one_session() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let world = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
        let sessions = Arc::new(AtomicUsize::new(0));
        let counter = sessions.clone();
        let factory: PredictorFactory = Arc::new(move || {
            counter.fetch_add(1, Ordering::Relaxed);
            Ok(Box::new(GroundTruth::new(world.clone(), 8)) as Box<dyn Predictor>)
        });
        let options = StrategyOptions { predictor: Some(PredictorSource::Model(factory)), ..Default::default() };
        let (fleet, prediction) = options.for_fleet(None).unwrap();
        assert!(prediction.is_some());
        for kind in [StrategyKind::P2, StrategyKind::Prebased, StrategyKind::P2Tour, StrategyKind::P2] {
            assert!(kind.make(&fleet, None).unwrap().is_some());
        }
        assert_eq!(sessions.load(Ordering::Relaxed), 1, "one session for the fleet");
        // the options it came from still make a session per strategy
        assert!(StrategyKind::P2.make(&options, None).unwrap().is_some());
        assert_eq!(sessions.load(Ordering::Relaxed), 2);
    }
}
