//! p2x-sim: worlds (every file format in the shared data, seeded clutter, a
//! procedural building generator), LiDAR simulation, the mission runner, the
//! oracle, rendering and the benchmark behind `p2x bench`.

pub mod load;
pub mod world;

pub use load::{load_world, LoadError};
pub use world::{World, WorldFormat};
pub mod bench;
pub mod bound;
pub mod clutter;
pub mod dataset;
pub mod fleet;
pub mod generate;
pub mod lidar;
pub mod mission;
pub mod oracle;
pub mod render;
pub mod segeval;
