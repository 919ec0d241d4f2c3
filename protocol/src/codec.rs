//! The one codec entry point: postcard, a fixed header (version, robot) then
//! the message. Decoding never panics: bad bytes give a [`DecodeError`], and
//! the [`Counters`] of the receiving side count them.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::msg::{Envelope, Message, RobotId};
use crate::PROTOCOL_VERSION;

/// Largest message accepted (bytes): a resync sends tiles one by one, so
/// nothing legitimate comes near it.
pub const MAX_MESSAGE_BYTES: usize = 4 << 20;

/// Why bytes were not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Longer than [`MAX_MESSAGE_BYTES`].
    #[error("message of {0} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")]
    Oversize(usize),
    /// The header says another protocol version.
    #[error("robot {robot} speaks protocol version {got}, this build speaks {PROTOCOL_VERSION}")]
    Version {
        /// The sender's version.
        got: u16,
        /// The robot in the header.
        robot: RobotId,
    },
    /// Not a valid message.
    #[error("malformed message: {0}")]
    Malformed(String),
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The message would be over [`MAX_MESSAGE_BYTES`].
    #[error("message of {0} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")]
    Oversize(usize),
    /// The buffer given to [`encode_into`] is too small or serde failed.
    #[error("cannot encode: {0}")]
    Failed(String),
}

fn header(e: &Envelope) -> (u16, RobotId) {
    (e.version, e.robot)
}

/// Encoded size of `e` in bytes.
pub fn encoded_len(e: &Envelope) -> Result<usize, EncodeError> {
    let n = size(&header(e)) + size(&e.message);
    if n > MAX_MESSAGE_BYTES {
        return Err(EncodeError::Oversize(n));
    }
    Ok(n)
}

/// Encode `e` to a new buffer.
pub fn encode(e: &Envelope) -> Result<Vec<u8>, EncodeError> {
    let mut buf = vec![0u8; encoded_len(e)?];
    encode_into(e, &mut buf)?;
    Ok(buf)
}

/// Encode `e` into `buf` (exactly [`encoded_len`] bytes long, e.g. a loaned
/// shared-memory sample), returning the bytes written.
pub fn encode_into(e: &Envelope, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let fail = |err: postcard::Error| EncodeError::Failed(err.to_string());
    let head = postcard::to_slice(&header(e), buf).map_err(fail)?.len();
    let body = postcard::to_slice(&e.message, &mut buf[head..]).map_err(fail)?.len();
    Ok(head + body)
}

/// Decode one message; trailing bytes are malformed.
pub fn decode(bytes: &[u8]) -> Result<Envelope, DecodeError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(DecodeError::Oversize(bytes.len()));
    }
    let bad = |err: postcard::Error| DecodeError::Malformed(err.to_string());
    let ((version, robot), rest): ((u16, RobotId), &[u8]) = postcard::take_from_bytes(bytes).map_err(bad)?;
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::Version { got: version, robot });
    }
    let (message, rest): (Message, &[u8]) = postcard::take_from_bytes(rest).map_err(bad)?;
    if !rest.is_empty() {
        return Err(DecodeError::Malformed(format!("{} trailing bytes", rest.len())));
    }
    Ok(Envelope { version, robot, message })
}

/// Counts of what a receiver got: good messages and each kind of bad bytes.
#[derive(Debug, Default)]
pub struct Counters {
    received: AtomicU64,
    malformed: AtomicU64,
    oversize: AtomicU64,
    wrong_version: AtomicU64,
    /// (robot, version) of messages from another protocol version, not yet taken.
    mismatches: std::sync::Mutex<Vec<(RobotId, u16)>>,
}

/// A copy of [`Counters`] at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CounterSnapshot {
    /// Messages decoded.
    pub received: u64,
    /// Dropped: not a valid message.
    pub malformed: u64,
    /// Dropped: over the size limit.
    pub oversize: u64,
    /// Dropped: another protocol version.
    pub wrong_version: u64,
}

impl Counters {
    /// Decode `bytes`, counting the outcome; a bad message is logged and dropped.
    pub fn decode(&self, bytes: &[u8]) -> Result<Envelope, DecodeError> {
        let r = decode(bytes);
        let counter = match &r {
            Ok(_) => &self.received,
            Err(DecodeError::Malformed(_)) => &self.malformed,
            Err(DecodeError::Oversize(_)) => &self.oversize,
            Err(DecodeError::Version { .. }) => &self.wrong_version,
        };
        counter.fetch_add(1, Ordering::Relaxed);
        if let Err(e) = &r {
            tracing::warn!("dropped a message: {e}");
            if let (DecodeError::Version { got, robot }, Ok(mut m)) = (e, self.mismatches.lock()) {
                if m.len() < 1024 {
                    m.push((*robot, *got));
                }
            }
        }
        r
    }
    /// Take the (robot, version) pairs of messages dropped for another
    /// protocol version since the last call, so the receiver can refuse the
    /// sender with the reason.
    pub fn take_mismatches(&self) -> Vec<(RobotId, u16)> {
        self.mismatches.lock().map(|mut m| std::mem::take(&mut *m)).unwrap_or_default()
    }
    /// The counts now.
    pub fn snapshot(&self) -> CounterSnapshot {
        CounterSnapshot {
            received: self.received.load(Ordering::Relaxed),
            malformed: self.malformed.load(Ordering::Relaxed),
            oversize: self.oversize.load(Ordering::Relaxed),
            wrong_version: self.wrong_version.load(Ordering::Relaxed),
        }
    }
}

