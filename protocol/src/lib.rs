//! p2x-protocol: the wire protocol between robots and the coordinator.
//!
//! - [`msg`]: versioned messages (hello, map tiles, pose, goal, feedback,
//!   status) inside an [`msg::Envelope`] whose header never changes layout;
//! - [`codec`]: the one postcard encode / decode entry point, with size and
//!   version checks and drop counters;
//! - [`validate`]: the bounds every decoded message must keep;
//! - [`wire_bytes`]: large fields that borrow their receive buffer;
//! - [`fuzz`]: a seeded structure-aware generator of hostile input;
//! - [`keys`]: Zenoh key expressions under `p2x/<fleet>/…`;
//! - [`bus`]: the `Bus` trait and its Zenoh, iceoryx2 and in-memory backends.

pub mod bus;
pub mod codec;
pub mod copy;
pub mod fuzz;
pub mod keys;
pub mod msg;
pub mod ros2;
pub mod validate;
pub mod wire_bytes;

/// Version every wire message carries; peers with another version are refused.
/// Version 2 added the [`codec::MAGIC`] header bytes and the message bounds;
/// version 3 the map sequence number in `Hello`; version 4 the plan of a
/// `Goal` and the plan statuses of `Feedback`.
pub const PROTOCOL_VERSION: u16 = 4;
