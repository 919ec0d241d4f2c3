//! Wire messages. Every message travels inside an [`Envelope`] whose header
//! (protocol version, robot id) keeps the same layout in every version, so a
//! peer on another version is recognised and refused rather than misread.

use serde::{Deserialize, Serialize};

pub use crate::wire_bytes::WireBytes;

/// A robot's id within its fleet.
pub type RobotId = u32;

/// Side of a square map tile, in cells.
pub const TILE_CELLS: u32 = 64;

/// A grid cell (row, column) in the fleet's shared map frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct WireCell {
    /// Row (0 at the top).
    pub row: u32,
    /// Column (0 at the left).
    pub col: u32,
}

/// The shared map frame every robot of a fleet maps into.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapFrame {
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Cell side (m).
    pub resolution_m: f64,
    /// World x (m) of cell (0, 0)'s corner.
    pub origin_x_m: f64,
    /// World y (m) of cell (0, 0)'s corner.
    pub origin_y_m: f64,
}

impl MapFrame {
    /// Tiles across and down.
    pub fn tiles(&self) -> (u32, u32) {
        (self.width.div_ceil(TILE_CELLS), self.height.div_ceil(TILE_CELLS))
    }
    /// Cells (columns, rows) of tile (`tx`, `ty`); edge tiles are cut at the
    /// map border, and a tile beyond it (any index from the wire) has none.
    pub fn tile_size(&self, tx: u32, ty: u32) -> (u32, u32) {
        let w = TILE_CELLS.min(self.width.saturating_sub(tx.saturating_mul(TILE_CELLS)));
        let h = TILE_CELLS.min(self.height.saturating_sub(ty.saturating_mul(TILE_CELLS)));
        (w, h)
    }
}

/// A robot's registration, repeated until the coordinator answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// Human-readable name (host, model…).
    pub name: String,
    /// The map frame the robot maps into.
    pub frame: MapFrame,
    /// Where the robot stands.
    pub at: WireCell,
    /// The sequence number of the last map tile it sent (0 for none): a
    /// restarted robot numbers from 0 again, so the coordinator counts its
    /// tiles from here.
    pub map_seq: u64,
}

/// The coordinator's answer to [`Hello`]: registered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    /// Coordinator instance (changes when it restarts).
    pub coordinator: u64,
}

/// The coordinator's answer to [`Hello`]: refused, with the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refused {
    /// Why (shown to the operator on both sides).
    pub reason: String,
}

/// Cell states on the wire: 2 bits per cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum WireState {
    /// Never observed.
    Unknown = 0,
    /// Observed free.
    Free = 1,
    /// Observed occupied.
    Occupied = 2,
}

/// One tile of a robot's local map: the full state of its cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapTile {
    /// Per-robot sequence number of map messages (1, 2, …).
    pub seq: u64,
    /// Tile column.
    pub tx: u32,
    /// Tile row.
    pub ty: u32,
    /// Cells row-major, 4 per byte (low bits first), see [`pack_cells`];
    /// one byte string on the wire (copied whole, not element by element);
    /// a large tile received over shared memory or Zenoh borrows its
    /// receive buffer instead of a copy ([`WireBytes`]).
    pub packed: WireBytes,
}

/// Pack cell states 4 to a byte.
pub fn pack_cells(states: &[WireState]) -> Vec<u8> {
    let mut out = vec![0u8; states.len().div_ceil(4)];
    for (i, &s) in states.iter().enumerate() {
        out[i / 4] |= (s as u8) << ((i % 4) * 2);
    }
    out
}

/// Unpack `count` cell states; `None` when `packed` has the wrong length or
/// holds the unused code 3.
pub fn unpack_cells(packed: &[u8], count: usize) -> Option<Vec<WireState>> {
    if packed.len() != count.div_ceil(4) {
        return None;
    }
    (0..count)
        .map(|i| match (packed[i / 4] >> ((i % 4) * 2)) & 3 {
            0 => Some(WireState::Unknown),
            1 => Some(WireState::Free),
            2 => Some(WireState::Occupied),
            _ => None,
        })
        .collect()
}