/// Serialized size through postcard's size flavour (huge when serde fails,
/// so the limit check refuses it).
fn size<T: serde::Serialize>(v: &T) -> usize {
    postcard::serialize_with_flavor(v, postcard::ser_flavors::Size::default()).unwrap_or(usize::MAX / 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;

    fn tile() -> Envelope {
        let states: Vec<WireState> = (0..4096).map(|i| [WireState::Free, WireState::Occupied][i % 7 / 6]).collect();
        Envelope::new(7, Message::MapTile(MapTile { seq: 3, tx: 1, ty: 2, packed: pack_cells(&states) }))
    }

    #[test]
    fn round_trip_every_kind() {
        let at = WireCell { row: 3, col: 4 };
        let frame = MapFrame { width: 100, height: 70, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
        let messages = vec![
            Message::Hello(Hello { name: "r7".into(), frame, at }),
            Message::Welcome(Welcome { coordinator: 9 }),
            Message::Refused(Refused { reason: "no".into() }),
            Message::ResyncRequest,
            Message::CancelGoal(4),
            Message::Pose(Pose { seq: 1, at, yaw_rad: 0.5, path_m: 2.0, mode: RobotMode::Following, map_seq: 4 }),
            Message::Goal(Goal {
                plan_id: 2,
                target: Some(at),
                room: Some(1),
                alternatives: vec![Alternative { target: at, cost: 1.5 }],
                route: vec![at],
                expiry_ms: 10_000,
            }),
            Message::Feedback(Feedback {
                plan_id: 2,
                status: GoalStatus::Progress { remaining_m: 1.0 },
                at,
                still_frontier: true,
                map_seq: 4,
            }),
            Message::Status(CoordinatorStatus {
                coordinator: 9,
                cycles: 1,
                cycle_ms: 2.0,
                stages: vec![StageTime { stage: "frontiers".into(), ms: 1.0 }],
                robots: vec![RobotStatus { robot: 7, at, path_m: 1.0, goal: None }],
                known_cells: 10,
                free_cells: 8,
                frontiers: 2,
                open_rooms: 1,
                finished: false,
            }),
            Message::Bye,
            Message::Scan(Scan {
                seq: 1,
                x_m: 1.0,
                y_m: 2.0,
                yaw_rad: 0.1,
                angle_min_rad: -3.1,
                angle_increment_rad: 0.01,
                range_max_m: 12.0,
                ranges_m: vec![1.5, f32::INFINITY],
            }),
        ];
        for m in messages.into_iter().chain([tile().message]) {
            let e = Envelope::new(7, m);
            let bytes = encode(&e).unwrap();
            assert_eq!(bytes.len(), encoded_len(&e).unwrap());
            assert_eq!(decode(&bytes).unwrap(), e);
        }
    }

    #[test]
    fn packed_cells_round_trip_and_reject_bad_lengths() {
        let states = [WireState::Free, WireState::Unknown, WireState::Occupied, WireState::Free, WireState::Occupied];
        let packed = pack_cells(&states);
        assert_eq!(packed.len(), 2);
        assert_eq!(unpack_cells(&packed, 5).unwrap(), states);
        assert!(unpack_cells(&packed, 9).is_none());
        assert!(unpack_cells(&[0xff], 4).is_none(), "code 3 is not a state");
    }

    #[test]
    fn bad_bytes_are_counted_never_panic() {
        let c = Counters::default();
        let good = encode(&tile()).unwrap();
        assert!(c.decode(&good).is_ok());
        assert!(matches!(c.decode(&good[..good.len() / 2]), Err(DecodeError::Malformed(_))));
        let mut trailing = good.clone();
        trailing.push(0);
        assert!(matches!(c.decode(&trailing), Err(DecodeError::Malformed(_))));
        assert!(matches!(c.decode(&vec![0u8; MAX_MESSAGE_BYTES + 1]), Err(DecodeError::Oversize(_))));
        let mut other = Envelope::new(5, Message::Bye);
        other.version = PROTOCOL_VERSION + 1;
        let err = c.decode(&encode(&other).unwrap()).unwrap_err();
        assert_eq!(err, DecodeError::Version { got: PROTOCOL_VERSION + 1, robot: 5 });
        assert!(err.to_string().contains("protocol version"));
        let s = c.snapshot();
        assert_eq!((s.received, s.malformed, s.oversize, s.wrong_version), (1, 2, 1, 1));
    }

    proptest::proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..512)) {
            let _ = decode(&bytes);
        }
    }
}
