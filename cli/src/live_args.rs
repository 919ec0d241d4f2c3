//! Live views of a mission, shared by `p2x daemon` and `p2x explore`: the
//! web page (`--http`), Foxglove (`--foxglove`), an MCAP recording
//! (`--record`), and how long the final state stays served.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use p2x_daemon::view::foxglove::FoxgloveObserver;
use p2x_daemon::view::hub::WebHub;
use p2x_daemon::view::web::WebView;
use p2x_daemon::view::{Observer, Observers, WebObserver};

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
        if let Some(s) = self.linger {
            a.extend(["--linger".into(), s.to_string()]);
        }
        a
    }

    /// Whether a live view that serves the final state is asked for.
    pub fn any(&self) -> bool {
        self.http.is_some() || self.foxglove.is_some()
    }

    /// Start what was asked for; prints where each view is.
    pub fn start(&self) -> Result<Live> {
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
