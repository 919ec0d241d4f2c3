//! ROS 2: the merged map published as `nav_msgs/msg/OccupancyGrid` on
//! `<prefix>/map` over Zenoh as rmw_zenoh carries it
//! ([`p2x_protocol::ros2`]), at most once a second while it changes, at
//! least every 5 s, and once at the end, in the frame `map`.

use std::time::Duration;

use p2x_core::grid::frames::MapGeometry;
use p2x_protocol::msg::CoordinatorStatus;
use p2x_protocol::ros2::cdr::{Header, OccupancyGrid, Pose, Time};
use p2x_protocol::ros2::{topic_path, Ros2Link, Ros2Node, Ros2Publisher, OCCUPANCY_GRID};

use super::{occupancy_values, MapPacing, Observer, ViewFrame};
use crate::error::Result;

/// The map goes out at most this often.
const MAP_EVERY: Duration = Duration::from_secs(1);
/// ... and at least this often, changed or not (for late subscribers:
/// there is no transient-local history here).
const MAP_AGAIN: Duration = Duration::from_secs(5);

/// Publishes the merged map to ROS 2.
pub struct Ros2Observer {
    node: Ros2Node,
    map: Ros2Publisher,
    pacing: MapPacing,
    load_time: Time,
}

impl Ros2Observer {
    /// A node `p2x_coordinator` in `domain`, publishing `<prefix>/map`.
    pub fn start(domain: u32, prefix: &str, link: &Ros2Link) -> Result<Self> {
        let node = Ros2Node::open(domain, "p2x_coordinator", link)?;
        let map = node.publisher(&topic_path(prefix, "map"), &OCCUPANCY_GRID)?;
        Ok(Self { node, map, pacing: MapPacing::new(MAP_EVERY, Some(MAP_AGAIN)), load_time: Time::now() })
    }

    /// The session's Zenoh id.
    pub fn zid(&self) -> String {
        self.node.zid()
    }

    fn publish(&mut self, frame: &ViewFrame<'_>, at_the_end: bool) {
        if !self.pacing.due(!frame.merged_tiles.is_empty(), at_the_end) {
            return;
        }
        let msg = occupancy_grid(frame, self.load_time);
        if let Err(e) = self.map.put(msg.encode()) {
            tracing::warn!("publishing the map to ROS 2: {e}");
        }
    }
}

/// The merged map as an `OccupancyGrid` in the frame `map` (−1 unknown, 0 free, 100 occupied).
pub fn occupancy_grid(frame: &ViewFrame<'_>, load_time: Time) -> OccupancyGrid {
    let geo = MapGeometry::of(frame.map);
    let o = geo.origin.translation;
    let q = p2x_core::grid::frames::quaternion_of_yaw(geo.origin.rotation.angle());
    OccupancyGrid {
        header: Header { stamp: Time::now(), frame_id: "map".into() },
        map_load_time: load_time,
        resolution: geo.resolution_m as f32,
        width: geo.width,
        height: geo.height,
        origin: Pose { position: [o.x, o.y, 0.0], orientation: [q.i, q.j, q.k, q.w] },
        data: occupancy_values(frame.map).collect(),
    }
}

impl Observer for Ros2Observer {
    fn observe(&mut self, frame: &ViewFrame<'_>, _status: Option<&CoordinatorStatus>) {
        self.publish(frame, false);
    }
    fn finish(&mut self, frame: Option<&ViewFrame<'_>>, _status: Option<&CoordinatorStatus>) {
        if let Some(frame) = frame {
            self.publish(frame, true);
        }
    }
}
