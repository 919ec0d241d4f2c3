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
use crate::view::{RobotView, ViewFrame};

/// A frame where every tile of `map` was just merged.
fn everything_merged(map: &Grid, now: Instant) -> ViewFrame<'_> {
    let (tx, ty) = (map.width().div_ceil(TILE_CELLS), map.height().div_ceil(TILE_CELLS));
    ViewFrame {
        elapsed_s: 0.0,
        map,
        merged_tiles: (0..ty).flat_map(|y| (0..tx).map(move |x| (x, y, now))).collect(),
        rooms: None,
        predicted_rooms: None,
        predicted: None,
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
    // the garbage is sent before the updates start: with frames filling its
    // unread buffers too, a loaded machine dropped it as slow before its
    // 100th message
    let garbage_sent = Arc::new(AtomicBool::new(false));
    let (stop2, frames2, url2, sent2) = (stop.clone(), honest_frames.clone(), url.clone(), garbage_sent.clone());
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
            sent2.store(true, Ordering::Relaxed);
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
    let waited = Instant::now();
    while !garbage_sent.load(Ordering::Relaxed) && waited.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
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

/// A tile of a hub frame: (tag, tx, ty, bytes).
type Tile = (u8, u16, u16, Vec<u8>);

/// The tiles of a hub frame, and its JSON head.
fn decode(frame: &[u8]) -> (serde_json::Value, Vec<Tile>) {
    assert_eq!(&frame[..4], b"P2XV");
    let json_len = u32::from_le_bytes(frame[4..8].try_into().unwrap()) as usize;
    let head = serde_json::from_slice(&frame[8..8 + json_len]).unwrap();
    let mut off = 8 + json_len;
    let count = u32::from_le_bytes(frame[off..off + 4].try_into().unwrap());
    off += 4;
    let u16_at = |o: usize| u16::from_le_bytes([frame[o], frame[o + 1]]);
    let mut tiles = Vec::new();
    for _ in 0..count {
        let (tag, tx, ty, w, h) = (frame[off], u16_at(off + 1), u16_at(off + 3), u16_at(off + 5), u16_at(off + 7));
        let len = usize::from(w) * usize::from(h) * if tag == 1 || tag == 2 { 2 } else { 1 };
        tiles.push((tag, tx, ty, frame[off + 9..off + 9 + len].to_vec()));
        off += 9 + len;
    }
    assert_eq!(off, frame.len(), "bytes after the last tile");
    (head, tiles)
}

#[test]
fn the_page_gets_the_predicted_floor_where_the_map_is_unknown_and_each_robots_route_and_tour() {
    use p2x_core::CellPos;
    // a corridor seen on its left half, predicted (free, a wall at its end) on its right
    let mut map = Grid::from_ascii("######\n..????\n######\n", 0.2).unwrap();
    let predicted = Grid::from_ascii("######\n.....#\n######\n", 0.2).unwrap();
    let (route, tour) = ([CellPos::new(1, 0), CellPos::new(1, 1), CellPos::new(1, 2)], [CellPos::new(1, 3)]);
    let trail = [CellPos::new(1, 0), CellPos::new(1, 1)];
    let hub = WebHub::new();
    let now = Instant::now();
    fn frame<'a>(map: &'a Grid, predicted: &'a Grid, plan: [&'a [CellPos]; 3], now: Instant) -> ViewFrame<'a> {
        let [trail, route, tour] = plan;
        let robot = RobotView {
            id: 1,
            name: "r1",
            at: CellPos::new(1, 1),
            trail,
            goal: Some(CellPos::new(1, 2)),
            route,
            tour,
            path_m: 0.2,
        };
        ViewFrame { predicted: Some((1, predicted)), robots: vec![robot], ..everything_merged(map, now) }
    }
    let plan = [&trail[..], &route[..], &tour[..]];
    hub.update(&frame(&map, &predicted, plan, now), None);
    let (head, tiles) = decode(&hub.frame_since(0).unwrap().bytes);
    let layer = |tiles: &[Tile], tag| tiles.iter().find(|t| t.0 == tag).map(|t| t.3.clone());
    // row 1: two observed cells (none), three predicted free, one predicted wall
    assert_eq!(layer(&tiles, 3).unwrap(), [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 2, 0, 0, 0, 0, 0, 0]);
    let robot = &head["overlay"]["robots"][0];
    // the route from where the robot is on it, and the tour
    assert_eq!(robot["route"], serde_json::json!([1, 1, 1, 2]), "{robot}");
    assert_eq!(robot["tour"], serde_json::json!([1, 3]), "{robot}");
    // the robot sees further: the predicted cells it saw leave the layer
    let v = hub.frame_since(0).unwrap().version;
    map.set(CellPos::new(1, 2), Cell::Free);
    map.set(CellPos::new(1, 3), Cell::Free);
    hub.update(&frame(&map, &predicted, plan, now), None);
    let (_, tiles) = decode(&hub.frame_since(v).unwrap().bytes);
    assert_eq!(layer(&tiles, 3).unwrap(), [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 2, 0, 0, 0, 0, 0, 0]);
    assert_eq!(layer(&tiles, 0).unwrap()[6..12], [1, 1, 1, 1, 0, 0]);
    // a map without a prediction sends no predicted layer
    let hub = WebHub::new();
    hub.update(&everything_merged(&map, now), None);
    assert!(layer(&decode(&hub.frame_since(0).unwrap().bytes).1, 3).is_none());
}
