//! A structure-aware generator of hostile input, on stable Rust and seeded:
//! every message type with edge-case numbers (NaN, infinities, huge and
//! negative values), lengths around every bound, other robots' headers and
//! other versions, plus byte-level mutations of valid encodings (bit flips,
//! truncation, splices, overwritten varints). `p2x fuzz` feeds it to the
//! decoder and then to the coordinator's and the agent's state machines.

use crate::codec::{encode, MAGIC};
use crate::msg::*;
use crate::validate;

/// A small seeded generator (SplitMix64): deterministic for a seed.
#[derive(Debug, Clone)]
pub struct FuzzRng(u64);

impl FuzzRng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: u64) -> u64 {
        if n == 0 {
            0
        } else {
            self.next_u64() % n
        }
    }
    /// True with probability `p_percent` / 100.
    pub fn chance(&mut self, p_percent: u64) -> bool {
        self.below(100) < p_percent
    }
    fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.below(items.len() as u64) as usize]
    }
    /// An f64 that is often an edge case.
    pub fn f64(&mut self) -> f64 {
        let edge = [0.0, -0.0, 1.0, -1.0, 0.2, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, -1e308, 1e-320, 5e6];
        if self.chance(40) {
            self.pick(&edge)
        } else {
            (self.next_u64() as f64 / u64::MAX as f64 - 0.5) * 200.0
        }
    }
    /// A u32 that is often an edge case or small.
    pub fn u32(&mut self, typical: u32) -> u32 {
        match self.below(10) {
            0 => self.pick(&[0, 1, u32::MAX, u32::MAX - 1, 1 << 31, 5000, 65536]),
            1 => self.next_u64() as u32,
            _ => self.below(u64::from(typical.max(1))) as u32,
        }
    }
    /// A u64 that is often an edge case or small.
    pub fn u64(&mut self, typical: u64) -> u64 {
        match self.below(10) {
            0 => self.pick(&[0, 1, u64::MAX, 1 << 40, 1 << 20]),
            1 => self.next_u64(),
            _ => self.below(typical.max(1)),
        }
    }
    /// A length, sometimes just past `bound`.
    pub fn len(&mut self, typical: usize, bound: usize) -> usize {
        match self.below(20) {
            0 => bound + 1,
            1 => bound,
            _ => self.below(typical as u64 + 1) as usize,
        }
    }
}

fn cell(r: &mut FuzzRng) -> WireCell {
    WireCell { row: r.u32(80), col: r.u32(80) }
}

fn text(r: &mut FuzzRng) -> String {
    let n = r.len(16, validate::MAX_TEXT_BYTES);
    (0..n).map(|_| char::from(b'a' + r.below(26) as u8)).collect()
}

