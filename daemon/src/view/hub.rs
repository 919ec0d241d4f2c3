//! The web view's shared state: the merged map cut into the protocol's
//! tiles, four layers per tile (cells, observed rooms, predicted rooms,
//! the predicted floor's cells where the map is still unknown),
//! each with the version of the frame that last changed it, and the
//! overlay (robots, goals, frontiers, statistics) as JSON. A client that
//! has seen version `v` asks for what changed since, so each one gets
//! changed tiles only, at its own pace, and a slow one merely skips
//! versions. Every lock is held for a copy, never across a send.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::Instant;

use p2x_core::grid::frames::MapGeometry;
use p2x_core::rooms::segment::NO_ROOM;
use p2x_core::{Cell, Grid};
use p2x_protocol::msg::{CoordinatorStatus, TILE_CELLS};
use serde::Serialize;

use super::ViewFrame;

/// Latency samples kept (the newest).
const MAX_SAMPLES: usize = 100_000;
/// Frontier cells sent at most (a sample of them beyond).
const MAX_FRONTIER_CELLS: usize = 20_000;
/// Trail (and route) points sent per robot at most (evenly thinned beyond).
const MAX_TRAIL_POINTS: usize = 4_000;
/// Tour stops sent per robot at most (the first ones).
const MAX_TOUR_STOPS: usize = 2_000;

/// Layers of a tile, in the order of their tag on the wire: cells,
/// observed rooms, predicted rooms, predicted cells.
const LAYERS: usize = 4;
/// The tag of the predicted cells' layer.
const PREDICTED: usize = 3;

#[derive(Debug, Default, Clone)]
struct Layer {
    /// Frame version that last changed it (0 = never set).
    version: u64,
    /// When the tile's cells were merged, for the first change not yet drawn.
    merged_at: Option<Instant>,
    bytes: Vec<u8>,
}

#[derive(Debug, Default)]
struct State {
    version: u64,
    geometry: Option<MapGeometry>,
    tiles_x: u32,
    tiles_y: u32,
    tiles: Vec<[Layer; LAYERS]>,
    rooms_seen: [Option<u64>; 2],
    predicted_seen: Option<u64>,
    overlay: String,
    overlay_version: u64,
    latency_ms: VecDeque<f64>,
}

/// Counters of the web view, for `/stats.json` and the tests.
#[derive(Debug, Default, Clone, Serialize, PartialEq)]
pub struct WebCounters {
    /// Clients connected now.
    pub clients: u64,
    /// Clients ever connected.
    pub clients_total: u64,
    /// Frames sent.
    pub frames_sent: u64,
    /// Bytes of frames sent.
    pub bytes_sent: u64,
    /// Messages from clients that were not a valid acknowledgement.
    pub garbage_messages: u64,
    /// Clients dropped because they did not take a frame in time.
    pub slow_clients_dropped: u64,
    /// Clients dropped for sending too much garbage.
    pub garbage_clients_dropped: u64,
}

/// Latency from a tile's merge to its drawing on a page, over the samples kept.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LatencyStats {
    /// Samples (one per tile change drawn and acknowledged).
    pub samples: usize,
    /// Median (ms).
    pub p50_ms: f64,
    /// 99th percentile (ms).
    pub p99_ms: f64,
    /// Largest (ms).
    pub max_ms: f64,
}

/// What `/stats.json` serves.
#[derive(Debug, Clone, Serialize)]
pub struct WebStats {
    /// Frame version now.
    pub version: u64,
    /// Counters.
    #[serde(flatten)]
    pub counters: WebCounters,
    /// Merged tile to page.
    pub latency: Option<LatencyStats>,
}

/// A frame for one client: the bytes to send, the version they bring it
/// to, and the merge instants of the cell tiles in it (for the latency
/// once the page acknowledges it).
#[derive(Debug)]
pub struct ClientFrame {
    /// The binary WebSocket message.
    pub bytes: Vec<u8>,
    /// Version the client has after it.
    pub version: u64,
    /// When each cell tile in it was merged.
    pub merged_at: Vec<Instant>,
}

/// The shared state of the web view.
#[derive(Debug, Default)]
pub struct WebHub {
    state: Mutex<State>,
    counters: Mutex<WebCounters>,
    /// Rate limit of the clients' log lines (shared: a crowd of bad clients logs like one).
    pub(super) log: p2x_protocol::codec::LogLimit,
}

impl WebHub {
    /// An empty hub (no map yet).
    pub fn new() -> Self {
        Self::default()
    }

