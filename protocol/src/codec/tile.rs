//! A map tile built where it is sent: the encoded bytes of a
//! [`MapTile`](crate::msg::MapTile) message are its fixed prefix (header,
//! variant, sequence, tile position, cell-byte count) and then its packed
//! cells, so a sender writes the prefix and fills the cells in place (the
//! loaned shared-memory sample over iceoryx2) instead of building a tile
//! and copying it into the message.

use std::mem::MaybeUninit;

use super::{encode_failed, map_tile_tag, EncodeError, MAGIC, MAX_MESSAGE_BYTES};
use crate::msg::RobotId;
use crate::PROTOCOL_VERSION;

/// A map tile's fields other than its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileHead {
    /// The sending robot (the envelope's).
    pub robot: RobotId,
    /// Per-robot sequence number of map messages.
    pub seq: u64,
    /// Tile column.
    pub tx: u32,
    /// Tile row.
    pub ty: u32,
}

/// Longest prefix: the header and five varints.
const PREFIX_MAX: usize = 64;

/// The bytes of the message a tile of `head` with `len` packed bytes
/// encodes to, up to its first cell byte.
pub fn tile_prefix(head: &TileHead, len: usize) -> Result<Vec<u8>, EncodeError> {
    let fields = ((MAGIC, PROTOCOL_VERSION, head.robot), map_tile_tag(), head.seq, head.tx, head.ty, len);
    let mut buf = [0u8; PREFIX_MAX];
    let prefix = postcard::to_slice(&fields, &mut buf).map_err(encode_failed)?;
    if prefix.len() + len > MAX_MESSAGE_BYTES {
        return Err(EncodeError::Oversize(prefix.len() + len));
    }
    Ok(prefix.to_vec())
}

/// Writes a tile's packed cells front to back into memory that may be
/// uninitialised; [`TileWriter::finish`] says whether every byte was written.
pub struct TileWriter<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    at: usize,
    overflowed: bool,
}

impl<'a> TileWriter<'a> {
    /// A writer of exactly `buf.len()` bytes.
    pub fn new(buf: &'a mut [MaybeUninit<u8>]) -> Self {
        Self { buf, at: 0, overflowed: false }
    }
    /// Bytes still to write.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.at
    }
    /// Append `bytes` (what does not fit is dropped and makes `finish` fail).
    pub fn put(&mut self, bytes: &[u8]) {
        let n = bytes.len().min(self.remaining());
        crate::copy::write_uninit(&mut self.buf[self.at..], &bytes[..n]);
        self.at += n;
        self.overflowed |= n < bytes.len();
    }
    /// Append `count` copies of `byte`.
    pub fn put_repeated(&mut self, byte: u8, count: usize) {
        let n = count.min(self.remaining());
        self.buf[self.at..self.at + n].fill(MaybeUninit::new(byte));
        self.at += n;
        self.overflowed |= n < count;
    }
    /// The bytes written, when they are exactly the buffer.
    pub fn finish(self) -> Result<usize, EncodeError> {
        if self.overflowed || self.at != self.buf.len() {
            let wanted = self.buf.len();
            let more = if self.overflowed { " and more" } else { "" };
            return Err(EncodeError::Failed(format!("a tile of {wanted} bytes was given {}{more}", self.at)));
        }
        Ok(self.at)
    }
}

/// The packed cells `fill` writes, in a vector of `len` bytes (for
/// transports that cannot write in place).
pub fn fill_tile(len: usize, fill: &mut dyn FnMut(&mut TileWriter<'_>)) -> Result<Vec<u8>, EncodeError> {
    let mut packed: Vec<u8> = Vec::with_capacity(len);
    let mut writer = TileWriter::new(&mut packed.spare_capacity_mut()[..len]);
    fill(&mut writer);
    let written = writer.finish()?;
    #[allow(unsafe_code)]
    // SAFETY: the writer initialised bytes 0..written front to back, and
    // `finish` checked that written == len, the reserved capacity
    unsafe {
        packed.set_len(written)
    };
    Ok(packed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{decode, encode};
    use crate::msg::{Envelope, MapTile, Message};

    #[test]
    fn a_tile_built_in_place_encodes_as_the_message_does() {
        for len in [0, 1, 127, 128, 4096, 1 << 20] {
            let head = TileHead { robot: 300, seq: 1 << 40, tx: 70_000, ty: 3 };
            let cells: Vec<u8> = (0..len).map(|i| (i * 7 % 251) as u8).collect();
            let tile = MapTile { seq: head.seq, tx: head.tx, ty: head.ty, packed: cells.clone().into() };
            let whole = encode(&Envelope::new(head.robot, Message::MapTile(tile))).unwrap();
            let mut built = tile_prefix(&head, len).unwrap();
            built.extend(fill_tile(len, &mut |w| w.put(&cells)).unwrap());
            assert_eq!(built, whole, "{len} bytes");
            assert!(decode(&built).is_ok());
        }
    }

    #[test]
    fn a_writer_given_too_little_or_too_much_fails() {
        assert!(fill_tile(10, &mut |w| w.put_repeated(1, 9)).is_err(), "short");
        assert!(fill_tile(10, &mut |w| w.put(&[2; 11])).is_err(), "long");
        assert_eq!(
            fill_tile(10, &mut |w| {
                w.put(&[3; 4]);
                w.put_repeated(4, 6)
            })
            .unwrap(),
            [3, 3, 3, 3, 4, 4, 4, 4, 4, 4]
        );
        let head = TileHead { robot: 1, seq: 1, tx: 0, ty: 0 };
        assert!(matches!(tile_prefix(&head, MAX_MESSAGE_BYTES), Err(EncodeError::Oversize(_))));
    }
}
