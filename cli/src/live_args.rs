//! Live views of a mission, shared by `p2x daemon` and `p2x explore`: the
//! web page (`--http`), and how long the final state stays served.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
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
    /// After exploration, keep serving the final state this many seconds
    /// (default with a live view: until stopped by a signal).
    #[arg(long, value_parser = crate::bounds::seconds, value_name = "SECONDS")]
    pub linger: Option<f64>,
}

/// The live views that run, with what feeds them.
pub struct Live {
    /// The web page, when asked for.
    pub web: Option<WebView>,
    observers: Observers,
}

impl LiveArgs {
    /// The same options for a child `p2x daemon`.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(addr) = self.http {
            a.extend(["--http".into(), addr.to_string()]);
        }
        if let Some(s) = self.linger {
            a.extend(["--linger".into(), s.to_string()]);
        }
        a
    }

    /// Whether any live view is asked for.
    pub fn any(&self) -> bool {
        self.http.is_some()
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
        Ok(Live { web, observers })
    }

    /// After the mission: keep the views up for `--linger` seconds, or
    /// until `shutdown` is set when no `--linger` was given.
    pub fn linger(&self, live: &Live, shutdown: &AtomicBool) {
        if live.web.is_none() || shutdown.load(Ordering::Relaxed) {
            return;
        }
        let until = self.linger.map(|s| Instant::now() + Duration::from_secs_f64(s));
        match (until, &live.web) {
            (Some(_), Some(w)) => {
                println!("serving the final state on {} for {} s", w.url(), self.linger.unwrap_or(0.0))
            }
            (None, Some(w)) => println!("serving the final state on {} until stopped (Ctrl-C)", w.url()),
            _ => {}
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