    /// Bring the hub up to `frame`: changed tiles get a new version.
    pub fn update(&self, frame: &ViewFrame<'_>, status: Option<&CoordinatorStatus>) {
        let geometry = MapGeometry::of(frame.map);
        let (tiles_x, tiles_y) = (geometry.width.div_ceil(TILE_CELLS), geometry.height.div_ceil(TILE_CELLS));
        // what the hub holds, under a brief lock (the coordinator is its only writer)
        let Ok((fresh, rooms_seen, predicted_seen)) = self.state.lock().map(|st| {
            let same = st.geometry.is_some_and(|g| g.width == geometry.width && g.height == geometry.height);
            match same {
                true => (false, st.rooms_seen, st.predicted_seen),
                false => (true, [None, None], None),
            }
        }) else {
            return;
        };
        // encode outside the lock: every tile of a new map, else the merged
        // ones, and the room layers when re-segmented
        let every_tile = || (0..tiles_y).flat_map(move |ty| (0..tiles_x).map(move |tx| (tx, ty)));
        let all_cells: Vec<Vec<u8>> =
            if fresh { every_tile().map(|(tx, ty)| cells_of(frame.map, tx, ty)).collect() } else { vec![] };
        let merged: Vec<(usize, Instant, Vec<u8>)> = frame
            .merged_tiles
            .iter()
            .filter(|&&(tx, ty, _)| !fresh && tx < tiles_x && ty < tiles_y)
            .map(|&(tx, ty, at)| ((ty * tiles_x + tx) as usize, at, cells_of(frame.map, tx, ty)))
            .collect();
        let rooms: Vec<(usize, u64, Vec<Vec<u8>>)> = [frame.rooms, frame.predicted_rooms]
            .into_iter()
            .enumerate()
            .filter_map(|(slot, r)| r.map(|(v, rooms)| (slot, v, rooms)))
            .filter(|&(slot, v, rooms)| rooms_seen[slot] != Some(v) && rooms.len() == frame.map.len())
            .map(|(slot, v, rooms)| {
                (slot, v, every_tile().map(|(tx, ty)| rooms_of(frame.map, rooms, tx, ty)).collect())
            })
            .collect();
        // the predicted cells: every tile of a new prediction, else those merged since
        let predicted =
            frame.predicted.filter(|(_, p)| p.width() == frame.map.width() && p.height() == frame.map.height());
        let predicted_tiles: Vec<(usize, Vec<u8>)> = match predicted {
            Some((v, p)) if predicted_seen != Some(v) => {
                every_tile().enumerate().map(|(k, (tx, ty))| (k, predicted_of(frame.map, p, tx, ty))).collect()
            }
            Some((_, p)) => merged
                .iter()
                .map(|&(k, _, _)| (k, predicted_of(frame.map, p, k as u32 % tiles_x, k as u32 / tiles_x)))
                .collect(),
            None => vec![],
        };
        let overlay = overlay_json(frame, status, &geometry);

        let Ok(mut st) = self.state.lock() else { return };
        let version = st.version + 1;
        let mut changed = false;
        if fresh {
            st.geometry = Some(geometry);
            (st.tiles_x, st.tiles_y) = (tiles_x, tiles_y);
            st.tiles = all_cells
                .into_iter()
                .map(|bytes| {
                    let mut layers: [Layer; LAYERS] = Default::default();
                    layers[0] = Layer { version, merged_at: None, bytes };
                    layers
                })
                .collect();
            st.rooms_seen = [None, None];
            st.predicted_seen = None;
            changed = true;
        }
        for (k, at, bytes) in merged {
            let layer = &mut st.tiles[k][0];
            if layer.bytes != bytes {
                // the earliest merge behind this version sets the clock
                let earlier = layer.merged_at.filter(|_| layer.version == version);
                layer.merged_at = Some(earlier.map_or(at, |t| t.min(at)));
                layer.bytes = bytes;
                layer.version = version;
                changed = true;
            }
        }
        for (slot, v, tiles) in rooms {
            st.rooms_seen[slot] = Some(v);
            for (k, bytes) in tiles.into_iter().enumerate() {
                let layer = &mut st.tiles[k][slot + 1];
                if layer.bytes != bytes {
                    *layer = Layer { version, merged_at: None, bytes };
                    changed = true;
                }
            }
        }
        st.predicted_seen = predicted.map(|(v, _)| v);
        for (k, bytes) in predicted_tiles {
            let layer = &mut st.tiles[k][PREDICTED];
            if layer.bytes != bytes {
                *layer = Layer { version, merged_at: None, bytes };
                changed = true;
            }
        }
        if overlay != st.overlay {
            st.overlay = overlay;
            st.overlay_version = version;
            changed = true;
        }
        if changed {
            st.version = version;
        }
    }

