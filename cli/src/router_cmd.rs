//! `p2x router`: a plain Zenoh router (no p2x logic) that robots and the
//! daemon connect to, for networks without `zenohd`; runs until SIGTERM or
//! SIGINT.

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{anyhow, Result};
use zenoh::Wait;

/// Arguments of `p2x router`.
#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// Endpoints to listen on (comma-separated), e.g. tcp/0.0.0.0:7447.
    #[arg(long, default_value = "tcp/0.0.0.0:7447")]
    pub listen: String,
    /// A Zenoh JSON5 config file instead (TLS, access control); `mode` must be router.
    #[arg(long)]
    pub zenoh_config: Option<std::path::PathBuf>,
}

/// Run the router.
pub fn run(args: &RouterArgs) -> Result<()> {
    crate::shell_args::init_logging();
    let e = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let mut config = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|err| anyhow!("config {}: {err}", path.display()))?,
        None => zenoh::Config::default(),
    };
    config.insert_json5("mode", "\"router\"").map_err(e)?;
    if args.zenoh_config.is_none() {
        let endpoints: Vec<String> =
            args.listen.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| format!("\"{s}\"")).collect();
        config.insert_json5("listen/endpoints", &format!("[{}]", endpoints.join(","))).map_err(e)?;
        config.insert_json5("scouting/multicast/enabled", "false").map_err(e)?;
    }
    let session = zenoh::open(config).wait().map_err(e)?;
    tracing::info!("zenoh router {} listening on {}", session.zid(), args.listen);
    let stop = crate::shell_args::shutdown_on_signals()?;
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
    session.close().wait().map_err(e)?;
    Ok(())
}
