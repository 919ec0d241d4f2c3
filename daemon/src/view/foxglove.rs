//! Foxglove: the same mission live on a Foxglove WebSocket server
//! (`--foxglove ADDR`) and recorded to an MCAP file (`--record FILE`),
//! with the `foxglove` crate's standard schemas, in the map frame `map`:
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/map` | `foxglove.Grid` (`occupancy`: int8, −1 / 0 / 100) | changed, ≤ 1 Hz, and at the end |
//! | `/map/predicted` | `foxglove.Grid` (the last pass's predicted floor, as `/map`) | predicted again, ≤ 1 Hz |
//! | `/rooms/observed`, `/rooms/predicted` | `foxglove.SceneUpdate` (a labelled cube per room) | re-segmented, ≤ 1 Hz |
//! | `/goals` | `foxglove.SceneUpdate` (a sphere per goal, a line from its robot) | every frame |
//! | `/plan` | `foxglove.SceneUpdate` (per robot its route, and its tour: a line through the stops, a sphere at each) | every frame |
//! | `/robot<N>/pose` | `foxglove.PoseInFrame` | every frame |
//! | `/robot<N>/path` | `foxglove.PosesInFrame` | ≤ 1 Hz |

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration as StdDuration, Instant};

use foxglove::messages::{
    packed_element_field::NumericType, scene_entity_deletion, Color, CubePrimitive, Grid as FoxGrid, LinePrimitive,
    PackedElementField, Point3, Pose, PoseInFrame, PosesInFrame, Quaternion, SceneEntity, SceneEntityDeletion,
    SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector2, Vector3,
};
use foxglove::{Channel, Context, McapWriterHandle, WebSocketServerHandle};
use p2x_core::grid::frames::{quaternion_of_yaw, MapGeometry};
use p2x_core::rooms::segment::NO_ROOM;
use p2x_core::{CellPos, Grid};
use p2x_protocol::msg::{CoordinatorStatus, RobotId};

use super::{occupancy_values, MapPacing, Observer, ViewFrame};
use crate::error::{CoordError, Result};

/// The frame every message is in.
pub const FRAME_ID: &str = "map";
/// The map, rooms and paths go out at most this often.
const SLOW_EVERY: StdDuration = StdDuration::from_secs(1);

/// Publishes the mission on Foxglove channels: to a live server, an MCAP file, or both.
pub struct FoxgloveObserver {
    ctx: Arc<Context>,
    map: Channel<FoxGrid>,
    predicted: Channel<FoxGrid>,
    rooms: [Channel<SceneUpdate>; 2],
    goals: Channel<SceneUpdate>,
    plan: Channel<SceneUpdate>,
    robots: BTreeMap<RobotId, (Channel<PoseInFrame>, Channel<PosesInFrame>)>,
    server: Option<WebSocketServerHandle>,
    mcap: Option<McapWriterHandle<std::io::BufWriter<std::fs::File>>>,
    map_pacing: MapPacing,
    rooms_sent: [Option<u64>; 2],
    predicted_sent: Option<u64>,
    slow_sent: Option<Instant>,
}

impl FoxgloveObserver {
    /// Serve on `live` and/or record to `record`.
    pub fn start(live: Option<SocketAddr>, record: Option<&Path>) -> Result<Self> {
        let ctx = Context::new();
        let mcap = match record {
            Some(path) => Some(ctx.mcap_writer().create_new_buffered_file(path).map_err(|e| CoordError::Io {
                what: "creating the MCAP recording",
                path: path.to_path_buf(),
                source: std::io::Error::other(e.to_string()),
            })?),
            None => None,
        };
        let server = match live {
            Some(addr) => Some(
                foxglove::WebSocketServer::new()
                    .context(&ctx)
                    .name("p2x")
                    .bind(addr.ip().to_string(), addr.port())
                    .start_blocking()
                    .map_err(|e| CoordError::Io {
                        what: "starting the Foxglove server on",
                        path: addr.to_string().into(),
                        source: std::io::Error::other(e.to_string()),
                    })?,
            ),
            None => None,
        };
        let channel = |topic: &str| ctx.channel_builder(topic).build::<SceneUpdate>();
        Ok(Self {
            map: ctx.channel_builder("/map").build(),
            predicted: ctx.channel_builder("/map/predicted").build(),
            rooms: [channel("/rooms/observed"), channel("/rooms/predicted")],
            goals: channel("/goals"),
            plan: channel("/plan"),
            ctx,
            robots: BTreeMap::new(),
            server,
            mcap,
            map_pacing: MapPacing::new(SLOW_EVERY, None),
            rooms_sent: [None, None],
            predicted_sent: None,
            slow_sent: None,
        })
    }

    /// The live server's port, when serving.
    pub fn port(&self) -> Option<u16> {
        self.server.as_ref().map(WebSocketServerHandle::port)
    }

    fn publish(&mut self, frame: &ViewFrame<'_>, at_the_end: bool) {
        let geo = MapGeometry::of(frame.map);
        let now = Timestamp::now();
        let slow_due = at_the_end || self.slow_sent.is_none_or(|t| t.elapsed() >= SLOW_EVERY);
        if self.map_pacing.due(!frame.merged_tiles.is_empty(), at_the_end) {
            self.map.log(&grid_message(frame.map, &geo, now));
        }
        if let Some((version, predicted)) = frame.predicted.filter(|(v, _)| slow_due && self.predicted_sent != Some(*v))
        {
            self.predicted_sent = Some(version);
            self.predicted.log(&grid_message(predicted, &MapGeometry::of(predicted), now));
        }
        for (slot, rooms) in [frame.rooms, frame.predicted_rooms].into_iter().enumerate() {
            if let Some((version, rooms)) = rooms.filter(|(v, _)| slow_due && self.rooms_sent[slot] != Some(*v)) {
                self.rooms_sent[slot] = Some(version);
                let kind = if slot == 0 { "observed" } else { "predicted" };
                self.rooms[slot].log(&rooms_message(frame.map, rooms, &geo, kind, now));
            }
        }
        let mut goals = SceneUpdate::default();
        let mut plan = SceneUpdate::default();
        for r in &frame.robots {
            let ctx = &self.ctx;
            let (pose, path) = self.robots.entry(r.id).or_insert_with(|| {
                let topic = format!("/robot{}", r.id);
                (
                    ctx.channel_builder(format!("{topic}/pose")).build(),
                    ctx.channel_builder(format!("{topic}/path")).build(),
                )
            });
            let yaw = heading(r.trail);
            pose.log(&PoseInFrame {
                timestamp: Some(now),
                frame_id: FRAME_ID.into(),
                pose: Some(pose_at(&geo, r.at, yaw)),
            });
            if slow_due {
                let poses = r.trail.iter().map(|&c| pose_at(&geo, c, 0.0)).collect();
                path.log(&PosesInFrame { timestamp: Some(now), frame_id: FRAME_ID.into(), poses });
            }
            if !r.route.is_empty() || !r.tour.is_empty() {
                plan.entities.push(plan_entity(&geo, r, now));
            }
            if let Some(g) = r.goal {
                let (from, to) = (geo.cell_centre(r.at), geo.cell_centre(g));
                goals.entities.push(SceneEntity {
                    timestamp: Some(now),
                    frame_id: FRAME_ID.into(),
                    id: format!("goal{}", r.id),
                    lifetime: Some(foxglove::messages::Duration::new(1, 0)),
                    spheres: vec![SpherePrimitive {
                        pose: Some(pose_at(&geo, g, 0.0)),
                        size: Some(Vector3 { x: 0.4, y: 0.4, z: 0.4 }),
                        color: Some(Color { r: 1.0, g: 0.55, b: 0.0, a: 1.0 }),
                    }],
                    lines: vec![LinePrimitive {
                        thickness: 0.05,
                        points: vec![Point3 { x: from.x, y: from.y, z: 0.0 }, Point3 { x: to.x, y: to.y, z: 0.0 }],
                        color: Some(Color { r: 1.0, g: 0.55, b: 0.0, a: 0.8 }),
                        ..Default::default()
                    }],
                    ..Default::default()
                });
            }
        }
        self.goals.log(&goals);
        self.plan.log(&plan);
        if slow_due {
            self.slow_sent = Some(Instant::now());
        }
    }
}

impl Observer for FoxgloveObserver {
    fn observe(&mut self, frame: &ViewFrame<'_>, _status: Option<&CoordinatorStatus>) {
        self.publish(frame, false);
    }

    fn finish(&mut self, frame: Option<&ViewFrame<'_>>, _status: Option<&CoordinatorStatus>) {
        if let Some(frame) = frame {
            self.publish(frame, true);
        }
        if let Some(mcap) = self.mcap.take() {
            if let Err(e) = mcap.close() {
                tracing::warn!("closing the MCAP recording: {e}");
            }
        }
    }
}

/// A robot's plan: its route (a thick line strip), and its tour from the
/// robot through the stops (a thin one) with a sphere at each stop.
fn plan_entity(geo: &MapGeometry, r: &super::RobotView<'_>, now: Timestamp) -> SceneEntity {
    let point = |c: CellPos| {
        let p = geo.cell_centre(c);
        Point3 { x: p.x, y: p.y, z: 0.05 }
    };
    let hue = (f64::from(r.id) * 0.618_034) % 1.0;
    let colour = Color { r: 0.2 + 0.6 * hue, g: 0.9 - 0.6 * hue, b: 1.0, a: 1.0 };
    let mut lines = Vec::new();
    if !r.route.is_empty() {
        let points = r.route.iter().map(|&c| point(c)).collect();
        lines.push(LinePrimitive { thickness: 0.12, points, color: Some(colour), ..Default::default() });
    }
    if !r.tour.is_empty() {
        let points = std::iter::once(r.at).chain(r.tour.iter().copied()).map(point).collect();
        let colour = Color { a: 0.7, ..colour };
        lines.push(LinePrimitive { thickness: 0.04, points, color: Some(colour), ..Default::default() });
    }
    let spheres = r
        .tour
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let d = if k == 0 { 0.5 } else { 0.3 };
            SpherePrimitive {
                pose: Some(pose_at(geo, c, 0.0)),
                size: Some(Vector3 { x: d, y: d, z: d }),
                color: Some(colour),
            }
        })
        .collect();
    SceneEntity {
        timestamp: Some(now),
        frame_id: FRAME_ID.into(),
        id: format!("plan{}", r.id),
        lifetime: Some(foxglove::messages::Duration::new(1, 0)),
        lines,
        spheres,
        ..Default::default()
    }
}

/// The heading of the robot's last move (0 before it moved).
fn heading(trail: &[CellPos]) -> f64 {
    match trail {
        [.., a, b] if a != b => (f64::from(b.row) - f64::from(a.row)).atan2(f64::from(b.col) - f64::from(a.col)),
        _ => 0.0,
    }
}

fn pose_at(geo: &MapGeometry, cell: CellPos, yaw_rad: f64) -> Pose {
    let p = geo.cell_centre(cell);
    let q = quaternion_of_yaw(yaw_rad);
    Pose {
        position: Some(Vector3 { x: p.x, y: p.y, z: 0.0 }),
        orientation: Some(Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }),
    }
}

/// The map as a `foxglove.Grid`: one int8 `occupancy` per cell, as ROS's
/// `OccupancyGrid` (−1 unknown, 0 free, 100 occupied), rows in the grid's order.
fn grid_message(map: &Grid, geo: &MapGeometry, now: Timestamp) -> FoxGrid {
    let data: Vec<u8> = occupancy_values(map).map(|v| v as u8).collect();
    let o = geo.origin.translation;
    FoxGrid {
        timestamp: Some(now),
        frame_id: FRAME_ID.into(),
        pose: Some(Pose {
            position: Some(Vector3 { x: o.x, y: o.y, z: 0.0 }),
            orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
        }),
        column_count: map.width(),
        cell_size: Some(Vector2 { x: geo.resolution_m, y: geo.resolution_m }),
        row_stride: map.width(),
        cell_stride: 1,
        fields: vec![PackedElementField { name: "occupancy".into(), offset: 0, r#type: NumericType::Int8 as i32 }],
        data: data.into(),
    }
}

/// One labelled, flat cube per room over its cells' bounding box.
fn rooms_message(map: &Grid, rooms: &[u32], geo: &MapGeometry, kind: &str, now: Timestamp) -> SceneUpdate {
    // room -> (min row, min col, max row, max col, cells)
    let mut boxes: BTreeMap<u32, (u32, u32, u32, u32, u64)> = BTreeMap::new();
    for (i, &room) in rooms.iter().enumerate().filter(|(_, &r)| r != NO_ROOM) {
        let p = map.pos(i);
        let b = boxes.entry(room).or_insert((p.row, p.col, p.row, p.col, 0));
        *b = (b.0.min(p.row), b.1.min(p.col), b.2.max(p.row), b.3.max(p.col), b.4 + 1);
    }
    let res = geo.resolution_m;
    let entities = boxes
        .into_iter()
        .map(|(room, (r0, c0, r1, c1, cells))| {
            let (a, b) = (geo.cell_centre(CellPos::new(r0, c0)), geo.cell_centre(CellPos::new(r1, c1)));
            let centre = Vector3 { x: (a.x + b.x) / 2.0, y: (a.y + b.y) / 2.0, z: 0.0 };
            let hue = (room as f64 * 0.618_034) % 1.0;
            let pose =
                Pose { position: Some(centre), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) };
            SceneEntity {
                timestamp: Some(now),
                frame_id: FRAME_ID.into(),
                id: format!("{kind}-room{room}"),
                cubes: vec![CubePrimitive {
                    pose: Some(pose),
                    size: Some(Vector3 { x: b.x - a.x + res, y: b.y - a.y + res, z: 0.02 }),
                    color: Some(Color { r: hue, g: 1.0 - hue, b: 0.6, a: 0.25 }),
                }],
                texts: vec![TextPrimitive {
                    pose: Some(pose),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: Some(Color { r: 1.0, g: 1.0, b: 1.0, a: 1.0 }),
                    text: format!("room {room} ({:.0} m²)", cells as f64 * res * res),
                }],
                ..Default::default()
            }
        })
        .collect();
    // the rooms of the last segmentation replace all of the earlier ones
    let all = SceneEntityDeletion {
        timestamp: Some(now),
        r#type: scene_entity_deletion::Type::All as i32,
        id: String::new(),
    };
    SceneUpdate { deletions: vec![all], entities }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::Message as Ws;

    #[test]
    fn a_foxglove_client_sees_the_channels_and_gets_the_map_it_subscribes_to() {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let mut fox = FoxgloveObserver::start(Some(format!("127.0.0.1:{port}").parse().unwrap()), None).unwrap();
        let map = Grid::from_ascii("..#\n.?#\n", 0.5).unwrap();
        let now = Instant::now();
        let frame = |tiles| ViewFrame {
            elapsed_s: 0.0,
            map: &map,
            merged_tiles: tiles,
            rooms: None,
            predicted_rooms: None,
            predicted: None,
            frontier: vec![],
            robots: vec![],
            finished: false,
        };
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let (channels, map_bytes) = rt.block_on(async {
            let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
            req.headers_mut().insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
            let t = std::time::Duration::from_secs(5);
            let (mut ws, _) = tokio::time::timeout(t, tokio_tungstenite::connect_async(req)).await.unwrap().unwrap();
            let mut channels = BTreeMap::new();
            // serverInfo, then the advertisements of every channel
            while channels.len() < 4 {
                let Ws::Text(text) = tokio::time::timeout(t, ws.next()).await.unwrap().unwrap().unwrap() else {
                    continue;
                };
                let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().unwrap() {
                        channels.insert(
                            c["topic"].as_str().unwrap().to_string(),
                            (c["id"].as_u64().unwrap(), c["schemaName"].as_str().unwrap().to_string()),
                        );
                    }
                }
            }
            let map_id = channels["/map"].0;
            let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": map_id}]});
            ws.send(Ws::text(sub.to_string())).await.unwrap();
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
            fox.observe(&frame(vec![(0, 0, now)]), None);
            loop {
                if let Ws::Binary(b) = tokio::time::timeout(t, ws.next()).await.unwrap().unwrap().unwrap() {
                    break (channels, b.to_vec());
                }
            }
        });
        assert_eq!(channels["/map"].1, "foxglove.Grid");
        assert_eq!(channels["/goals"].1, "foxglove.SceneUpdate");
        assert_eq!(channels["/rooms/observed"].1, "foxglove.SceneUpdate");
        // a message-data frame (opcode 1) for subscription 1, carrying the grid's cells
        assert_eq!(map_bytes[0], 1);
        assert_eq!(u32::from_le_bytes(map_bytes[1..5].try_into().unwrap()), 1);
        let cells: Vec<u8> = [0i8, 0, 100, 0, -1, 100].iter().map(|&v| v as u8).collect();
        assert!(map_bytes.windows(cells.len()).any(|w| w == cells.as_slice()), "the cells are not in the message");
    }
}