    /// What changed since `seen` (0 for a new client), `None` if nothing did.
    pub fn frame_since(&self, seen: u64) -> Option<ClientFrame> {
        let st = self.state.lock().ok()?;
        let geo = st.geometry?;
        if st.version <= seen {
            return None;
        }
        let meta = format!(
            "{{\"version\":{},\"width\":{},\"height\":{},\"resolution_m\":{},\"origin_m\":[{},{}],\"tile\":{TILE_CELLS}}}",
            st.version, geo.width, geo.height, geo.resolution_m, geo.origin.translation.x, geo.origin.translation.y
        );
        let overlay = if st.overlay_version > seen { st.overlay.as_str() } else { "null" };
        let json = format!("{{\"meta\":{meta},\"overlay\":{overlay}}}");
        let mut bytes = Vec::with_capacity(64 + json.len());
        bytes.extend_from_slice(b"P2XV");
        bytes.extend_from_slice(&(json.len() as u32).to_le_bytes());
        bytes.extend_from_slice(json.as_bytes());
        let mut merged_at = Vec::new();
        let count_at = bytes.len();
        bytes.extend_from_slice(&0u32.to_le_bytes());
        let mut count = 0u32;
        for ty in 0..st.tiles_y {
            for tx in 0..st.tiles_x {
                for (tag, layer) in st.tiles[(ty * st.tiles_x + tx) as usize].iter().enumerate() {
                    if layer.version <= seen || layer.bytes.is_empty() {
                        continue;
                    }
                    let w = TILE_CELLS.min(geo.width - tx * TILE_CELLS);
                    let h = TILE_CELLS.min(geo.height - ty * TILE_CELLS);
                    bytes.push(tag as u8);
                    for v in [tx, ty, w, h] {
                        bytes.extend_from_slice(&(v as u16).to_le_bytes());
                    }
                    bytes.extend_from_slice(&layer.bytes);
                    count += 1;
                    merged_at.extend(layer.merged_at.filter(|_| tag == 0));
                }
            }
        }
        bytes[count_at..count_at + 4].copy_from_slice(&count.to_le_bytes());
        Some(ClientFrame { bytes, version: st.version, merged_at })
    }

    /// A page drew a frame with tiles merged at `merged_at`, at `now`.
    pub fn drawn(&self, merged_at: &[Instant], now: Instant) {
        let Ok(mut st) = self.state.lock() else { return };
        for &t in merged_at {
            if st.latency_ms.len() == MAX_SAMPLES {
                st.latency_ms.pop_front();
            }
            st.latency_ms.push_back(now.saturating_duration_since(t).as_secs_f64() * 1e3);
        }
    }

    /// Change the counters.
    pub fn count(&self, f: impl FnOnce(&mut WebCounters)) {
        if let Ok(mut c) = self.counters.lock() {
            f(&mut c);
        }
    }

    /// Counters and latency now.
    pub fn stats(&self) -> WebStats {
        let counters = self.counters.lock().map(|c| c.clone()).unwrap_or_default();
        let (version, latency) = match self.state.lock() {
            Ok(st) => {
                let mut v: Vec<f64> = st.latency_ms.iter().copied().collect();
                v.sort_by(f64::total_cmp);
                let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
                let latency = (!v.is_empty()).then(|| LatencyStats {
                    samples: v.len(),
                    p50_ms: q(0.5),
                    p99_ms: q(0.99),
                    max_ms: v[v.len() - 1],
                });
                (st.version, latency)
            }
            Err(_) => (0, None),
        };
        WebStats { version, counters, latency }
    }
}

/// The cells of tile (tx, ty): 0 unknown, 1 free, 2 occupied, row by row.
fn cells_of(map: &Grid, tx: u32, ty: u32) -> Vec<u8> {
    tile_cells(map, tx, ty)
        .map(|i| match map.cells()[i] {
            Cell::Unknown => 0,
            Cell::Free => 1,
            Cell::Occupied => 2,
        })
        .collect()
}

