//! p2x-core: the pure, deterministic algorithms of p2x.
//!
//! Nothing here touches files, clocks, networks or threads: every input
//! (maps, poses, seeds) is passed in, so results are reproducible.
//!
//! The modules are layered; each uses only those on the layers below it
//! (checked by `tests/layers.rs`):
//!
//! | layer | modules | concern |
//! |---|---|---|
//! | 0 | [`rng`] | the seedable RNG |
//! | 1 | [`grid`] | occupancy grid, frames, raster passes, scans, rays, the merge rule |
//! | 2 | [`tsp`], [`frontier`], [`nav`], [`predict`] | tours, frontiers and clusters, path searches and pair costs, prediction windows and Algorithm 1 |
//! | 3 | [`rooms`] | segmentation (whole and incremental), the room graph, shared rooms |
//! | 4 | [`plan`] | what planners share: `Strategy`, `Candidates`, `PlanContext` |
//! | 5 | [`explore`] | the strategies and their registry |
//! | 6 | [`fleet`] | one fleet decision, the shared pass, room allocation |

pub mod explore;
pub mod fleet;
pub mod frontier;
pub mod grid;
pub mod nav;
pub mod plan;
pub mod predict;
pub mod rng;
pub mod rooms;
pub mod tsp;

pub use grid::{Cell, CellPos, Grid, GridError};
