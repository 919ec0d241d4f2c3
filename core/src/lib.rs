//! p2x-core: the pure, deterministic algorithms of p2x.
//!
//! Nothing here touches files, clocks, networks or threads: every input
//! (maps, poses, seeds) is passed in, so results are reproducible.

pub mod frontier;
pub mod grid;
pub mod nav;
pub mod rng;
pub mod segment;
pub mod strategy;
pub mod tsp;

pub use grid::{Cell, CellPos, Grid, GridError};
