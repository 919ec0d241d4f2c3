//! A robot on ROS 2 (`p2x agent --sensor ros2`): its `sensor_msgs/msg/LaserScan`
//! (`<prefix>/scan`) and its pose in the map frame, a
//! `geometry_msgs/msg/PoseStamped` (`<prefix>/pose`), over Zenoh as
//! rmw_zenoh carries them, become [`Scan`]s on the agent's sensor route;
//! each goal the coordinator sends it goes back out as a `PoseStamped`
//! (`<prefix>/goal_pose`, the topic Nav2 takes goals on), in the frame `map`.
//!
//! Every sample is hostile until decoded ([`p2x_protocol::ros2::cdr`]):
//! a bad one is counted and logged at a limited rate, never acted on. A
//! scan before any pose is counted too (no pose, no map).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nalgebra::{Isometry2, UnitQuaternion};
use p2x_core::grid::frames::{pose, quaternion_of_yaw, yaw_of, yaw_of_quaternion, MapGeometry};
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::{Bus, BusError, Listen, Route};
use p2x_protocol::codec::LogLimit;
use p2x_protocol::msg::{Envelope, Message, RobotId, Scan};
use p2x_protocol::ros2::cdr::{Header, LaserScan, Pose, PoseStamped, Time};
use p2x_protocol::ros2::{topic_path, Ros2Link, Ros2Node, LASER_SCAN, POSE_STAMPED};

/// What the bridge did, for the agent's report and the tests.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct BridgeCounters {
    /// Scans turned into [`Scan`]s.
    pub scans: u64,
    /// Poses taken.
    pub poses: u64,
    /// Goals published as `PoseStamped`.
    pub goals: u64,
    /// Samples that did not decode (or broke a bound).
    pub bad_samples: u64,
    /// Scans that came before any pose.
    pub scans_without_pose: u64,
}

/// Where the bridge's topics are.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// The robot.
    pub id: RobotId,
    /// ROS domain.
    pub domain: u32,
    /// Topic prefix (`/robot1`, or empty).
    pub prefix: String,
    /// How the session reaches the robot.
    pub link: Ros2Link,
}

