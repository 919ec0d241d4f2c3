//! p2x-core: the pure, deterministic algorithms of p2x.
//!
//! Nothing here touches files, clocks, networks or threads: every input
//! (maps, poses, seeds) is passed in, so results are reproducible.

pub mod allocate;
pub mod clusters;
pub mod fleet;
pub mod frames;
pub mod frontier;
pub mod grid;
pub mod merge;
pub mod nav;
pub mod p2;
pub mod paircost;
pub mod predict;
pub mod predicted;
pub mod raster;
pub mod rays;
pub mod registry;
pub mod rng;
pub mod rooms;
pub mod scan;
pub mod segment;
pub mod segment_incr;
pub mod strategy;
pub mod tour;
pub mod tsp;
mod tsp_merge;
pub mod tsplib;
pub mod warm;

pub use grid::{Cell, CellPos, Grid, GridError};
