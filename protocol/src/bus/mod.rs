//! The `Bus`: how robots and the coordinator reach each other, with three
//! backends behind one trait (Zenoh across hosts, iceoryx2 shared memory on
//! one host, in-memory for unit tests) and one conformance suite
//! (`tests/conformance.rs`) run against each.
//!
//! Routes, not key expressions, are the interface: each backend maps them to
//! its own names (Zenoh keys in [`crate::keys`], iceoryx2 service names).
//! Every backend encodes through [`crate::codec`] and decodes with the
//! receiving side's [`Counters`], so bad bytes are dropped and counted.

use std::sync::Arc;

use crate::codec::{CounterSnapshot, Counters};
use crate::msg::{Envelope, RobotId};

pub mod buffers;
pub mod iceoryx;
pub mod inbox;
pub mod memory;
pub mod tls_check;
pub mod tls_probe;
pub mod zenoh;

/// Where a message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Route {
    /// From robot `id` to the coordinator.
    Uplink(RobotId),
    /// From the coordinator to robot `id`.
    Downlink(RobotId),
    /// From the coordinator to everyone.
    Status,
    /// From robot `id`'s sensor bridge to its agent (scans).
    Sensor(RobotId),
}

impl Route {
    /// The robot whose messages this route carries: its own id, or 0 for
    /// the coordinator's status (every sender stamps its header so).
    pub fn robot(self) -> RobotId {
        match self {
            Route::Uplink(id) | Route::Downlink(id) | Route::Sensor(id) => id,
            Route::Status => 0,
        }
    }
}

/// What to listen to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Listen {
    /// Every robot's uplink (the coordinator).
    Uplinks,
    /// One robot's uplink (an observer of that robot, the transport
    /// benchmark's two sides, which must not hear themselves).
    Uplink(RobotId),
    /// One robot's downlink.
    Downlink(RobotId),
    /// The coordinator's status.
    Status,
    /// One robot's sensor bridge.
    Sensor(RobotId),
}

impl Listen {
    /// Whether a message sent on `route` reaches this listener.
    pub fn hears(&self, route: Route) -> bool {
        match (self, route) {
            (Listen::Uplinks, Route::Uplink(_)) | (Listen::Status, Route::Status) => true,
            (Listen::Uplink(a), Route::Uplink(b))
            | (Listen::Downlink(a), Route::Downlink(b))
            | (Listen::Sensor(a), Route::Sensor(b)) => *a == b,
            _ => false,
        }
    }
}

/// A robot appearing or disappearing (Zenoh liveliness).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// The robot's token appeared.
    Joined(RobotId),
    /// The robot's token is gone (process ended, link lost).
    Left(RobotId),
}

/// Why a bus operation failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The message could not be encoded.
    #[error(transparent)]
    Encode(#[from] crate::codec::EncodeError),
    /// The transport refused or failed.
    #[error("{backend}: {reason}")]
    Transport {
        /// Which backend.
        backend: &'static str,
        /// What it said.
        reason: String,
    },
}

impl BusError {
    pub(crate) fn transport(backend: &'static str, reason: impl std::fmt::Display) -> Self {
        BusError::Transport { backend, reason: reason.to_string() }
    }
}

/// Something that keeps a robot's presence announced while it lives.
pub trait PresenceToken: Send {}
impl<T: Send> PresenceToken for T {}

pub use inbox::{inbox, Inbox, InboxSender};

/// A message bus between robots and the coordinator.
pub trait Bus: Send + Sync {
    /// Backend name for logs ("zenoh", "iceoryx2", "memory").
    fn name(&self) -> &'static str;
    /// Send `message` on `route`. Map data must not be dropped: backends
    /// block (Zenoh `CongestionControl::Block`, iceoryx2 retry) rather than lose it.
    fn send(&self, route: Route, message: &Envelope) -> Result<(), BusError>;
    /// Send a map tile of `head` with `len` packed bytes that `fill` writes
    /// in order: in place in the outgoing message where the backend can
    /// (iceoryx2's loaned sample), else into one buffer that is then sent.
    /// The message is the one [`Bus::send`] would send for that tile.
    fn send_tile(
        &self,
        route: Route,
        head: crate::codec::TileHead,
        len: usize,
        fill: &mut dyn FnMut(&mut crate::codec::TileWriter<'_>),
    ) -> Result<(), BusError> {
        let packed = crate::codec::fill_tile(len, fill)?;
        let tile = crate::msg::MapTile { seq: head.seq, tx: head.tx, ty: head.ty, packed: packed.into() };
        self.send(route, &Envelope::new(head.robot, crate::msg::Message::MapTile(tile)))
    }
    /// Start listening; the inbox gets every message sent on a matching
    /// route from now on (undecodable ones are dropped and counted).
    fn listen(&self, what: Listen) -> Result<Inbox, BusError>;
    /// [`Bus::listen`] for a reader that keeps reading: where the backend
    /// can (iceoryx2), the inbox's reader drains the transport and waits on
    /// its wake-up itself, with no thread in between, and a sender blocks
    /// while the listener's buffer is full and unread (map data is never
    /// dropped). Elsewhere the same as `listen`.
    fn listen_direct(&self, what: Listen) -> Result<Inbox, BusError> {
        self.listen(what)
    }
    /// Announce robot `id` as present until the token is dropped; `None`
    /// where the backend has no presence (the coordinator then relies on
    /// silence timeouts alone).
    fn announce(&self, id: RobotId) -> Result<Option<Box<dyn PresenceToken>>, BusError>;
    /// Presence events, or `None` where the backend has none.
    fn presence(&self) -> Result<Option<Inbox<Presence>>, BusError>;
    /// What this side has received so far.
    fn counters(&self) -> CounterSnapshot;
    /// From now on, drop unread what a robot sends beyond `budget` (each
    /// robot its own buckets, named by its key; counted as `over_budget`).
    fn set_sender_budget(&self, budget: crate::codec::SenderBudget);
    /// (robot, version) of messages dropped since the last call because the
    /// sender speaks another protocol version.
    fn take_version_mismatches(&self) -> Vec<(RobotId, u16)>;
}

/// Shared receive counters of a backend.
pub(crate) type SharedCounters = Arc<Counters>;
