//! `p2x agent`: one simulated robot as a process.

use std::path::PathBuf;

use anyhow::{Context, Result};
use std::sync::atomic::{AtomicBool, Ordering};

use p2x_agent::ros2::{run_bridge, BridgeConfig};
use p2x_agent::runner::{run_with, Sensing};
use p2x_agent::AgentConfig;

use crate::shell_args::{parse_cell, parse_start, TransportArgs, WorldArgs};

/// Arguments of `p2x agent`.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    #[command(flatten)]
    pub transport: TransportArgs,
    #[command(flatten)]
    pub world: WorldArgs,
    /// Robot id, unique in the fleet (1, 2, …).
    #[arg(long, default_value_t = 1)]
    pub id: u32,
    /// Start as ROW,COL in the world's own pixels.
    #[arg(long, conflicts_with = "start_cell")]
    pub start: Option<String>,
    /// Start as ROW,COL grid cell (default: the world's seeded random start).
    #[arg(long)]
    pub start_cell: Option<String>,
    /// sim: a simulated LiDAR on the world, the agent drives; bridge: scans
    /// arrive on `p2x/<fleet>/robot/<id>/scan` from a robot (or its bridge),
    /// which drives itself along the goals' routes; ros2: the robot's
    /// `LaserScan` and `PoseStamped` over ROS 2 (`--ros2`, default domain 0),
    /// its goals published back. With bridge and ros2 the world only sets the map frame.
    #[arg(long, default_value = "sim")]
    pub sensor: String,
    /// Moves per second (0 = as fast as the robot can plan).
    #[arg(long, value_parser = crate::bounds::rate_or_zero_hz, default_value_t = 0.0)]
    pub step_hz: f64,
    /// Map tile and pose publications per second.
    #[arg(long, value_parser = crate::bounds::rate_hz, default_value_t = 10.0)]
    pub publish_hz: f64,
    /// Explore alone after this many seconds without the coordinator.
    #[arg(long, value_parser = crate::bounds::positive_seconds, default_value_t = 3.0)]
    pub solo_after: f64,
    /// Write the driven path (one ROW,COL cell per line) here at the end.
    #[arg(long)]
    pub path_out: Option<PathBuf>,
    /// Write the robot's own map as ASCII here at the end.
    #[arg(long)]
    pub map_out: Option<PathBuf>,
    #[command(flatten)]
    pub ros2: crate::live_args::Ros2Args,
}

/// Run the agent.
pub fn run(args: &AgentArgs) -> Result<()> {
    crate::shell_args::init_logging();
    let world = args.world.load()?;
    let bus = args.transport.open()?;
    let config = AgentConfig {
        id: args.id,
        name: format!("{}-{}", args.sensor, args.id),
        step_hz: args.step_hz,
        publish_hz: args.publish_hz,
        solo_after_s: args.solo_after,
        ..AgentConfig::default()
    };
    let shutdown = crate::shell_args::shutdown_on_signals()?;
    let sensing = match args.sensor.as_str() {
        "sim" => Sensing::Simulated {
            truth: &world.grid,
            start: match (&args.start, &args.start_cell) {
                (Some(s), _) => parse_start(&world, s)?,
                (None, Some(s)) => parse_cell(&world, s)?,
                (None, None) => {
                    p2x_sim::bench::random_start(&world, args.world.seed).context("the world has no free cell")?
                }
            },
        },
        "bridge" | "ros2" => Sensing::Bridge { frame: &world.grid },
        other => anyhow::bail!("unknown --sensor `{other}` (sim, bridge, ros2)"),
    };
    let report = if args.sensor == "ros2" {
        let bridge = BridgeConfig {
            id: args.id,
            domain: args.ros2.ros2.unwrap_or(0),
            prefix: args.ros2.ros2_prefix.clone(),
            link: args.ros2.link(args.transport.zenoh_config.as_deref()),
        };
        let stop = AtomicBool::new(false);
        let bus = bus.as_ref();
        std::thread::scope(|s| -> Result<_> {
            let ros = s.spawn(|| {
                let r = run_bridge(bus, &bridge, &world.grid, &stop);
                if r.is_err() {
                    shutdown.store(true, Ordering::Relaxed); // no bridge, no robot
                }
                r
            });
            let report = run_with(bus, &config, sensing, &shutdown);
            stop.store(true, Ordering::Relaxed);
            let counters = ros.join().map_err(|_| anyhow::anyhow!("the ROS 2 bridge panicked"))??;
            tracing::info!("robot {}: ROS 2 bridge {counters:?}", args.id);
            Ok(report?)
        })?
    } else {
        run_with(bus.as_ref(), &config, sensing, &shutdown)?
    };
    tracing::info!(
        "robot {}: {:.1} m, {} goals ({} alone), {} tiles sent",
        args.id,
        report.path_m,
        report.goals,
        report.solo_goals,
        report.tiles_sent
    );
    if let Some(path) = &args.path_out {
        let text: String = report.path.iter().map(|p| format!("{},{}\n", p.row, p.col)).collect();
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.map_out {
        std::fs::write(path, report.map.to_ascii()).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
