//! Hostile web clients against a real server on loopback: one that never
//! reads, one that sends garbage. Neither may hold up the updates (the
//! coordinator's side) nor the honest client beside them.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use p2x_core::{Cell, Grid};
use p2x_protocol::msg::TILE_CELLS;
use tokio_tungstenite::tungstenite::Message as WsMessage;

use super::*;
use crate::view::ViewFrame;

/// A frame where every tile of `map` was just merged.
fn everything_merged(map: &Grid, now: Instant) -> ViewFrame<'_> {
    let (tx, ty) = (map.width().div_ceil(TILE_CELLS), map.height().div_ceil(TILE_CELLS));
    ViewFrame {
        elapsed_s: 0.0,
        map,
        merged_tiles: (0..ty).flat_map(|y| (0..tx).map(move |x| (x, y, now))).collect(),
        rooms: None,
        predicted_rooms: None,
        frontier: vec![],
        robots: vec![],
        finished: false,
    }
}

#[test]
fn clients_that_never_read_or_send_garbage_hold_up_neither_the_updates_nor_an_honest_client() {
    let hub = Arc::new(WebHub::new());
    let view = WebView::start("127.0.0.1:0".parse().unwrap(), hub.clone()).unwrap();
    let url = format!("ws://{}/ws", view.local_addr());
    let stop = Arc::new(AtomicBool::new(false));
    let honest_frames = Arc::new(AtomicU64::new(0));
    let (stop2, frames2, url2) = (stop.clone(), honest_frames.clone(), url.clone());
    let clients = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async move {
            let timeout = Duration::from_secs(5);
            let connect = |u: String| async move {
                tokio::time::timeout(timeout, tokio_tungstenite::connect_async(u)).await.unwrap().unwrap().0
            };
            // never reads: its socket buffers fill with 4 MB frames
            let _never_reads = connect(url2.clone()).await;
            let mut garbage = connect(url2.clone()).await;
            for k in 0..150 {
                let junk =
                    if k % 2 == 0 { WsMessage::text("{\"ack\": \"soon\"}") } else { WsMessage::binary(vec![0xff; 64]) };
                if tokio::time::timeout(timeout, garbage.send(junk)).await.map_or(true, |r| r.is_err()) {
                    break;
                }
            }
            let mut honest = connect(url2).await;
            while !stop2.load(Ordering::Relaxed) {
                let Ok(Some(Ok(m))) = tokio::time::timeout(Duration::from_millis(500), honest.next()).await else {
                    continue;
                };
                if let WsMessage::Binary(bytes) = m {
                    let json_len = u32::from_le_bytes(bytes[4..8].try_into().unwrap()) as usize;
                    let head: serde_json::Value = serde_json::from_slice(&bytes[8..8 + json_len]).unwrap();
                    let version = head["meta"]["version"].as_u64().unwrap();
                    frames2.fetch_add(1, Ordering::Relaxed);
                    let ack = WsMessage::text(format!("{{\"ack\":{version}}}"));
                    tokio::time::timeout(timeout, honest.send(ack)).await.unwrap().unwrap();
                }
            }
        });
    });
    // the coordinator's side: 2048² cells, every tile changing at every update
    let mut map = Grid::filled(2048, 2048, 0.2, Cell::Free).unwrap();
    let mut slowest = Duration::ZERO;
    let t0 = Instant::now();
    let mut updates = 0;
    while t0.elapsed() < Duration::from_secs(6) {
        let cell = if updates % 2 == 0 { Cell::Occupied } else { Cell::Free };
        map = Grid::filled(map.width(), map.height(), 0.2, cell).unwrap();
        let t = Instant::now();
        hub.update(&everything_merged(&map, t), None);
        slowest = slowest.max(t.elapsed());
        updates += 1;
        std::thread::sleep(Duration::from_millis(50));
    }
    let frames_at_6s = honest_frames.load(Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    clients.join().unwrap();
    let stats = hub.stats();
    println!("{updates} updates, slowest {slowest:?}, honest client {frames_at_6s} frames, {stats:?}");
    assert_eq!(stats.counters.slow_clients_dropped, 1, "the client that never reads stayed: {stats:?}");
    assert_eq!(stats.counters.garbage_clients_dropped, 1, "the garbage client stayed: {stats:?}");
    // counted once each: the client is dropped at the 100th
    assert_eq!(stats.counters.garbage_messages, 100, "{stats:?}");
    // the honest client kept up at the frame rate (5 Hz for 6 s, minus its late start)
    assert!(frames_at_6s >= 15, "the honest client got {frames_at_6s} frames: {stats:?}");
    assert!(stats.latency.as_ref().is_some_and(|l| l.samples > 0), "no acknowledged tile: {stats:?}");
    // an update never waits for a client (it copies under a lock held only for copies)
    assert!(slowest < Duration::from_secs(1), "an update took {slowest:?}");
    assert!(updates >= 40, "{updates} updates in 6 s");
}
