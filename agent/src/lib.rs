//! p2x-agent: one robot of the fleet.
//!
//! - [`tiles`]: the robot's grid as 64×64 wire tiles and back;
//! - [`machine`]: the agent as a state machine, `step(event, now)`;
//! - [`runner`]: the agent loop — scan into the local grid, publish changed
//!   tiles and the pose, follow the coordinator's goals with A* on its own
//!   map, report feedback, and explore alone (nearest frontier) while the
//!   coordinator is silent, re-registering and resyncing when it returns.
//!   Observations come from the simulator or, for real robots, from `Scan`
//!   messages a robot bridge publishes on `p2x/<fleet>/robot/<id>/scan`.

pub mod machine;
pub mod ros2;
pub mod runner;
pub mod tiles;

pub use machine::{Agent, AgentEvent, AgentOutputs};
pub use runner::{run_agent, run_with, AgentConfig, AgentError, AgentReport, Sensing};
