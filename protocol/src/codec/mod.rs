//! The one codec entry point: postcard, a fixed header (magic, version,
//! robot) then the message. Decoding never panics: bad bytes give a
//! [`DecodeError`], every decoded message is checked against the bounds of
//! [`crate::validate`], and the [`Counters`] of the receiving side count each
//! drop by cause and log it at most once a second per cause.

use std::mem::MaybeUninit;
use std::sync::OnceLock;

use crate::msg::{Envelope, MapTile, Message, RobotId};
use crate::validate::{self, Invalid};
use crate::wire_bytes::{HeldBuffer, WireBytes};
use crate::PROTOCOL_VERSION;

mod budget;
mod receive;
mod tile;
pub use budget::{Budgets, SenderBudget, MAX_SENDERS};
pub use receive::{CounterSnapshot, Counters, DropCause, LogLimit, Origin};
pub use tile::{fill_tile, tile_prefix, TileHead, TileWriter};

/// Largest message accepted (bytes): a resync sends tiles one by one, so
/// nothing legitimate comes near it.
pub const MAX_MESSAGE_BYTES: usize = 4 << 20;

/// First bytes of every p2x message, in every protocol version: bytes that
/// do not start with them are malformed, never "another version".
pub const MAGIC: [u8; 4] = *b"P2X\x00";

/// Why bytes were not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Longer than [`MAX_MESSAGE_BYTES`].
    #[error("message of {0} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")]
    Oversize(usize),
    /// The header (magic included) decodes and says another protocol version.
    #[error("robot {robot} speaks protocol version {got}, this build speaks {PROTOCOL_VERSION}")]
    Version {
        /// The sender's version.
        got: u16,
        /// The robot in the header.
        robot: RobotId,
    },
    /// Not a p2x message.
    #[error("malformed message: {0}")]
    Malformed(String),
    /// A well-formed message outside the bounds of [`crate::validate`].
    #[error("invalid message: {0}")]
    Invalid(Invalid),
    /// The header names another robot than the key it came on.
    #[error("a message for robot {header} came on robot {key}'s key")]
    Spoofed {
        /// Robot id in the header.
        header: RobotId,
        /// Robot id of the key.
        key: RobotId,
    },
    /// The sender is over its [`SenderBudget`] (not decoded).
    #[error("robot {robot} is over its budget of {messages_per_s} messages and {bytes_per_s} bytes a second")]
    OverBudget {
        /// The sender (from its key).
        robot: RobotId,
        /// Its budget's message rate.
        messages_per_s: u64,
        /// Its budget's byte rate.
        bytes_per_s: u64,
    },
    /// A message kind the key does not carry.
    #[error("a {kind} message came on a key for {key_kind} messages")]
    WrongKey {
        /// The message's kind.
        kind: &'static str,
        /// The key's kind.
        key_kind: String,
    },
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

fn header(e: &Envelope) -> ([u8; 4], u16, RobotId) {
    (MAGIC, e.version, e.robot)
}

/// Encoded size of `e` in bytes.
pub fn encoded_len(e: &Envelope) -> Result<usize, EncodeError> {
    let n = size(&header(e)) + size(&e.message);
    if n > MAX_MESSAGE_BYTES {
        return Err(EncodeError::Oversize(n));
    }
    Ok(n)
}

/// Encode `e` to a new buffer of exactly [`encoded_len`] bytes (each field
/// copied once, nothing zeroed first); a transport takes it as it is.
pub fn encode(e: &Envelope) -> Result<Vec<u8>, EncodeError> {
    encode_with(e, Vec::with_capacity)
}

/// [`encode`] into the buffer `buffer` gives for the encoded size (emptied
/// first, grown when short): a buffer kept from an earlier message is
/// written again in place.
pub fn encode_with(e: &Envelope, buffer: impl FnOnce(usize) -> Vec<u8>) -> Result<Vec<u8>, EncodeError> {
    let len = encoded_len(e)?;
    let mut buf = buffer(len);
    buf.clear();
    buf.reserve_exact(len);
    let buf = postcard::serialize_with_flavor(&header(e), ExactVec(buf)).map_err(encode_failed)?;
    postcard::serialize_with_flavor(&e.message, ExactVec(buf)).map_err(encode_failed)
}

