//! The planning arguments that `p2x daemon` and `p2x explore` share: one
//! struct, flattened into both, so the two never drift apart.

use anyhow::{bail, Result};
use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_core::fleet::allocate::SplitRule;
use p2x_core::fleet::PlanParams;

use crate::model_args::ModelArgs;

/// How the fleet plans: strategy, its weight, its model, claims and rooms.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanningArgs {
    /// Strategy of every robot: nearest, nbv, tsp, p2-observed, p2, prebased, p2-tour.
    #[arg(long, default_value = "tsp", value_parser = strategy)]
    pub strategy: StrategyKind,
    /// Room-order weight λ of p2-observed and p2 (paper: 0.08).
    #[arg(long, value_parser = crate::bounds::weight, default_value_t = 0.08)]
    pub lambda: f64,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Frontiers within this distance (m) of another robot's goal are left to it.
    #[arg(long, value_parser = crate::bounds::metres, default_value_t = 6.0)]
    pub claim_radius: f64,
    /// Divide the rooms with frontiers among the robots at every planning
    /// pass (min-makespan tours over the room graph); each robot picks among
    /// its own rooms' frontiers first, claims the fallback.
    #[arg(long)]
    pub room_allocation: bool,
    /// Split the frontier clusters among the robots at every planning pass,
    /// each robot's share starting at its goal (or where it stands):
    /// `makespan` (one open tour per robot, the longest as short as can be)
    /// or `nearest` (each cluster to the robot nearest to it). Each robot
    /// picks among its own clusters first, claims the fallback.
    /// `viewpoints` (with `p2-tour`): the predicted floor's viewpoint cover
    /// split into one least-makespan tour per robot, each robot covering
    /// what its tour sees (other strategies: `makespan`).
    #[arg(long, value_parser = crate::planning_args::split_rule)]
    pub tour_split: Option<SplitRule>,
    /// Path-cost searches run at once by the tour strategies and the
    /// planning pass (default: the cores, at most 4; the costs and so the
    /// plans are the same for any number).
    #[arg(long, value_parser = crate::bounds::threads)]
    pub search_threads: Option<usize>,
}

/// A tour-split rule, checked when the arguments are parsed.
pub fn split_rule(name: &str) -> Result<SplitRule, String> {
    SplitRule::parse(name).ok_or_else(|| format!("unknown tour-split rule `{name}` (makespan, nearest, viewpoints)"))
}

/// A strategy name, checked when the arguments are parsed.
fn strategy(name: &str) -> Result<StrategyKind, String> {
    StrategyKind::parse(name).map_err(|e| e.to_string())
}

impl PlanningArgs {
    /// The strategy, unless it is the oracle (evaluation only: it sees the
    /// ground truth and cannot run a fleet).
    pub fn fleet_strategy(&self) -> Result<StrategyKind> {
        if self.strategy == StrategyKind::Oracle {
            bail!("the oracle sees ground truth and cannot coordinate a fleet: use `p2x bench --strategy oracle`");
        }
        Ok(self.strategy)
    }

    /// The strategy's options; the model only for the predictive strategies.
    pub fn options(&self) -> Result<StrategyOptions> {
        let predictor = if self.strategy.needs_model() { Some(self.model.source(1)?) } else { None };
        Ok(StrategyOptions {
            lambda: self.lambda,
            predictor,
            search_threads: crate::shared_cores(self.search_threads, 1),
            ..Default::default()
        })
    }

    /// The fleet's planning parameters.
    pub fn plan(&self) -> PlanParams {
        PlanParams {
            claim_radius_m: self.claim_radius,
            allocate_rooms: self.room_allocation,
            split_tours: self.tour_split,
            ..PlanParams::default()
        }
    }

    /// The same arguments on another `p2x` command line (a child daemon).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--strategy".into(),
            self.strategy.name().into(),
            "--lambda".into(),
            self.lambda.to_string(),
            "--claim-radius".into(),
            self.claim_radius.to_string(),
        ];
        if self.room_allocation {
            v.push("--room-allocation".into());
        }
        if let Some(rule) = self.tour_split {
            v.extend(["--tour-split".into(), rule.name().into()]);
        }
        if let Some(n) = self.search_threads {
            v.extend(["--search-threads".into(), n.to_string()]);
        }
        v.extend(self.model.to_args());
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(flatten)]
        planning: PlanningArgs,
    }

    #[test]
    fn the_arguments_round_trip_through_a_child_command_line() {
        let a = Cli::parse_from([
            "p2x",
            "--strategy",
            "p2",
            "--lambda",
            "0.2",
            "--room-allocation",
            "--tour-split",
            "nearest",
            "--claim-radius",
            "3",
        ]);
        let b = Cli::parse_from(std::iter::once("p2x".to_string()).chain(a.planning.to_args()));
        assert_eq!(format!("{:?}", a.planning), format!("{:?}", b.planning));
        assert_eq!(b.planning.strategy, StrategyKind::P2);
        assert!(b.planning.plan().allocate_rooms);
        assert_eq!(b.planning.plan().split_tours, Some(SplitRule::Nearest));
    }

    #[test]
    fn a_bad_strategy_is_refused_at_parse_time_and_the_oracle_by_the_fleet() {
        let err = Cli::try_parse_from(["p2x", "--strategy", "greedy"]).unwrap_err().to_string();
        assert!(err.contains("greedy"), "{err}");
        let oracle = Cli::parse_from(["p2x", "--strategy", "oracle"]);
        assert!(oracle.planning.fleet_strategy().is_err());
    }
}