/// The predicted cells of tile (tx, ty) where `map` is still unknown: 0
/// none (observed, or not predicted), 1 predicted free, 2 predicted
/// occupied, row by row.
fn predicted_of(map: &Grid, predicted: &Grid, tx: u32, ty: u32) -> Vec<u8> {
    tile_cells(map, tx, ty)
        .map(|i| match (map.cells()[i], predicted.cells()[i]) {
            (Cell::Unknown, Cell::Free) => 1,
            (Cell::Unknown, Cell::Occupied) => 2,
            _ => 0,
        })
        .collect()
}

/// The rooms of tile (tx, ty): room + 1 as u16 little-endian (0 = none;
/// ids beyond 65534 wrap, which only changes a colour).
fn rooms_of(map: &Grid, rooms: &[u32], tx: u32, ty: u32) -> Vec<u8> {
    tile_cells(map, tx, ty)
        .flat_map(|i| {
            let r = rooms[i];
            let v = if r == NO_ROOM { 0 } else { (r % 65_535 + 1) as u16 };
            v.to_le_bytes()
        })
        .collect()
}

/// Indices of tile (tx, ty)'s cells, row by row.
fn tile_cells(map: &Grid, tx: u32, ty: u32) -> impl Iterator<Item = usize> + '_ {
    let (c0, r0) = (tx * TILE_CELLS, ty * TILE_CELLS);
    let c1 = (c0 + TILE_CELLS).min(map.width());
    let r1 = (r0 + TILE_CELLS).min(map.height());
    (r0..r1).flat_map(move |r| (c0..c1).map(move |c| (r * map.width() + c) as usize))
}

#[derive(Serialize)]
struct RobotJson<'a> {
    id: u32,
    name: &'a str,
    /// [row, col]
    at: [u32; 2],
    /// World position of its cell (m).
    at_m: [f64; 2],
    path_m: f64,
    /// [row, col, row, col, ...]
    trail: Vec<u32>,
    goal: Option<[u32; 2]>,
    goal_m: Option<[f64; 2]>,
    /// What is left of its goal's route, from its cell: [row, col, ...]
    route: Vec<u32>,
    /// The tour its goal was chosen from, next stop first: [row, col, ...]
    tour: Vec<u32>,
}

#[derive(Serialize)]
struct OverlayJson<'a> {
    elapsed_s: f64,
    finished: bool,
    robots: Vec<RobotJson<'a>>,
    /// [row, col, row, col, ...]
    frontier: Vec<u32>,
    frontier_cells: usize,
    status: Option<&'a CoordinatorStatus>,
}

/// `cells` as [row, col, ...], evenly thinned to [`MAX_TRAIL_POINTS`]
/// (the last one kept).
fn thinned(cells: &[p2x_core::CellPos]) -> Vec<u32> {
    let stride = cells.len().div_ceil(MAX_TRAIL_POINTS).max(1);
    let mut out: Vec<u32> = cells.iter().step_by(stride).flat_map(|c| [c.row, c.col]).collect();
    if let Some(last) = cells.last().filter(|_| stride > 1) {
        out.extend([last.row, last.col]);
    }
    out
}

fn overlay_json(frame: &ViewFrame<'_>, status: Option<&CoordinatorStatus>, geo: &MapGeometry) -> String {
    let xy = |c: p2x_core::CellPos| {
        let p = geo.cell_centre(c);
        [p.x, p.y]
    };
    let robots = frame
        .robots
        .iter()
        .map(|r| {
            // the route from where the robot is on it (all of it if it is off it)
            let on_route = r.route.iter().rposition(|&c| c == r.at).unwrap_or(0);
            RobotJson {
                id: r.id,
                name: r.name,
                at: [r.at.row, r.at.col],
                at_m: xy(r.at),
                path_m: r.path_m,
                trail: thinned(r.trail),
                goal: r.goal.map(|g| [g.row, g.col]),
                goal_m: r.goal.map(xy),
                route: thinned(&r.route[on_route..]),
                tour: r.tour.iter().take(MAX_TOUR_STOPS).flat_map(|c| [c.row, c.col]).collect(),
            }
        })
        .collect();
    let stride = frame.frontier.len().div_ceil(MAX_FRONTIER_CELLS).max(1);
    let frontier = frame
        .frontier
        .iter()
        .step_by(stride)
        .flat_map(|&i| {
            let p = frame.map.pos(i);
            [p.row, p.col]
        })
        .collect();
    let o = OverlayJson {
        elapsed_s: frame.elapsed_s,
        finished: frame.finished,
        robots,
        frontier,
        frontier_cells: frame.frontier.len(),
        status,
    };
    serde_json::to_string(&o).unwrap_or_else(|_| "null".into())
}
