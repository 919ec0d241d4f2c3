//! ROS 2 over Zenoh, the way rmw_zenoh carries it, so that a ROS 2 node on
//! rmw_zenoh and p2x read each other's topics:
//!
//! - a topic `/ns/name` of type `pkg/msg/T` is the key expression
//!   `<domain>/ns/name/pkg::msg::dds_::T_/<type hash>` (the hash is RIHS01,
//!   the tests check ours against `rosbags`' own computation); p2x
//!   subscribes with `*` in place of the hash, so a peer of another
//!   distribution (or one that sends no hash) is still heard;
//! - the payload is CDR ([`cdr`]);
//! - each sample carries rmw_zenoh's attachment: the sequence number and
//!   the source timestamp (ns) as little-endian `i64`, then the 16-byte
//!   source GID (zenoh-ext's serialisation of that tuple);
//! - every publisher declares the liveliness token rmw_zenoh's graph reads
//!   (`@ros2_lv/<domain>/<zid>/0/<id>/MP/%/%/<node>/<%-mangled topic>/<type>/<hash>/<qos>`),
//!   so `ros2 topic list` sees it.
//!
//! The session is separate from the fleet's transport: it listens on the
//! given endpoints (rmw_zenoh's router port by default) or follows a
//! Zenoh config file.

pub mod cdr;

use std::path::PathBuf;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::mpsc;

use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::Wait;

use crate::bus::BusError;

/// A ROS 2 message type: its name and its RIHS01 type hash.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosType {
    /// `pkg/msg/Name`.
    pub name: &'static str,
    /// `RIHS01_…`.
    pub hash: &'static str,
}

/// `nav_msgs/msg/OccupancyGrid`.
pub const OCCUPANCY_GRID: RosType = RosType {
    name: "nav_msgs/msg/OccupancyGrid",
    hash: "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
};
/// `sensor_msgs/msg/LaserScan`.
pub const LASER_SCAN: RosType = RosType {
    name: "sensor_msgs/msg/LaserScan",
    hash: "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
};
/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/PoseStamped",
    hash: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
};

/// Largest ROS 2 sample accepted (a 100-million-cell map is 100 MB).
pub const MAX_SAMPLE_BYTES: usize = 128 << 20;

impl RosType {
    /// The DDS form rmw_zenoh puts in keys: `pkg::msg::dds_::Name_`.
    pub fn dds_name(&self) -> String {
        let mut parts: Vec<&str> = self.name.split('/').collect();
        let last = parts.pop().unwrap_or_default();
        format!("{}::dds_::{last}_", parts.join("::"))
    }
}

/// How the ROS 2 session reaches the robots.
#[derive(Debug, Clone)]
pub enum Ros2Link {
    /// Listen on these endpoints (peer mode, no multicast scouting).
    Listen(Vec<String>),
    /// A Zenoh JSON5 config file.
    Config(PathBuf),
}

/// A topic name joined to a prefix, without leading or doubled slashes:
/// `("/robot1", "scan")` → `robot1/scan`.
pub fn topic_path(prefix: &str, name: &str) -> String {
    prefix.split('/').chain(name.split('/')).filter(|s| !s.is_empty()).collect::<Vec<_>>().join("/")
}

/// The key expression of `topic` (a path as [`topic_path`] gives) of `ty` in `domain`.
pub fn topic_key(domain: u32, topic: &str, ty: &RosType) -> String {
    format!("{domain}/{topic}/{}/{}", ty.dds_name(), ty.hash)
}

/// One ROS 2 participant: a Zenoh session, its publishers and subscribers.
pub struct Ros2Node {
    session: zenoh::Session,
    domain: u32,
    node: String,
    gid: [u8; 16],
    next_entity: std::sync::atomic::AtomicU32,
    _node_token: LivelinessToken,
}

/// A publisher of one topic.
pub struct Ros2Publisher {
    publisher: Publisher<'static>,
    gid: [u8; 16],
    seq: AtomicI64,
    _token: LivelinessToken,
}

/// A subscription: its samples' payloads arrive on `samples`.
pub struct Ros2Subscription {
    /// Payloads, newest last (a bounded channel: a flood is dropped, counted in `dropped`).
    pub samples: mpsc::Receiver<Vec<u8>>,
    /// Samples dropped for being too big or for a full channel.
    pub dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
    _subscriber: Subscriber<()>,
}

fn transport(e: impl std::fmt::Display) -> BusError {
    BusError::transport("ros2", e)
}