/// Run the bridge until `stop` is set: ROS 2 in, [`Scan`]s out on `bus`,
/// goals back to ROS 2. `frame` gives the map frame (its cells are ignored).
pub fn run_bridge(
    bus: &dyn Bus,
    config: &BridgeConfig,
    frame: &Grid,
    stop: &AtomicBool,
) -> Result<BridgeCounters, BusError> {
    let node = Ros2Node::open(config.domain, &format!("p2x_agent_{}", config.id), &config.link)?;
    let scans = node.subscribe(&topic_path(&config.prefix, "scan"), &LASER_SCAN)?;
    let poses = node.subscribe(&topic_path(&config.prefix, "pose"), &POSE_STAMPED)?;
    let goal_out = node.publisher(&topic_path(&config.prefix, "goal_pose"), &POSE_STAMPED)?;
    let downlink = bus.listen(Listen::Downlink(config.id))?;
    tracing::info!("robot {} on ROS 2 domain {} (zenoh id {})", config.id, config.domain, node.zid());
    let geo = MapGeometry::of(frame);
    let log = LogLimit::default();
    let mut n = BridgeCounters::default();
    let mut robot: Option<Isometry2<f64>> = None;
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let mut idle = true;
        while let Ok(bytes) = poses.samples.try_recv() {
            idle = false;
            match PoseStamped::decode(&bytes) {
                Ok(p) => {
                    let [x, y, z, w] = p.pose.orientation;
                    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                    robot = Some(pose(p.pose.position[0], p.pose.position[1], yaw_of_quaternion(&q)));
                    n.poses += 1;
                }
                Err(e) => {
                    n.bad_samples += 1;
                    log.warn("ros2_bad_pose", || format!("robot {}: dropped a pose: {e}", config.id));
                }
            }
        }
        while let Ok(bytes) = scans.samples.try_recv() {
            idle = false;
            let scan = match LaserScan::decode(&bytes) {
                Ok(s) => s,
                Err(e) => {
                    n.bad_samples += 1;
                    log.warn("ros2_bad_scan", || format!("robot {}: dropped a scan: {e}", config.id));
                    continue;
                }
            };
            let Some(sensor) = robot else {
                n.scans_without_pose += 1;
                log.warn("ros2_no_pose", || format!("robot {}: a scan before any pose", config.id));
                continue;
            };
            seq += 1;
            let msg = Scan {
                seq,
                x_m: sensor.translation.x,
                y_m: sensor.translation.y,
                yaw_rad: yaw_of(&sensor),
                angle_min_rad: f64::from(scan.angle_min),
                angle_increment_rad: f64::from(scan.angle_increment),
                range_max_m: f64::from(scan.range_max),
                ranges_m: scan.ranges,
            };
            // the fleet's own bounds (the receiver checks them too): a bad one is counted here
            let message = Message::Scan(msg);
            if let Err(e) = p2x_protocol::validate::check(&message) {
                n.bad_samples += 1;
                log.warn("ros2_bad_scan", || format!("robot {}: dropped a scan: {e}", config.id));
                continue;
            }
            bus.send(Route::Sensor(config.id), &Envelope::new(config.id, message))?;
            n.scans += 1;
        }
        while let Ok(e) = downlink.try_recv() {
            idle = false;
            let Message::Goal(goal) = e.message else { continue };
            // the goal's target, also for a plan beyond the frontier: the
            // robot's own navigation drives to the observed cell through
            // which the plan leaves the map (its viewpoint may be unknown)
            let Some(target) = goal.target else { continue };
            let cell = CellPos::new(target.row, target.col);
            let goal_pose = goal_pose_of(&geo, cell, robot.as_ref());
            if let Err(e) = goal_out.put(goal_pose.encode()) {
                log.warn("ros2_goal", || format!("robot {}: publishing a goal: {e}", config.id));
            } else {
                n.goals += 1;
            }
        }
        if idle {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    n.bad_samples += scans.dropped.load(Ordering::Relaxed) + poses.dropped.load(Ordering::Relaxed);
    Ok(n)
}

/// The goal on `cell` as a `PoseStamped` in `map`, facing away from the robot.
pub fn goal_pose_of(geo: &MapGeometry, cell: CellPos, robot: Option<&Isometry2<f64>>) -> PoseStamped {
    let target = geo.cell_centre(cell);
    let yaw = robot.map_or(0.0, |r| {
        let d = target.coords - r.translation.vector;
        if d.norm() > 1e-9 {
            d.y.atan2(d.x)
        } else {
            yaw_of(r)
        }
    });
    let q = quaternion_of_yaw(yaw);
    PoseStamped {
        header: Header { stamp: Time::now(), frame_id: "map".into() },
        pose: Pose { position: [target.x, target.y, 0.0], orientation: [q.i, q.j, q.k, q.w] },
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_goal_faces_away_from_the_robot_in_the_map_frame() {
        let g = Grid::from_ascii("....\n....\n", 0.5).unwrap();
        let geo = MapGeometry::of(&g);
        let robot = geo.robot_pose(CellPos::new(0, 0), 0.0);
        let p = goal_pose_of(&geo, CellPos::new(0, 3), Some(&robot));
        assert_eq!(p.pose.position, [1.75, 0.25, 0.0]);
        let [x, y, z, w] = p.pose.orientation;
        let yaw = yaw_of_quaternion(&UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)));
        assert!(yaw.abs() < 1e-12, "{yaw}");
        let below = goal_pose_of(&geo, CellPos::new(1, 0), Some(&robot));
        let [x, y, z, w] = below.pose.orientation;
        let yaw = yaw_of_quaternion(&UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)));
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{yaw}");
    }
}
