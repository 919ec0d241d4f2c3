//! What a planning pass shares: what it derives from the merged map, kept
//! from pass to pass, and the fleet's one model session.

use crate::error::{CoordError, Result};
use p2x_core::frontier::clusters::FrontierClusters;
use p2x_core::frontier::FrontierSet;
use p2x_core::nav::free_components;
use p2x_core::Grid;

use super::rooms::{BlockCells, MapUpdate};
use super::{Coordinator, CoordinatorConfig};

/// What the planning passes derive from the merged map, kept from pass to
/// pass: the frontier (brought up to date with the blocks merged since),
/// the frontier's clusters (brought up to date from the last ones when a
/// block was merged since) and the free components (found again only when
/// a block was merged since they were found).
#[derive(Debug, Default)]
pub(super) struct MapDerived {
    /// The merged map's frontier cells, kept up to date tile by tile (built
    /// on first use; `None` again whenever the map is replaced).
    frontier: Option<FrontierSet>,
    /// Blocks merged since the frontier set was last brought up to date.
    dirty: Vec<(u32, u32, u32, u32)>,
    /// Bumped at every merged block and when the map is replaced.
    version: u64,
    clusters: Option<(u64, FrontierClusters)>,
    components: Option<(u64, Vec<u32>)>,
    /// Blocks merged since the last segmentation request.
    segment_dirty: Vec<(u32, u32, u32, u32)>,
    /// Whether the segmenter has had the whole map (since it was replaced).
    segmenter_synced: bool,
}

impl MapDerived {
    /// A block (row, col, width, height) of the merged map was merged.
    pub(super) fn merged(&mut self, block: (u32, u32, u32, u32)) {
        self.dirty.push(block);
        if self.segmenter_synced {
            self.segment_dirty.push(block);
        }
        self.version += 1;
    }

    /// What the segmenter's copy needs to catch up with `merged`: the whole
    /// map the first time (and after [`MapDerived::resync_segmenter`] or a
    /// reset), else the cells of the blocks merged since the last update.
    pub(super) fn segment_update(&mut self, merged: &Grid) -> MapUpdate {
        if !std::mem::replace(&mut self.segmenter_synced, true) {
            self.segment_dirty.clear();
            return MapUpdate::Whole(merged.clone());
        }
        // a tile merged again since is sent once
        self.segment_dirty.sort_unstable();
        self.segment_dirty.dedup();
        let blocks = self.segment_dirty.drain(..).map(|b| BlockCells::of(merged, b)).collect();
        MapUpdate::Blocks(blocks)
    }

    /// The next segmenter update sends the whole map.
    pub(super) fn resync_segmenter(&mut self) {
        self.segmenter_synced = false;
        self.segment_dirty.clear();
    }

    /// The merged map was replaced (a resumed state): everything is found again.
    pub(super) fn reset(&mut self) {
        let version = self.version + 1;
        *self = Self { version, ..Self::default() };
    }

    /// The merged map's frontier cells (ascending), the set brought up to
    /// date with the blocks merged since it was last used (built in full
    /// the first time).
    pub(super) fn frontier(&mut self, merged: &Grid, config: &CoordinatorConfig) -> Vec<usize> {
        let ignore = config.plan.frontier.ignore_wall_holes;
        match &mut self.frontier {
            Some(s) => {
                // a tile merged again since is looked at once
                self.dirty.sort_unstable();
                self.dirty.dedup();
                s.update_blocks(merged, &self.dirty);
            }
            None => self.frontier = Some(FrontierSet::new(merged, ignore)),
        }
        self.dirty.clear();
        self.frontier.as_ref().map(FrontierSet::cells).unwrap_or_default()
    }

    /// The frontier cells as last brought up to date (none before the first pass).
    pub(super) fn frontier_cells(&self) -> Vec<usize> {
        self.frontier.as_ref().map(FrontierSet::cells).unwrap_or_default()
    }

    /// Bring the frontier's clusters (of `frontier`, from
    /// [`MapDerived::frontier`] since the last merge) and, with
    /// `components`, the free components up to date; they are then in
    /// [`MapDerived::shared`].
    pub(super) fn refresh(&mut self, merged: &Grid, frontier: &[usize], config: &CoordinatorConfig, components: bool) {
        let v = self.version;
        if self.clusters.as_ref().is_none_or(|(at, _)| *at != v) {
            let fp = &config.plan.frontier;
            // from the last clusters: only the groups the merges changed are found again
            let clusters = match &self.clusters {
                Some((_, last)) => last.updated(merged, frontier),
                None => FrontierClusters::new(merged, frontier, fp.link_cells, fp.max_extent_cells),
            };
            self.clusters = Some((v, clusters));
        }
        if components && self.components.as_ref().is_none_or(|(at, _)| *at != v) {
            self.components = Some((v, free_components(merged).0));
        }
    }

    /// The clusters and the components (where asked for) of the last
    /// [`MapDerived::refresh`], if the map has not changed since.
    pub(super) fn shared(&self) -> (Option<&FrontierClusters>, Option<&[u32]>) {
        let now = |at: &u64| *at == self.version;
        let clusters = self.clusters.as_ref().filter(|(at, _)| now(at)).map(|(_, c)| c);
        let components = self.components.as_ref().filter(|(at, _)| now(at)).map(|(_, c)| c.as_slice());
        (clusters, components)
    }
}

impl Coordinator {
    /// Set up the fleet's one model session once, before the first strategy
    /// is made: every robot's strategy and the pass's prediction share it.
    pub(crate) fn share_model(&mut self) -> Result<()> {
        if !self.fleet_ready && self.config.strategy.needs_model() {
            let (options, prediction) = self.config.options.for_fleet(self.config.truth.as_deref())?;
            self.config.options = options;
            self.prediction = prediction;
        }
        self.fleet_ready = true;
        Ok(())
    }
    /// A fresh strategy instance for one robot.
    pub(crate) fn fleet_strategy(&self) -> Result<Box<dyn p2x_core::plan::Strategy>> {
        let kind = self.config.strategy;
        kind.make(&self.config.options, self.config.truth.as_deref())?.ok_or(CoordError::NoFleetMode(kind.name()))
    }
}
