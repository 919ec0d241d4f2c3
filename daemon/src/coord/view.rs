//! What the live views (web page, Foxglove, MCAP, ROS 2) see of the
//! coordinator: a [`ViewFrame`] borrowed from its state, with the tiles
//! merged since the last frame and when each was merged.

use std::time::Instant;

use p2x_core::{CellPos, Grid};
use p2x_protocol::msg::RobotId;

use super::Coordinator;

/// Merged tiles at most kept between two frames (a view that never asks
/// for frames costs bounded memory; the oldest are then forgotten).
const MAX_LOGGED_TILES: usize = 1 << 16;

/// What the coordinator keeps for the views while watched.
#[derive(Debug, Default)]
pub(crate) struct ViewLog {
    /// Tiles merged since the last frame: (tx, ty, when).
    tiles: Vec<(u32, u32, Instant)>,
    /// Bumped whenever the merged map's rooms are segmented again.
    pub(crate) rooms_version: u64,
    /// Rooms of the last pass's prediction, and their version.
    predicted_rooms: Option<Vec<u32>>,
    predicted_version: u64,
    /// The last pass's predicted map, and its version (bumped when it changes).
    predicted_map: Option<Grid>,
    predicted_map_version: u64,
}

impl ViewLog {
    pub(crate) fn merged(&mut self, tx: u32, ty: u32, now: Instant) {
        if self.tiles.len() < MAX_LOGGED_TILES {
            self.tiles.push((tx, ty, now));
        }
    }
    pub(crate) fn predicted(&mut self, rooms: &[u32]) {
        self.predicted_rooms = Some(rooms.to_vec());
        self.predicted_version += 1;
    }
    pub(crate) fn predicted_map(&mut self, map: &Grid) {
        if self.predicted_map.as_ref() != Some(map) {
            self.predicted_map = Some(map.clone());
            self.predicted_map_version += 1;
        }
    }
}

/// One robot as the views show it.
#[derive(Debug, Clone)]
pub struct RobotView<'a> {
    /// Id.
    pub id: RobotId,
    /// Name from its hello.
    pub name: &'a str,
    /// Last reported cell.
    pub at: CellPos,
    /// Cells it reported, in order.
    pub trail: &'a [CellPos],
    /// Its current goal's target.
    pub goal: Option<CellPos>,
    /// The route sent with that goal (empty without one).
    pub route: &'a [CellPos],
    /// The tour that goal was chosen from, the next stop first (empty
    /// without one, or for a strategy that keeps no tour).
    pub tour: &'a [CellPos],
    /// Path it reported (m).
    pub path_m: f64,
}

/// The coordinator's state as the live views need it, at one instant.
#[derive(Debug)]
pub struct ViewFrame<'a> {
    /// Seconds since the coordinator started.
    pub elapsed_s: f64,
    /// The merged map.
    pub map: &'a Grid,
    /// Tiles merged since the last frame (tx, ty, when), in merge order.
    pub merged_tiles: Vec<(u32, u32, Instant)>,
    /// Room per cell of the last segmentation of the merged map, with a
    /// version that changes whenever it is segmented again.
    pub rooms: Option<(u64, &'a [u32])>,
    /// Room per cell of the last pass's predicted map (`p2`), versioned.
    pub predicted_rooms: Option<(u64, &'a [u32])>,
    /// The last pass's predicted map (strategies that predict), versioned.
    pub predicted: Option<(u64, &'a Grid)>,
    /// Frontier cells (indices into the map).
    pub frontier: Vec<usize>,
    /// Registered robots.
    pub robots: Vec<RobotView<'a>>,
    /// No frontier is left.
    pub finished: bool,
}

impl Coordinator {
    /// Keep what the live views need from now on (tile merge times, the
    /// predicted rooms); without it [`Coordinator::view_frame`] still
    /// works, with no merged tiles listed.
    pub fn watch(&mut self) {
        self.view.get_or_insert_with(ViewLog::default);
    }

    /// The state for the views, taking the tiles merged since the last
    /// call; `None` before the first robot gave the map its frame.
    pub fn view_frame(&mut self, now: Instant) -> Option<ViewFrame<'_>> {
        let merged_tiles = self.view.as_mut().map(|v| std::mem::take(&mut v.tiles)).unwrap_or_default();
        let map = self.merged.as_ref()?;
        let log = self.view.as_ref();
        let rooms_version = log.map_or(0, |v| v.rooms_version);
        let robots = self
            .robots
            .values()
            .map(|r| RobotView {
                id: r.id,
                name: &r.name,
                at: r.at,
                trail: &r.trail,
                goal: r.goal.as_ref().map(|g| g.target),
                route: r.goal.as_ref().map_or(&[], |g| &g.route),
                tour: r.goal.as_ref().map_or(&[], |g| &g.tour),
                path_m: r.path_m,
            })
            .collect();
        Some(ViewFrame {
            elapsed_s: now.saturating_duration_since(self.started).as_secs_f64(),
            map,
            merged_tiles,
            rooms: self.rooms.as_deref().map(|r| (rooms_version, r)),
            predicted_rooms: log.and_then(|v| v.predicted_rooms.as_deref().map(|r| (v.predicted_version, r))),
            predicted: log.and_then(|v| v.predicted_map.as_ref().map(|m| (v.predicted_map_version, m))),
            frontier: self.derived.frontier_cells(),
            robots,
            finished: self.finished,
        })
    }
}