/// Encode `e` into uninitialised memory (a freshly loaned shared-memory
/// sample, not zeroed first), returning the bytes written: every byte of
/// `buf[..written]` is then initialised.
pub fn encode_into_uninit(e: &Envelope, buf: &mut [MaybeUninit<u8>]) -> Result<usize, EncodeError> {
    let head = postcard::serialize_with_flavor(&header(e), UninitSlice { buf, at: 0 }).map_err(encode_failed)?;
    let body = postcard::serialize_with_flavor(&e.message, UninitSlice { buf: &mut buf[head..], at: 0 })
        .map_err(encode_failed)?;
    Ok(head + body)
}

/// postcard's output into uninitialised memory; its output is the count
/// of bytes written from the start.
struct UninitSlice<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    at: usize,
}

impl postcard::ser_flavors::Flavor for UninitSlice<'_> {
    type Output = usize;
    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        self.try_extend(&[byte])
    }
    fn try_extend(&mut self, bytes: &[u8]) -> postcard::Result<()> {
        let end = self.at + bytes.len();
        let slot = self.buf.get_mut(self.at..end).ok_or(postcard::Error::SerializeBufferFull)?;
        crate::copy::write_uninit(slot, bytes);
        self.at = end;
        Ok(())
    }
    fn finalize(self) -> postcard::Result<usize> {
        Ok(self.at)
    }
}

/// postcard's output into a vector reserved at the encoded size.
struct ExactVec(Vec<u8>);

impl postcard::ser_flavors::Flavor for ExactVec {
    type Output = Vec<u8>;
    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        self.0.push(byte);
        Ok(())
    }
    fn try_extend(&mut self, bytes: &[u8]) -> postcard::Result<()> {
        crate::copy::extend(&mut self.0, bytes);
        Ok(())
    }
    fn finalize(self) -> postcard::Result<Vec<u8>> {
        Ok(self.0)
    }
}

/// Encode `e` into `buf` (exactly [`encoded_len`] bytes long, e.g. a loaned
/// shared-memory sample), returning the bytes written.
pub fn encode_into(e: &Envelope, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let head = postcard::to_slice(&header(e), buf).map_err(encode_failed)?.len();
    let body = postcard::to_slice(&e.message, &mut buf[head..]).map_err(encode_failed)?.len();
    Ok(head + body)
}

/// Decode one message and check its bounds; trailing bytes are malformed.
pub fn decode(bytes: &[u8]) -> Result<Envelope, DecodeError> {
    let (version, robot, rest) = decode_header(bytes)?;
    decode_body(version, robot, rest)
}

/// Map tiles of at least this many packed bytes borrow the receive buffer
/// in [`decode_held`]; smaller messages are copied out (the buffer is then
/// released at once, as a copy of a few KiB costs less than holding it).
pub const HOLD_MIN_BYTES: usize = 64 << 10;

/// Decode the message in `buffer` as [`decode`] does, but a map tile of at
/// least [`HOLD_MIN_BYTES`] keeps its cells in the buffer (no copy): the
/// buffer lives as long as the tile. Same checks, same errors.
pub fn decode_held(buffer: Box<dyn HeldBuffer>) -> Result<Envelope, DecodeError> {
    let bytes = buffer.bytes();
    let (version, robot, rest) = decode_header(bytes)?;
    let Ok(((tag, seq, tx, ty, packed), after)) = postcard::take_from_bytes::<(u32, u64, u32, u32, &[u8])>(rest) else {
        return decode_body(version, robot, rest);
    };
    if tag != map_tile_tag() || packed.len() < HOLD_MIN_BYTES || !after.is_empty() {
        return decode_body(version, robot, rest);
    }
    let (start, len) = (bytes.len() - packed.len(), packed.len());
    let packed = WireBytes::held(buffer, start, len).ok_or_else(|| DecodeError::Malformed("tile range".into()))?;
    finish(version, robot, Message::MapTile(MapTile { seq, tx, ty, packed }), &[])
}

/// postcard's variant tag of [`Message::MapTile`] (its index, as a varint).
fn map_tile_tag() -> u32 {
    static TAG: OnceLock<u32> = OnceLock::new();
    *TAG.get_or_init(|| {
        let tile = Message::MapTile(MapTile { seq: 0, tx: 0, ty: 0, packed: Vec::new().into() });
        let bytes = postcard::to_allocvec(&tile).unwrap_or_default();
        postcard::from_bytes::<(u32, u64, u32, u32, &[u8])>(&bytes).map_or(u32::MAX, |fields| fields.0)
    })
}

fn encode_failed(err: postcard::Error) -> EncodeError {
    EncodeError::Failed(err.to_string())
}

fn malformed(err: postcard::Error) -> DecodeError {
    DecodeError::Malformed(err.to_string())
}