/// A planar range scan from a robot (or its bridge) to its agent: the
/// sensor pose in the fleet's world frame and one range per ray.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    /// Per-robot scan sequence number.
    pub seq: u64,
    /// Sensor position x (m).
    pub x_m: f64,
    /// Sensor position y (m).
    pub y_m: f64,
    /// Sensor heading (rad, counter-clockwise from +x).
    pub yaw_rad: f64,
    /// First ray's angle relative to the heading (rad).
    pub angle_min_rad: f64,
    /// Angle between rays (rad).
    pub angle_increment_rad: f64,
    /// Ranges at or beyond this (m) hit nothing.
    pub range_max_m: f64,
    /// Range per ray (m); non-finite = no return.
    pub ranges_m: Vec<f32>,
}

/// What a robot is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RobotMode {
    /// Waiting for a goal.
    Idle,
    /// Following a coordinator goal.
    Following,
    /// Exploring alone: the coordinator is silent.
    Solo,
    /// Nothing left to explore.
    Finished,
}

/// A robot's pose and odometry, sent on every move and at least at 2 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Per-robot pose sequence number.
    pub seq: u64,
    /// The cell it stands on.
    pub at: WireCell,
    /// Heading (rad, counter-clockwise from +x).
    pub yaw_rad: f64,
    /// Path driven so far (m).
    pub path_m: f64,
    /// What it is doing.
    pub mode: RobotMode,
    /// The last map sequence number it has sent.
    pub map_seq: u64,
}

/// A ranked alternative goal with its cost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Alternative {
    /// Target cell.
    pub target: WireCell,
    /// Cost the coordinator gave it (lower is better).
    pub cost: f64,
}

/// The coordinator's goal for one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Plan id (increasing per coordinator); feedback refers to it.
    pub plan_id: u64,
    /// Target frontier cell; `None` means exploration is finished.
    pub target: Option<WireCell>,
    /// Room of the target in the coordinator's segmentation, if any.
    pub room: Option<u32>,
    /// Next-best targets, best first.
    pub alternatives: Vec<Alternative>,
    /// The planned path on the merged map, robot cell first (the robot's own
    /// map may not know cells another robot saw); empty = plan it yourself.
    /// With a `plan`, the route to its viewpoint, beyond the frontier.
    pub route: Vec<WireCell>,
    /// The goal expires this many ms after it was sent.
    pub expiry_ms: u32,
    /// A plan beyond the frontier (a strategy that trusts its predicted
    /// map): the robot follows `route` to the viewpoint, stepping onto a
    /// cell only once its own map shows it free, and the goal ends when the
    /// plan's targets are observed. `None`: drive to `target`.
    pub plan: Option<GoalPlan>,
}

/// What a plan beyond the frontier is for ([`Goal::plan`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalPlan {
    /// The cell the route ends at (it may be unknown on every map yet).
    pub viewpoint: WireCell,
    /// The cells the viewpoint is for: the plan ends once the robot's map
    /// has observed every one of them (at most
    /// [`crate::validate::MAX_PLAN_TARGETS`]).
    pub targets: Vec<WireCell>,
}

impl Goal {
    /// The goal that ends the mission: no target (exploration is finished).
    pub fn end() -> Self {
        Self { plan_id: 0, target: None, room: None, alternatives: vec![], route: vec![], expiry_ms: 0, plan: None }
    }
}

/// How a goal ended, or how it is going.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum GoalStatus {
    /// Standing on the target.
    Reached,
    /// The target stopped being a frontier on the way (seen).
    Cleared,
    /// No path to the target on the robot's map.
    Unreachable,
    /// Under way, this far (m) from the target along the path.
    Progress {
        /// Remaining path (m).
        remaining_m: f64,
    },
    /// A plan's targets were all observed on the way ([`GoalPlan`]).
    Seen,
    /// A plan's next cell is observed not free.
    Blocked,
    /// A plan's next cell is not observed yet.
    Unknown,
}

