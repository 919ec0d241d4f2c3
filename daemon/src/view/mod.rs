//! Live views of the coordinator: whatever watches it implements
//! [`Observer`] and is handed a [`ViewFrame`] by the run loop at most every
//! [`OBSERVE_EVERY`] (and once at the end). The web page ([`web`], fed by a
//! [`hub::WebHub`]), Foxglove and MCAP ([`foxglove`]) and ROS 2
//! ([`ros2`]) are observers.

pub mod foxglove;
pub mod hub;
pub mod ros2;
pub mod web;

use std::sync::Arc;
use std::time::{Duration, Instant};

use p2x_core::{Cell, Grid};
use p2x_protocol::msg::CoordinatorStatus;

pub use crate::coord::{RobotView, ViewFrame};

/// The run loop hands observers a frame at most this often.
pub const OBSERVE_EVERY: Duration = Duration::from_millis(100);

/// Something that watches the coordinator. It runs on the coordinator's
/// loop: it copies what it needs and returns, and does its I/O elsewhere.
pub trait Observer: Send {
    /// The state now, with the last status the coordinator published.
    fn observe(&mut self, frame: &ViewFrame<'_>, status: Option<&CoordinatorStatus>);
    /// The final state (`None` if no robot ever gave the map a frame), once
    /// at the end: publish it and close what is open.
    fn finish(&mut self, frame: Option<&ViewFrame<'_>>, status: Option<&CoordinatorStatus>) {
        if let Some(frame) = frame {
            self.observe(frame, status);
        }
    }
}

/// Several observers as one.
#[derive(Default)]
pub struct Observers(pub Vec<Box<dyn Observer>>);

impl Observer for Observers {
    fn observe(&mut self, frame: &ViewFrame<'_>, status: Option<&CoordinatorStatus>) {
        for o in &mut self.0 {
            o.observe(frame, status);
        }
    }
    fn finish(&mut self, frame: Option<&ViewFrame<'_>>, status: Option<&CoordinatorStatus>) {
        for o in &mut self.0 {
            o.finish(frame, status);
        }
    }
}

/// The web page's observer: brings its hub up to date.
pub struct WebObserver(pub Arc<hub::WebHub>);

impl Observer for WebObserver {
    fn observe(&mut self, frame: &ViewFrame<'_>, status: Option<&CoordinatorStatus>) {
        self.0.update(frame, status);
    }
}

/// The map's cells as ROS occupancy values, row by row: −1 unknown, 0
/// free, 100 occupied (what an `OccupancyGrid` and Foxglove's int8 grid carry).
pub fn occupancy_values(map: &Grid) -> impl Iterator<Item = i8> + '_ {
    map.cells().iter().map(|c| match c {
        Cell::Unknown => -1,
        Cell::Free => 0,
        Cell::Occupied => 100,
    })
}

/// When a whole map goes out again: once it changed, at most every
/// `every`, at once at the end, and (with `again`) also unchanged after that long.
#[derive(Debug, Clone)]
pub struct MapPacing {
    every: Duration,
    again: Option<Duration>,
    sent: Option<Instant>,
    dirty: bool,
}

impl MapPacing {
    /// Pacing at most every `every`, repeating an unchanged map after `again`.
    pub fn new(every: Duration, again: Option<Duration>) -> Self {
        Self { every, again, sent: None, dirty: true }
    }

    /// Whether to send the map now, given whether tiles were merged since
    /// the last frame; a `true` counts as sent.
    pub fn due(&mut self, merged: bool, at_the_end: bool) -> bool {
        let stale = self.sent.zip(self.again).is_some_and(|(t, again)| t.elapsed() >= again);
        self.dirty |= merged || stale;
        let due = self.dirty && (at_the_end || self.sent.is_none_or(|t| t.elapsed() >= self.every));
        if due {
            self.sent = Some(Instant::now());
            self.dirty = false;
        }
        due
    }
}
