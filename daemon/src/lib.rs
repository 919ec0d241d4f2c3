//! The p2x coordinator as a library: the fleet's registry, merged grid,
//! planning cycle (one shared planning pass per cycle), goal assignment,
//! status, heartbeat and saved state (`coord`), and its run loop over a
//! [`p2x_protocol::bus::Bus`]; a fleet mission of the coordinator and
//! simulated agents in one thread on a fake clock (`lockstep`). The `p2x`
//! binary (`cli/`) wires it to the command line.

pub mod coord;
pub mod error;
pub mod lockstep;
pub mod view;
