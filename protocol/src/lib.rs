//! p2x-protocol: the wire protocol between robots and the coordinator.
//!
//! - [`msg`]: versioned messages (hello, map tiles, pose, goal, feedback,
//!   status) inside an [`msg::Envelope`] whose header never changes layout;
//! - [`codec`]: the one postcard encode / decode entry point, with size and
//!   version checks and drop counters;
//! - [`keys`]: Zenoh key expressions under `p2x/<fleet>/…`;
//! - [`bus`]: the `Bus` trait and its Zenoh, iceoryx2 and in-memory backends.

pub mod bus;
pub mod codec;
pub mod keys;
pub mod msg;

/// Version every wire message carries; peers with another version are refused.
pub const PROTOCOL_VERSION: u16 = 1;