/// A robot's feedback on a goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feedback {
    /// The goal's plan id.
    pub plan_id: u64,
    /// What happened.
    pub status: GoalStatus,
    /// The robot's cell now.
    pub at: WireCell,
    /// Whether the target cell is still a frontier on the robot's map.
    pub still_frontier: bool,
    /// Map messages up to this sequence number reflect what it saw.
    pub map_seq: u64,
}

/// Per-stage timing of a planning cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTime {
    /// Stage name.
    pub stage: String,
    /// Duration (ms).
    pub ms: f64,
}

/// One robot in the coordinator's status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotStatus {
    /// Robot id.
    pub robot: RobotId,
    /// Last reported cell.
    pub at: WireCell,
    /// Path driven (m).
    pub path_m: f64,
    /// Its current goal, if any.
    pub goal: Option<WireCell>,
}

/// The coordinator's status, published on every cycle and as a heartbeat.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoordinatorStatus {
    /// Coordinator instance.
    pub coordinator: u64,
    /// Planning cycles so far.
    pub cycles: u64,
    /// Last cycle's duration (ms) and its stages.
    pub cycle_ms: f64,
    /// Stage timings of the last cycle.
    pub stages: Vec<StageTime>,
    /// Registered robots.
    pub robots: Vec<RobotStatus>,
    /// Known (free or occupied) cells of the merged map.
    pub known_cells: u64,
    /// Free cells of the merged map.
    pub free_cells: u64,
    /// Frontier clusters in the last cycle.
    pub frontiers: u32,
    /// Rooms of the last segmentation that still have frontiers.
    pub open_rooms: u32,
    /// No frontier is left.
    pub finished: bool,
}

/// Every message, by what it carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Robot → coordinator: register.
    Hello(Hello),
    /// Coordinator → robot: registered.
    Welcome(Welcome),
    /// Coordinator → robot: refused.
    Refused(Refused),
    /// Robot → coordinator: a map tile.
    MapTile(MapTile),
    /// Coordinator → robot: send every tile again.
    ResyncRequest,
    /// Coordinator → robot: send again every tile last sent after this
    /// sequence number (a coordinator resumed from its saved state).
    ResyncSince(u64),
    /// Robot → coordinator: pose.
    Pose(Pose),
    /// Coordinator → robot: goal.
    Goal(Goal),
    /// Robot → coordinator: goal feedback.
    Feedback(Feedback),
    /// Coordinator → robot: drop goal `plan_id` (another robot cleared it)
    /// and report where you stand.
    CancelGoal(u64),
    /// Coordinator → everyone: status.
    Status(CoordinatorStatus),
    /// Robot → coordinator: leaving.
    Bye,
    /// Robot's sensor (bridge) → its agent: a range scan.
    Scan(Scan),
    /// Coordinator → everyone: it is stopping (a signal or its runtime
    /// limit); robots explore alone and register with the next one.
    Stopping(Stopping),
}

/// The coordinator's last word before it stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stopping {
    /// Coordinator instance.
    pub coordinator: u64,
}

impl Message {
    /// Short name of the variant (logs, key expressions).
    pub fn kind(&self) -> &'static str {
        match self {
            Message::Hello(_) => "hello",
            Message::Welcome(_) | Message::Refused(_) | Message::ResyncRequest | Message::ResyncSince(_) => "control",
            Message::MapTile(_) => "map",
            Message::Pose(_) => "pose",
            Message::Goal(_) | Message::CancelGoal(_) => "goal",
            Message::Feedback(_) => "feedback",
            Message::Status(_) | Message::Stopping(_) => "status",
            Message::Bye => "bye",
            Message::Scan(_) => "scan",
        }
    }
}

/// A message with its header: the protocol version and the robot it is from
/// (robot → coordinator) or for (coordinator → robot; 0 for status).
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// Protocol version of the sender.
    pub version: u16,
    /// Robot the message is from or for.
    pub robot: RobotId,
    /// The message.
    pub message: Message,
}

impl Envelope {
    /// A message in this build's protocol version.
    pub fn new(robot: RobotId, message: Message) -> Self {
        Self { version: crate::PROTOCOL_VERSION, robot, message }
    }
}