/// Size, magic and version; the bytes after the header.
fn decode_header(bytes: &[u8]) -> Result<(u16, RobotId, &[u8]), DecodeError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(DecodeError::Oversize(bytes.len()));
    }
    if !bytes.starts_with(&MAGIC) {
        return Err(DecodeError::Malformed("not a p2x message (no magic)".into()));
    }
    let ((_, version, robot), rest): (([u8; 4], u16, RobotId), &[u8]) =
        postcard::take_from_bytes(bytes).map_err(malformed)?;
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::Version { got: version, robot });
    }
    Ok((version, robot, rest))
}

/// The message after the header, copied out of `rest`.
fn decode_body(version: u16, robot: RobotId, rest: &[u8]) -> Result<Envelope, DecodeError> {
    let (message, rest): (Message, &[u8]) = postcard::take_from_bytes(rest).map_err(malformed)?;
    finish(version, robot, message, rest)
}

/// No trailing bytes, the bounds kept: the envelope.
fn finish(version: u16, robot: RobotId, message: Message, rest: &[u8]) -> Result<Envelope, DecodeError> {
    if !rest.is_empty() {
        return Err(DecodeError::Malformed(format!("{} trailing bytes", rest.len())));
    }
    validate::check(&message).map_err(DecodeError::Invalid)?;
    Ok(Envelope { version, robot, message })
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
        Envelope::new(7, Message::MapTile(MapTile { seq: 3, tx: 1, ty: 2, packed: pack_cells(&states).into() }))
    }

    #[test]
    fn round_trip_every_kind() {
        let at = WireCell { row: 3, col: 4 };
        let frame = MapFrame { width: 100, height: 70, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
        let messages = vec![
            Message::Hello(Hello { name: "r7".into(), frame, at, map_seq: 0 }),
            Message::Welcome(Welcome { coordinator: 9 }),
            Message::Refused(Refused { reason: "no".into() }),
            Message::ResyncRequest,
            Message::ResyncSince(40),
            Message::CancelGoal(4),
            Message::Pose(Pose { seq: 1, at, yaw_rad: 0.5, path_m: 2.0, mode: RobotMode::Following, map_seq: 4 }),
            Message::Goal(Goal {
                plan_id: 2,
                target: Some(at),
                room: Some(1),
                alternatives: vec![Alternative { target: at, cost: 1.5 }],
                route: vec![at],
                expiry_ms: 10_000,
                plan: Some(GoalPlan { viewpoint: at, targets: vec![at, WireCell { row: 5, col: 6 }] }),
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
            Message::Stopping(Stopping { coordinator: 9 }),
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
            assert_eq!(bytes.capacity(), bytes.len(), "reserved at the encoded size");
            let mut into = vec![0u8; bytes.len()];
            assert_eq!(encode_into(&e, &mut into).unwrap(), bytes.len());
            assert_eq!(into, bytes);
            let mut uninit = vec![MaybeUninit::new(0xee); bytes.len() + 1];
            assert_eq!(encode_into_uninit(&e, &mut uninit).unwrap(), bytes.len());
            assert_eq!(read_initialised(&uninit), [bytes.clone(), vec![0xee]].concat(), "written, the rest untouched");
            assert!(encode_into_uninit(&e, &mut uninit[..bytes.len() - 1]).is_err(), "a short buffer");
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
        assert_eq!(s.dropped(), 4);
    }

    #[test]
    fn garbage_is_malformed_never_another_version() {
        let c = Counters::default();
        // two varints that once read as "robot 3 speaks version 9"
        assert!(matches!(c.decode(&[9, 3, 0]), Err(DecodeError::Malformed(_))));
        assert!(c.take_mismatches().is_empty(), "garbage must not trigger a refusal");
        let mut newer = Envelope::new(3, Message::Bye);
        newer.version = PROTOCOL_VERSION + 1;
        let bytes = encode(&newer).unwrap();
        assert!(bytes.starts_with(&MAGIC));
        // another version's header on robot 4's key is a spoof, not robot 3's version
        let on_4 = Origin { robot: Some(4), kind: None };
        assert!(matches!(c.accept(&bytes, on_4), Err(DecodeError::Spoofed { header: 3, key: 4 })));
        assert!(c.take_mismatches().is_empty());
        assert!(matches!(c.decode(&bytes), Err(DecodeError::Version { got: _, robot: 3 })));
        assert_eq!(c.take_mismatches(), vec![(3, PROTOCOL_VERSION + 1)]);
    }

    #[test]
    fn header_and_key_must_agree() {
        let c = Counters::default();
        let bye = encode(&Envelope::new(1, Message::Bye)).unwrap();
        assert!(c.accept(&bye, Origin { robot: Some(1), kind: Some("bye") }).is_ok());
        let as_2 = c.accept(&bye, Origin { robot: Some(2), kind: Some("bye") });
        assert_eq!(as_2, Err(DecodeError::Spoofed { header: 1, key: 2 }));
        let on_map = c.accept(&bye, Origin { robot: Some(1), kind: Some("map") });
        assert!(matches!(on_map, Err(DecodeError::WrongKey { kind: "bye", .. })));
        let s = c.snapshot();
        assert_eq!((s.received, s.spoofed, s.wrong_key, s.dropped()), (1, 1, 1, 2));
    }

    #[test]
    fn out_of_bounds_messages_are_invalid() {
        let c = Counters::default();
        let frame = MapFrame { width: 0, height: 10, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
        let hello = Envelope::new(
            1,
            Message::Hello(Hello { name: "r".into(), frame, at: WireCell { row: 0, col: 0 }, map_seq: 0 }),
        );
        assert!(matches!(c.decode(&encode(&hello).unwrap()), Err(DecodeError::Invalid(_))));
        assert_eq!(c.snapshot().invalid, 1);
    }

    /// The bytes of a buffer the test initialised before encoding over it.
    #[allow(unsafe_code)]
    fn read_initialised(buf: &[MaybeUninit<u8>]) -> Vec<u8> {
        // SAFETY: every element was initialised when the buffer was made
        buf.iter().map(|u| unsafe { u.assume_init() }).collect()
    }

    struct Held(Vec<u8>);
    impl HeldBuffer for Held {
        fn bytes(&self) -> &[u8] {
            &self.0
        }
    }

    fn decode_copy_held(bytes: &[u8]) -> Result<Envelope, DecodeError> {
        decode_held(Box::new(Held(bytes.to_vec())))
    }

    #[test]
    fn held_decoding_equals_copying_and_borrows_only_large_tiles() {
        let packed = vec![0x55; HOLD_MIN_BYTES].into();
        let big = Envelope::new(4, Message::MapTile(MapTile { seq: 9, tx: 2, ty: 5, packed }));
        for (e, borrows) in [(big, true), (tile(), false), (Envelope::new(2, Message::Bye), false)] {
            let bytes = encode(&e).unwrap();
            let d = decode_copy_held(&bytes).unwrap();
            assert_eq!(d, e);
            assert_eq!(matches!(&d.message, Message::MapTile(t) if t.packed.is_held()), borrows);
            for bad in [bytes[..bytes.len() - 1].to_vec(), [bytes.clone(), vec![0]].concat()] {
                assert!(decode(&bad).is_err());
                assert_eq!(decode_copy_held(&bad), decode(&bad));
            }
        }
        let c = Counters::default();
        let bye = encode(&Envelope::new(1, Message::Bye)).unwrap();
        let as_2 = c.accept_held(Box::new(Held(bye)), Origin { robot: Some(2), kind: None });
        assert_eq!(as_2, Err(DecodeError::Spoofed { header: 1, key: 2 }));
        assert_eq!(c.snapshot().spoofed, 1);
    }

    proptest::proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..512)) {
            let _ = decode(&bytes);
            proptest::prop_assert_eq!(decode_copy_held(&bytes), decode(&bytes));
        }

        #[test]
        fn held_decoding_of_cut_or_padded_large_tiles_equals_copying(
            seq in 0u64..1 << 40,
            extra in 0usize..3,
            cut in 0usize..12,
            pad in proptest::collection::vec(proptest::num::u8::ANY, 0..3),
            head in proptest::collection::vec(proptest::num::u8::ANY, 0..24),
        ) {
            let packed = vec![0xa5; HOLD_MIN_BYTES - 1 + extra].into();
            let e = Envelope::new(6, Message::MapTile(MapTile { seq, tx: 1, ty: 3, packed }));
            let mut bytes = encode(&e).unwrap();
            bytes.truncate(bytes.len() - cut);
            bytes.extend(&pad);
            // a random head after the header: other tags, other lengths
            let mut other = bytes[..6].to_vec();
            other.extend(&head);
            other.extend(&bytes[6..]);
            for b in [bytes, other] {
                proptest::prop_assert_eq!(decode_copy_held(&b), decode(&b));
            }
        }
    }
}