impl Ros2Node {
    /// Open a session in `domain` as node `node` (a ROS 2 name: letters, digits, `_`).
    pub fn open(domain: u32, node: &str, link: &Ros2Link) -> Result<Self, BusError> {
        let mut config = match link {
            Ros2Link::Config(path) => {
                zenoh::Config::from_file(path).map_err(|e| transport(format!("config {}: {e}", path.display())))?
            }
            Ros2Link::Listen(endpoints) => {
                let mut c = zenoh::Config::default();
                let list: Vec<String> = endpoints.iter().map(|e| format!("\"{}\"", e.replace('"', ""))).collect();
                c.insert_json5("mode", "\"peer\"").map_err(transport)?;
                c.insert_json5("scouting/multicast/enabled", "false").map_err(transport)?;
                c.insert_json5("listen/endpoints", &format!("[{}]", list.join(","))).map_err(transport)?;
                c
            }
        };
        config
            .insert_json5("transport/link/rx/max_message_size", &(MAX_SAMPLE_BYTES + (64 << 10)).to_string())
            .map_err(transport)?;
        let session = zenoh::open(config).wait().map_err(transport)?;
        let zid = session.zid();
        let mut gid = [0u8; 16];
        let z = zid.to_le_bytes();
        gid[..z.len().min(16)].copy_from_slice(&z[..z.len().min(16)]);
        let node_token = session
            .liveliness()
            .declare_token(format!("@ros2_lv/{domain}/{zid}/0/0/NN/%/%/{node}"))
            .wait()
            .map_err(transport)?;
        Ok(Self {
            session,
            domain,
            node: node.to_string(),
            gid,
            next_entity: std::sync::atomic::AtomicU32::new(1),
            _node_token: node_token,
        })
    }

    /// The session's Zenoh id.
    pub fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    /// Publish `topic` (a path, as [`topic_path`] gives) of type `ty`.
    pub fn publisher(&self, topic: &str, ty: &RosType) -> Result<Ros2Publisher, BusError> {
        let key = topic_key(self.domain, topic, ty);
        let publisher = self.session.declare_publisher(key).wait().map_err(transport)?;
        let id = self.next_entity.fetch_add(1, Ordering::Relaxed);
        let mut gid = self.gid;
        gid[12..16].copy_from_slice(&id.to_le_bytes());
        let mangled = format!("%{}", topic.replace('/', "%"));
        let token = format!(
            "@ros2_lv/{}/{}/0/{id}/MP/%/%/{}/{mangled}/{}/{}/::,:,:,,",
            self.domain,
            self.session.zid(),
            self.node,
            ty.dds_name(),
            ty.hash
        );
        let token = self.session.liveliness().declare_token(token).wait().map_err(transport)?;
        Ok(Ros2Publisher { publisher, gid, seq: AtomicI64::new(0), _token: token })
    }

    /// Subscribe to `topic` of type `ty`, whatever the publisher's type hash.
    pub fn subscribe(&self, topic: &str, ty: &RosType) -> Result<Ros2Subscription, BusError> {
        let key = format!("{}/{topic}/{}/*", self.domain, ty.dds_name());
        let (tx, rx) = mpsc::sync_channel(64);
        let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let counted = dropped.clone();
        let subscriber = self
            .session
            .declare_subscriber(key)
            .callback(move |sample| {
                let payload = sample.payload();
                if payload.len() > MAX_SAMPLE_BYTES || tx.try_send(payload.to_bytes().into_owned()).is_err() {
                    counted.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(transport)?;
        Ok(Ros2Subscription { samples: rx, dropped, _subscriber: subscriber })
    }
}

impl Ros2Publisher {
    /// Put one CDR message, with rmw_zenoh's attachment.
    pub fn put(&self, cdr: Vec<u8>) -> Result<(), BusError> {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) + 1;
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let mut attachment = Vec::with_capacity(32);
        attachment.extend_from_slice(&seq.to_le_bytes());
        attachment.extend_from_slice(&(now.as_nanos() as i64).to_le_bytes());
        attachment.extend_from_slice(&self.gid);
        self.publisher.put(cdr).attachment(attachment).wait().map_err(transport)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_rmw_zenohs() {
        assert_eq!(OCCUPANCY_GRID.dds_name(), "nav_msgs::msg::dds_::OccupancyGrid_");
        assert_eq!(topic_path("", "/map"), "map");
        assert_eq!(topic_path("/robot1/", "scan"), "robot1/scan");
        assert_eq!(
            topic_key(3, "robot1/scan", &LASER_SCAN),
            format!("3/robot1/scan/sensor_msgs::msg::dds_::LaserScan_/{}", LASER_SCAN.hash)
        );
    }
}
