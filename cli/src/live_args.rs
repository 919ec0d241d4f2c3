//! Live views of a mission, shared by `p2x daemon` and `p2x explore`: the
//! web page (`--http`), Foxglove (`--foxglove`), an MCAP recording
//! (`--record`), ROS 2 (`--ros2`), and how long the final state stays served.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use p2x_daemon::view::foxglove::FoxgloveObserver;
use p2x_daemon::view::hub::WebHub;
use p2x_daemon::view::ros2::Ros2Observer;
use p2x_daemon::view::web::WebView;
use p2x_daemon::view::{Observer, Observers, WebObserver};
use p2x_protocol::ros2::Ros2Link;

/// Where the mission is shown live.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LiveArgs {
    /// Serve the live web view (map, rooms, frontiers, robots, cycle
    /// statistics) on this address; `--http` alone is 127.0.0.1:8080.
    /// It is bound to loopback unless another address is given here.
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8080", value_name = "ADDR")]
    pub http: Option<SocketAddr>,
    /// Serve the mission to the Foxglove app on this address (its standard
    /// schemas); `--foxglove` alone is 127.0.0.1:8765.
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", value_name = "ADDR")]
    pub foxglove: Option<SocketAddr>,
    /// Record the mission to this MCAP file (Foxglove replays it).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub ros2: Ros2Args,
    /// After exploration, keep serving the final state this many seconds
    /// (default with a live view: until stopped by a signal).
    #[arg(long, value_parser = crate::bounds::seconds, value_name = "SECONDS")]
    pub linger: Option<f64>,
}

/// The live views that run, with what feeds them.
pub struct Live {
    /// The web page, when asked for (it serves until dropped).
    _web: Option<WebView>,
    /// Whether something serves the final state (web or Foxglove).
    serving: bool,
    observers: Observers,
}

impl LiveArgs {
    /// The same options for a child `p2x daemon`.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(addr) = self.http {
            a.extend(["--http".into(), addr.to_string()]);
        }
        if let Some(addr) = self.foxglove {
            a.extend(["--foxglove".into(), addr.to_string()]);
        }
        if let Some(path) = &self.record {
            a.extend(["--record".into(), path.display().to_string()]);
        }
        a.extend(self.ros2.to_args());
        if let Some(s) = self.linger {
            a.extend(["--linger".into(), s.to_string()]);
        }
        a
    }

    /// Whether a live view that serves the final state is asked for.
    pub fn any(&self) -> bool {
        self.http.is_some() || self.foxglove.is_some()
    }

    /// Start what was asked for; prints where each view is. The ROS 2
    /// session follows `zenoh_config` when one is given.
    pub fn start(&self, zenoh_config: Option<&std::path::Path>) -> Result<Live> {
        let mut observers = Observers::default();
        let web = match self.http {
            Some(addr) => {
                if !addr.ip().is_loopback() {
                    tracing::warn!("the web view listens on {addr}, beyond this host (asked for with --http)");
                }
                let hub = Arc::new(WebHub::new());
                let view = WebView::start(addr, hub.clone())?;
                println!("web view on {}", view.url());
                observers.0.push(Box::new(WebObserver(hub)));
                Some(view)
            }
            None => None,
        };
        if let Some(addr) = self.foxglove.filter(|a| !a.ip().is_loopback()) {
            tracing::warn!("the Foxglove server listens on {addr}, beyond this host (asked for with --foxglove)");
        }
        if self.foxglove.is_some() || self.record.is_some() {
            let fox = FoxgloveObserver::start(self.foxglove, self.record.as_deref())?;
            if let (Some(addr), Some(port)) = (self.foxglove, fox.port()) {
                println!("Foxglove server on ws://{}:{port}", addr.ip());
            }
            if let Some(path) = &self.record {
                println!("recording the mission to {}", path.display());
            }
            observers.0.push(Box::new(fox));
        }
        if let Some(domain) = self.ros2.ros2 {
            let link = self.ros2.link(zenoh_config);
            let ros = Ros2Observer::start(domain, &self.ros2.ros2_prefix, &link)?;
            println!(
                "ROS 2: the map on {} (domain {domain}, zenoh id {})",
                p2x_protocol::ros2::topic_key(
                    domain,
                    &p2x_protocol::ros2::topic_path(&self.ros2.ros2_prefix, "map"),
                    &p2x_protocol::ros2::OCCUPANCY_GRID
                ),
                ros.zid()
            );
            observers.0.push(Box::new(ros));
        }
        let serving = web.is_some() || self.foxglove.is_some();
        Ok(Live { _web: web, serving, observers })
    }

    /// After the mission: keep the views up for `--linger` seconds, or
    /// until `shutdown` is set when no `--linger` was given.
    pub fn linger(&self, live: &Live, shutdown: &AtomicBool) {
        if !live.serving || shutdown.load(Ordering::Relaxed) {
            return;
        }
        let until = self.linger.map(|s| Instant::now() + Duration::from_secs_f64(s));
        match self.linger {
            Some(s) => println!("serving the final state for {s} s"),
            None => println!("serving the final state until stopped (Ctrl-C)"),
        }
        while !shutdown.load(Ordering::Relaxed) && until.is_none_or(|t| Instant::now() < t) {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Live {
    /// The observer to hand the coordinator's run loop, if any view runs.
    pub fn observer(&mut self) -> Option<&mut dyn Observer> {
        (!self.observers.0.is_empty()).then_some(&mut self.observers as &mut dyn Observer)
    }
}

/// ROS 2 over Zenoh, as rmw_zenoh carries it.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Ros2Args {
    /// Speak ROS 2 in this domain (0–232): the daemon publishes the merged
    /// map as `nav_msgs/msg/OccupancyGrid`; an agent with `--sensor ros2`
    /// reads `LaserScan` and `PoseStamped` and publishes its goals.
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=232), value_name = "DOMAIN")]
    pub ros2: Option<u32>,
    /// Endpoints the ROS 2 Zenoh session listens on (comma-separated);
    /// a `--zenoh-config` replaces them.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub ros2_listen: String,
    /// Topic prefix (e.g. `/robot1`): the map is `<prefix>/map`.
    #[arg(long, default_value = "")]
    pub ros2_prefix: String,
}

impl Ros2Args {
    /// The same options for a child process.
    pub fn to_args(&self) -> Vec<String> {
        match self.ros2 {
            Some(d) => vec![
                "--ros2".into(),
                d.to_string(),
                "--ros2-listen".into(),
                self.ros2_listen.clone(),
                "--ros2-prefix".into(),
                self.ros2_prefix.clone(),
            ],
            None => vec![],
        }
    }

    /// How the session reaches ROS 2: the config file, or the listen endpoints.
    pub fn link(&self, zenoh_config: Option<&std::path::Path>) -> Ros2Link {
        match zenoh_config {
            Some(path) => Ros2Link::Config(path.to_path_buf()),
            None => Ros2Link::Listen(
                self.ros2_listen.split(',').map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect(),
            ),
        }
    }
}
