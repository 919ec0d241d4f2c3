//! Arguments the fleet commands share: which world, which transport.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use p2x_protocol::bus::iceoryx::IceoryxBus;
use p2x_protocol::bus::zenoh::{ZenohBus, ZenohMode};
use p2x_protocol::bus::Bus;
use p2x_sim::generate::{generate_building, BuildingParams};
use p2x_sim::world::World;

/// The world: a file, or a generated building.
#[derive(Debug, Clone, clap::Args)]
pub struct WorldArgs {
    /// Explore this world file instead of a generated building.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Generated building preset: small-office, office, large-office, campus.
    #[arg(long, default_value = "office")]
    pub building: String,
    /// Seed for the building, its clutter and the start.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Grid resolution (m/cell).
    #[arg(long, value_parser = crate::bounds::resolution_m, default_value_t = 0.2)]
    pub resolution: f64,
}

impl WorldArgs {
    /// Load or generate the world.
    pub fn load(&self) -> Result<World> {
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            bail!("--resolution must be a positive number of metres per cell, got {}", self.resolution);
        }
        Ok(match &self.world {
            Some(path) => p2x_sim::load_world(path, self.resolution, None)?,
            None => {
                let mut params = BuildingParams::preset(&self.building).with_context(|| {
                    format!("unknown building preset `{}` (small-office, office, large-office, campus)", self.building)
                })?;
                params.resolution_m = self.resolution;
                World::from_grid(format!("{}-seed{}", self.building, self.seed), generate_building(&params, self.seed))
            }
        })
    }

    /// The same world as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = match &self.world {
            Some(p) => vec!["--world".into(), p.display().to_string()],
            None => vec!["--building".into(), self.building.clone()],
        };
        v.extend(["--seed".into(), self.seed.to_string(), "--resolution".into(), self.resolution.to_string()]);
        v
    }
}

/// Which transport, and how to reach the others.
#[derive(Debug, Clone, clap::Args)]
pub struct TransportArgs {
    /// iceoryx2 (processes on one host) or zenoh (any network).
    #[arg(long, default_value = "iceoryx2")]
    pub transport: String,
    /// Fleet name: the key prefix `p2x/<fleet>/…` and the iceoryx2 service names.
    #[arg(long, default_value = "default")]
    pub fleet: String,
    /// Zenoh endpoints to listen on (comma-separated), e.g. tcp/127.0.0.1:7447.
    #[arg(long, default_value = "")]
    pub zenoh_listen: String,
    /// Zenoh endpoints to connect to (comma-separated).
    #[arg(long, default_value = "")]
    pub zenoh_connect: String,
    /// A Zenoh JSON5 config file (router or client mode, TLS); overrides listen/connect.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

fn endpoints(list: &str) -> Vec<String> {
    list.split(',').map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect()
}

impl TransportArgs {
    /// Open the bus.
    pub fn open(&self) -> Result<Box<dyn Bus>> {
        Ok(match self.transport.as_str() {
            "iceoryx2" => Box::new(IceoryxBus::open(&self.fleet)?),
            "zenoh" => {
                let mode = match &self.zenoh_config {
                    Some(path) => ZenohMode::ConfigFile(path.clone()),
                    None => ZenohMode::Peer {
                        listen: endpoints(&self.zenoh_listen),
                        connect: endpoints(&self.zenoh_connect),
                    },
                };
                Box::new(ZenohBus::open(&self.fleet, &mode)?)
            }
            other => bail!("unknown transport `{other}` (iceoryx2, zenoh)"),
        })
    }

    /// The same transport as arguments for a child process that connects
    /// to `endpoint` (Zenoh) instead of listening.
    pub fn child_args(&self, connect: &str) -> Vec<String> {
        let mut v = vec!["--transport".into(), self.transport.clone(), "--fleet".into(), self.fleet.clone()];
        if let Some(p) = &self.zenoh_config {
            v.extend(["--zenoh-config".into(), p.display().to_string()]);
        } else if !connect.is_empty() {
            v.extend(["--zenoh-connect".into(), connect.to_string()]);
        }
        v
    }
}

/// Parse `ROW,COL` in the world's own pixels into a free cell.
pub fn parse_start(world: &World, text: &str) -> Result<p2x_core::CellPos> {
    let bad = || format!("--start `{text}` must be ROW,COL (two numbers)");
    let (r, c) = text.split_once(',').with_context(bad)?;
    let (r, c): (f64, f64) = (r.trim().parse().with_context(bad)?, c.trim().parse().with_context(bad)?);
    let cell = world.native_to_cell(r, c).with_context(|| format!("start {r},{c} is outside the map"))?;
    if world.grid.get(cell) != Some(p2x_core::Cell::Free) {
        bail!("start {r},{c} is not a free cell");
    }
    Ok(cell)
}

/// Parse `ROW,COL` (the `--start-cell` flag) as a free grid cell.
pub fn parse_cell(world: &World, text: &str) -> Result<p2x_core::CellPos> {
    let bad = || format!("--start-cell `{text}` must be ROW,COL (two whole numbers from 0)");
    let (r, c) = text.split_once(',').with_context(bad)?;
    let cell = p2x_core::CellPos::new(r.trim().parse().with_context(bad)?, c.trim().parse().with_context(bad)?);
    if world.grid.get(cell) != Some(p2x_core::Cell::Free) {
        bail!("cell {text} is not a free cell of the {}x{} grid", world.grid.width(), world.grid.height());
    }
    Ok(cell)
}

/// Log to stderr, `RUST_LOG` style filter (default `info`; zenoh and iceoryx2 at `warn`).
pub fn init_logging() {
    init_logging_at("info,zenoh=warn,zenoh_transport=warn");
}

/// Log to stderr with `default` as the filter unless `RUST_LOG` sets one.
pub fn init_logging_at(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}

/// A flag set by the first SIGTERM or SIGINT, so the process stops its loop
/// and writes what it has; a second signal of either kind ends it at once.
pub fn shutdown_on_signals() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [SIGTERM, SIGINT] {
        // the second signal exits (status 1) because the flag is already set
        signal_hook::flag::register_conditional_shutdown(sig, 1, flag.clone())
            .context("installing a signal handler")?;
        signal_hook::flag::register(sig, flag.clone()).context("installing a signal handler")?;
    }
    Ok(flag)
}
