//! What a planning pass shares: the merged map's frontier kept up to date,
//! and the fleet's one model session.

use crate::error::{CoordError, Result};
use p2x_core::frontier::FrontierSet;
use p2x_core::Grid;

use super::{Coordinator, CoordinatorConfig};

/// The merged map's frontier cells: the set brought up to date with the
/// blocks merged since it was last used (built in full the first time).
pub(super) fn frontier_now(
    set: &mut Option<FrontierSet>,
    dirty: &mut Vec<(u32, u32, u32, u32)>,
    merged: &Grid,
    config: &CoordinatorConfig,
) -> Vec<usize> {
    let ignore = config.plan.frontier.ignore_wall_holes;
    match set {
        Some(s) => s.update_blocks(merged, dirty),
        None => *set = Some(FrontierSet::new(merged, ignore)),
    }
    dirty.clear();
    set.as_ref().map(FrontierSet::cells).unwrap_or_default()
}

impl Coordinator {
    /// Set up the fleet's one model session once, before the first strategy
    /// is made: every robot's strategy and the pass's prediction share it.
    pub(crate) fn share_model(&mut self) -> Result<()> {
        if !self.fleet_ready && self.config.strategy.needs_model() {
            let (options, prediction) = self.config.options.for_fleet(None)?;
            self.config.options = options;
            self.prediction = prediction;
        }
        self.fleet_ready = true;
        Ok(())
    }
    /// A fresh strategy instance for one robot.
    pub(crate) fn fleet_strategy(&self) -> Result<Box<dyn p2x_core::strategy::Strategy>> {
        let kind = self.config.strategy;
        kind.make(&self.config.options, None)?.ok_or(CoordError::NoFleetMode(kind.name()))
    }
}