fn frame(r: &mut FuzzRng) -> MapFrame {
    if r.chance(50) {
        // the fuzz fleet's frame (64 x 64 at 0.2 m), so the rest gets past the frame check
        return MapFrame { width: 64, height: 64, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
    }
    MapFrame { width: r.u32(200), height: r.u32(200), resolution_m: r.f64(), origin_x_m: r.f64(), origin_y_m: r.f64() }
}

fn states(r: &mut FuzzRng, n: usize) -> Vec<u8> {
    (0..n.div_ceil(4)).map(|_| if r.chance(10) { r.next_u64() as u8 } else { 0b0101_0101 }).collect()
}

/// One message of a random kind, with edge-case fields.
pub fn message(r: &mut FuzzRng) -> Message {
    match r.below(13) {
        0 => Message::Hello(Hello {
            name: text(r),
            frame: frame(r),
            at: cell(r),
            map_seq: if r.below(8) == 0 { u64::MAX - r.below(2) } else { r.below(1 << 20) },
        }),
        1 => Message::Welcome(Welcome { coordinator: r.u64(4) }),
        2 => Message::Refused(Refused { reason: text(r) }),
        3 => {
            let n = if r.chance(80) { 4096 } else { r.len(5000, 4096) };
            Message::MapTile(MapTile { seq: r.u64(64), tx: r.u32(3), ty: r.u32(3), packed: states(r, n).into() })
        }
        4 if r.chance(50) => Message::ResyncRequest,
        4 => Message::ResyncSince(r.u64(64)),
        5 => Message::Pose(Pose {
            seq: r.u64(64),
            at: cell(r),
            yaw_rad: r.f64(),
            path_m: r.f64(),
            mode: r.pick(&[RobotMode::Idle, RobotMode::Following, RobotMode::Solo, RobotMode::Finished]),
            map_seq: r.u64(64),
        }),
        6 => {
            let n = r.len(3, validate::MAX_ALTERNATIVES);
            let alternatives: Vec<Alternative> =
                (0..n).map(|_| Alternative { target: cell(r), cost: r.f64() }).collect();
            Message::Goal(Goal {
                plan_id: r.u64(8),
                target: if r.chance(20) { None } else { Some(cell(r)) },
                room: if r.chance(50) { None } else { Some(r.u32(8)) },
                alternatives,
                route: (0..r.len(40, 64)).map(|_| cell(r)).collect(),
                expiry_ms: r.u32(100_000),
                plan: if r.chance(50) {
                    None
                } else {
                    Some(GoalPlan { viewpoint: cell(r), targets: (0..r.len(40, 64)).map(|_| cell(r)).collect() })
                },
            })
        }
        7 => {
            let status = match r.below(7) {
                0 => GoalStatus::Reached,
                1 => GoalStatus::Cleared,
                2 => GoalStatus::Unreachable,
                3 => GoalStatus::Seen,
                4 => GoalStatus::Blocked,
                5 => GoalStatus::Unknown,
                _ => GoalStatus::Progress { remaining_m: r.f64() },
            };
            Message::Feedback(Feedback {
                plan_id: r.u64(8),
                status,
                at: cell(r),
                still_frontier: r.chance(50),
                map_seq: r.u64(64),
            })
        }
        8 => Message::CancelGoal(r.u64(8)),
        9 => Message::Status(CoordinatorStatus {
            coordinator: r.u64(4),
            cycles: r.u64(100),
            cycle_ms: r.f64(),
            stages: (0..r.len(3, 8)).map(|_| StageTime { stage: text(r), ms: r.f64() }).collect(),
            robots: (0..r.len(3, 8))
                .map(|_| RobotStatus { robot: r.u32(4), at: cell(r), path_m: r.f64(), goal: Some(cell(r)) })
                .collect(),
            known_cells: r.u64(4096),
            free_cells: r.u64(4096),
            frontiers: r.u32(10),
            open_rooms: r.u32(10),
            finished: r.chance(5),
        }),
        10 => Message::Bye,
        11 => Message::Scan(Scan {
            seq: r.u64(64),
            x_m: r.f64(),
            y_m: r.f64(),
            yaw_rad: r.f64(),
            angle_min_rad: r.f64(),
            angle_increment_rad: r.f64(),
            range_max_m: r.f64(),
            ranges_m: (0..r.len(90, 360)).map(|_| r.f64() as f32).collect(),
        }),
        _ => Message::Stopping(Stopping { coordinator: r.u64(4) }),
    }
}

/// An envelope for a robot in `0..robots` (sometimes any id, sometimes another version).
pub fn envelope(r: &mut FuzzRng, robots: u32) -> Envelope {
    let mut e =
        Envelope::new(if r.chance(5) { r.next_u64() as u32 } else { r.below(u64::from(robots)) as u32 }, message(r));
    if r.chance(3) {
        e.version = r.next_u64() as u16;
    }
    e
}

/// Bytes for the decoder: a valid encoding (often), or one mutated at the byte level.
pub fn bytes(r: &mut FuzzRng, robots: u32) -> Vec<u8> {
    let e = envelope(r, robots);
    mutate(r, &e, robots)
}

/// `e` encoded, then (60 % of the time) mutated at the byte level.
pub fn mutate(r: &mut FuzzRng, e: &Envelope, robots: u32) -> Vec<u8> {
    let mut b = encode(e).unwrap_or_else(|_| MAGIC.to_vec());
    if r.chance(40) {
        return b;
    }
    for _ in 0..=r.below(4) {
        let n = b.len() as u64;
        match r.below(6) {
            0 if n > 0 => {
                let i = r.below(n) as usize;
                b[i] ^= 1 << r.below(8);
            }
            1 => b.truncate(r.below(n + 1) as usize),
            2 => {
                let i = r.below(n + 1) as usize;
                b.insert(i, r.next_u64() as u8);
            }
            3 if n > 0 => {
                // a huge varint where a length or number was
                let i = r.below(n) as usize;
                let tail = b.split_off(i);
                b.extend_from_slice(&[0xff, 0xff, 0xff, 0xff, 0x0f]);
                b.extend_from_slice(&tail[tail.len().min(1)..]);
            }
            4 => {
                let other = encode(&envelope(r, robots)).unwrap_or_default();
                let cut = r.below(other.len() as u64 + 1) as usize;
                b.extend_from_slice(&other[cut..]);
            }
            _ => b = (0..r.below(64)).map(|_| r.next_u64() as u8).collect(),
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::decode;

    #[test]
    fn the_generator_is_seeded() {
        let a: Vec<Vec<u8>> = (0..50).scan(FuzzRng::new(3), |r, _| Some(bytes(r, 4))).collect();
        let b: Vec<Vec<u8>> = (0..50).scan(FuzzRng::new(3), |r, _| Some(bytes(r, 4))).collect();
        assert_eq!(a, b);
    }

    #[test]
    fn decoded_messages_keep_every_bound_and_round_trip() {
        let mut r = FuzzRng::new(11);
        let (mut accepted, mut refused) = (0, 0);
        for _ in 0..20_000 {
            match decode(&bytes(&mut r, 4)) {
                Ok(e) => {
                    accepted += 1;
                    assert!(validate::check(&e.message).is_ok());
                    // bytes, not values: NaN ranges are valid and NaN != NaN
                    let again = encode(&e).unwrap();
                    assert_eq!(encode(&decode(&again).unwrap()).unwrap(), again);
                }
                Err(_) => refused += 1,
            }
        }
        assert!(accepted > 2_000 && refused > 2_000, "{accepted} accepted, {refused} refused");
    }
}
