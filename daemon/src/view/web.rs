//! The live web page: an axum server on a thread and tokio runtime of its
//! own (a client can never take time from the coordinator's loop), one
//! page of plain HTML and JS, a WebSocket per client streaming what
//! changed at ≤ 5 Hz, and `/stats.json`.
//!
//! Clients are hostile until shown otherwise: a message bigger than 4 KiB
//! closes the socket, anything but a valid acknowledgement is counted (a
//! client that keeps sending garbage is dropped), and a client that does
//! not take a frame within [`SEND_TIMEOUT`] is dropped.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};

use super::hub::WebHub;
use crate::error::{CoordError, Result};

/// The page (no build step).
const PAGE: &str = include_str!("page.html");
/// At most this often a client gets a frame.
pub const FRAME_EVERY: Duration = Duration::from_millis(200);
/// A client that has not taken a frame after this long is dropped.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(2);
/// Largest message a client may send.
const MAX_CLIENT_MESSAGE: usize = 4096;
/// Garbage messages after which a client is dropped.
const MAX_GARBAGE: u32 = 100;
/// Frames a client may leave unacknowledged (older ones are forgotten).
const MAX_UNACKED: usize = 32;

/// The running web view; stops when dropped.
pub struct WebView {
    addr: SocketAddr,
    hub: Arc<WebHub>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl WebView {
    /// Serve `hub` on `addr` (port 0: any free port).
    pub fn start(addr: SocketAddr, hub: Arc<WebHub>) -> Result<Self> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("p2x-web")
            .enable_io()
            .enable_time()
            .build()
            .map_err(CoordError::Runtime)?;
        let listener = runtime.block_on(tokio::net::TcpListener::bind(addr)).map_err(|e| CoordError::Io {
            what: "binding the web view to",
            path: addr.to_string().into(),
            source: e,
        })?;
        let local = listener.local_addr().map_err(CoordError::Runtime)?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let app = axum::Router::new()
            .route("/", get(|| async { Html(PAGE) }))
            .route("/stats.json", get(stats))
            .route("/ws", get(upgrade))
            .with_state(hub.clone());
        let thread = std::thread::Builder::new()
            .name("p2x-web".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let serve = axum::serve(listener, app).with_graceful_shutdown(async move {
                        let _ = stopped.await;
                    });
                    if let Err(e) = serve.await {
                        tracing::warn!("the web view stopped: {e}");
                    }
                });
                // open sockets end with the runtime
                runtime.shutdown_timeout(Duration::from_millis(200));
            })
            .map_err(CoordError::Runtime)?;
        Ok(Self { addr: local, hub, stop: Some(stop), thread: Some(thread) })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// The hub it serves.
    pub fn hub(&self) -> &Arc<WebHub> {
        &self.hub
    }
}

impl Drop for WebView {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

async fn stats(State(hub): State<Arc<WebHub>>) -> impl IntoResponse {
    let body = serde_json::to_string(&hub.stats()).unwrap_or_else(|_| "{}".into());
    ([(axum::http::header::CONTENT_TYPE, "application/json")], body)
}

async fn upgrade(ws: WebSocketUpgrade, State(hub): State<Arc<WebHub>>) -> impl IntoResponse {
    ws.max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket| client(socket, hub))
}

/// One client: frames out as the hub changes, acknowledgements in.
async fn client(socket: WebSocket, hub: Arc<WebHub>) {
    hub.count(|c| {
        c.clients += 1;
        c.clients_total += 1;
    });
    let (mut tx, mut rx) = socket.split();
    let mut seen = 0u64;
    let mut unacked: VecDeque<(u64, Vec<Instant>)> = VecDeque::new();
    let mut garbage = 0u32;
    let mut counted = 0u32;
    let log = &hub.log;
    let mut timer = tokio::time::interval(FRAME_EVERY);
    timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            m = rx.next() => match m {
                Some(Ok(Message::Text(t))) => match parse_ack(t.as_str()) {
                    Some(v) if unacked.iter().any(|(u, _)| *u == v) => {
                        while let Some((u, merged_at)) = unacked.pop_front() {
                            if u == v {
                                hub.drawn(&merged_at, Instant::now());
                                break;
                            }
                        }
                    }
                    Some(_) => {} // an old frame's, already forgotten
                    None => garbage += 1,
                },
                Some(Ok(Message::Binary(_))) => garbage += 1,
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
                Some(Ok(Message::Close(_)) | Err(_)) | None => break,
            },
            _ = timer.tick() => {
                let Some(frame) = hub.frame_since(seen) else { continue };
                let len = frame.bytes.len() as u64;
                match tokio::time::timeout(SEND_TIMEOUT, tx.send(Message::Binary(frame.bytes.into()))).await {
                    Ok(Ok(())) => {
                        seen = frame.version;
                        hub.count(|c| {
                            c.frames_sent += 1;
                            c.bytes_sent += len;
                        });
                        if unacked.len() == MAX_UNACKED {
                            unacked.pop_front();
                        }
                        unacked.push_back((frame.version, frame.merged_at));
                    }
                    Ok(Err(_)) => break,
                    Err(_) => {
                        hub.count(|c| c.slow_clients_dropped += 1);
                        log.warn("slow_client", || "dropped a web client that took no frame for 2 s".into());
                        break;
                    }
                }
            }
        }
        if garbage > counted {
            let new = garbage - counted;
            counted = garbage;
            hub.count(|c| c.garbage_messages += u64::from(new));
            log.warn("garbage", || "a web client sent something that is not an acknowledgement".into());
            if garbage >= MAX_GARBAGE {
                hub.count(|c| c.garbage_clients_dropped += 1);
                break;
            }
        }
    }
    hub.count(|c| c.clients -= 1);
}

/// `{"ack": N}` with nothing else, N a frame version.
fn parse_ack(text: &str) -> Option<u64> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Ack {
        ack: u64,
    }
    serde_json::from_str::<Ack>(text).ok().map(|a| a.ack)
}

#[cfg(test)]
#[path = "web_tests.rs"]
mod tests;
