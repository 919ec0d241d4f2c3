//! A robot turned hostile (`loadtest --flood`, `chaos --flood`): registered
//! under its own id, with its own session (and, secure, its own valid
//! certificate), it floods its own keys as fast as the link takes them:
//! full map tiles (every cell of the tile, its sequence numbers counting
//! up), malformed frames, and poses at 10 kHz. The coordinator's per-robot
//! budget must keep it from starving the honest robots. Its tiles carry
//! unknown cells only: what is measured is the load, not a lie about the
//! map (which no budget can catch).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use p2x_protocol::bus::zenoh::ZenohBus;
use p2x_protocol::bus::{Bus, Route};
use p2x_protocol::codec::encode;
use p2x_protocol::fuzz::FuzzRng;
use p2x_protocol::keys::robot_key;
use p2x_protocol::msg::*;

/// What the flood sent.
#[derive(Debug, Default)]
pub struct FloodCounts {
    /// Messages put on its keys.
    pub messages: AtomicU64,
    /// Their bytes.
    pub bytes: AtomicU64,
}

/// Poses this often (10 kHz).
const POSE_EVERY: Duration = Duration::from_micros(100);

/// Flood from robot `id` of `fleet` on `bus` (its own session) until `stop`.
pub fn flood(bus: &ZenohBus, fleet: &str, id: RobotId, frame: MapFrame, stop: &AtomicBool, counts: &FloodCounts) {
    let count = |bytes: usize| {
        counts.messages.fetch_add(1, Ordering::Relaxed);
        counts.bytes.fetch_add(bytes as u64, Ordering::Relaxed);
    };
    let hello =
        Hello { name: "flood".into(), frame, at: WireCell { row: frame.height / 2, col: frame.width / 2 }, map_seq: 0 };
    let _ = bus.send(Route::Uplink(id), &Envelope::new(id, Message::Hello(hello)));
    let tiles_x = frame.width.div_ceil(TILE_CELLS).max(1);
    let tiles_y = frame.height.div_ceil(TILE_CELLS).max(1);
    let packed = pack_cells(&vec![WireState::Unknown; (TILE_CELLS * TILE_CELLS) as usize]);
    let (map_key, pose_key) = (robot_key(fleet, id, "map"), robot_key(fleet, id, "pose"));
    let mut rng = FuzzRng::new(u64::from(id));
    let (mut seq, mut pose_seq) = (0u64, 0u64);
    let mut next_pose = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        seq += 1;
        let tile = MapTile {
            seq,
            tx: rng.below(u64::from(tiles_x)) as u32,
            ty: rng.below(u64::from(tiles_y)) as u32,
            packed: packed.clone().into(),
        };
        if let Ok(bytes) = encode(&Envelope::new(id, Message::MapTile(tile))) {
            count(bytes.len());
            let _ = bus.put_raw(&map_key, bytes);
        }
        let garbage: Vec<u8> = (0..1024).map(|_| rng.next_u64() as u8).collect();
        count(garbage.len());
        let _ = bus.put_raw(&map_key, garbage);
        // at 10 kHz, catching up at most a millisecond behind
        next_pose = next_pose.max(Instant::now() - Duration::from_millis(1));
        while Instant::now() >= next_pose {
            next_pose += POSE_EVERY;
            pose_seq += 1;
            let pose = Pose {
                seq: pose_seq,
                at: WireCell { row: frame.height / 2, col: frame.width / 2 },
                yaw_rad: 0.0,
                path_m: 0.0,
                mode: RobotMode::Idle,
                map_seq: seq,
            };
            if let Ok(bytes) = encode(&Envelope::new(id, Message::Pose(pose))) {
                count(bytes.len());
                let _ = bus.put_raw(&pose_key, bytes);
            }
        }
    }
}
