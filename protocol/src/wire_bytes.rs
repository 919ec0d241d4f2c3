//! [`WireBytes`]: the bytes of a large message field (a map tile's cells),
//! either owned or a range of the receive buffer they arrived in (an
//! iceoryx2 shared-memory sample, a Zenoh payload), held until the message
//! is dropped, so a receiver decodes a large tile without copying it.

use std::fmt;
use std::ops::Deref;

/// A receive buffer that a decoded message may keep borrowing from: it
/// gives the same bytes on every call while it lives.
pub trait HeldBuffer: Send {
    /// The whole buffer (header and message).
    fn bytes(&self) -> &[u8];
}

/// Bytes of a message field: owned, or `len` bytes at `start` of a held
/// receive buffer. Compares and encodes by content alone; a clone
/// of a borrowed range is an owned copy (the receive buffer stays single).
pub struct WireBytes(Repr);

enum Repr {
    Owned(Vec<u8>),
    Held { buffer: Box<dyn HeldBuffer>, start: usize, len: usize },
}

impl WireBytes {
    /// `len` bytes at `start` of `buffer`; `None` when the range is outside it.
    pub fn held(buffer: Box<dyn HeldBuffer>, start: usize, len: usize) -> Option<Self> {
        let end = start.checked_add(len)?;
        (end <= buffer.bytes().len()).then_some(Self(Repr::Held { buffer, start, len }))
    }
    /// Whether these bytes borrow from a receive buffer (no copy was made).
    pub fn is_held(&self) -> bool {
        matches!(self.0, Repr::Held { .. })
    }
    /// The bytes as an owned vector (a copy where they are held).
    pub fn into_vec(self) -> Vec<u8> {
        match self.0 {
            Repr::Owned(v) => v,
            Repr::Held { .. } => crate::copy::to_vec(&self),
        }
    }
}

impl Deref for WireBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match &self.0 {
            Repr::Owned(v) => v,
            // `held` checked the range against the same bytes
            Repr::Held { buffer, start, len } => buffer.bytes().get(*start..start + len).unwrap_or_default(),
        }
    }
}

impl From<Vec<u8>> for WireBytes {
    fn from(v: Vec<u8>) -> Self {
        Self(Repr::Owned(v))
    }
}

impl Default for WireBytes {
    fn default() -> Self {
        Vec::new().into()
    }
}

impl Clone for WireBytes {
    fn clone(&self) -> Self {
        crate::copy::to_vec(self).into()
    }
}

impl PartialEq for WireBytes {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl Eq for WireBytes {}

impl PartialEq<Vec<u8>> for WireBytes {
    fn eq(&self, other: &Vec<u8>) -> bool {
        **self == **other
    }
}

impl fmt::Debug for WireBytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let how = if self.is_held() { "held" } else { "owned" };
        write!(f, "WireBytes({} bytes, {how})", self.len())
    }
}

impl serde::Serialize for WireBytes {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self)
    }
}

impl<'de> serde::Deserialize<'de> for WireBytes {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_byte_buf(BytesVisitor)
    }
}

/// Takes a byte string (postcard's), copied with [`crate::copy`], or a
/// sequence of bytes (self-describing formats).
struct BytesVisitor;

impl<'de> serde::de::Visitor<'de> for BytesVisitor {
    type Value = WireBytes;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a byte string")
    }
    fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<WireBytes, E> {
        Ok(crate::copy::to_vec(v).into())
    }
    fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<WireBytes, E> {
        Ok(v.into())
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<WireBytes, A::Error> {
        let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
        while let Some(b) = seq.next_element()? {
            v.push(b);
        }
        Ok(v.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Buf(Vec<u8>);
    impl HeldBuffer for Buf {
        fn bytes(&self) -> &[u8] {
            &self.0
        }
    }

    #[test]
    fn held_ranges_read_their_bytes_and_compare_by_content() {
        let held = WireBytes::held(Box::new(Buf((0..10).collect())), 2, 5).unwrap();
        assert!(held.is_held());
        assert_eq!(&*held, &[2, 3, 4, 5, 6]);
        assert_eq!(held, WireBytes::from(vec![2, 3, 4, 5, 6]));
        let copy = held.clone();
        assert!(!copy.is_held());
        assert_eq!(copy, held);
        assert_eq!(held.into_vec(), vec![2, 3, 4, 5, 6]);
    }

    #[test]
    fn a_range_outside_the_buffer_is_refused() {
        assert!(WireBytes::held(Box::new(Buf(vec![0; 4])), 2, 3).is_none());
        assert!(WireBytes::held(Box::new(Buf(vec![0; 4])), usize::MAX, 2).is_none());
        assert!(WireBytes::held(Box::new(Buf(vec![0; 4])), 4, 0).is_some());
    }

    #[test]
    fn encodes_as_the_byte_string_of_a_vector() {
        #[derive(serde::Serialize)]
        struct Old(#[serde(with = "serde_bytes")] Vec<u8>);
        let new = postcard::to_allocvec(&WireBytes::from(vec![1, 2, 3])).unwrap();
        assert_eq!(new, postcard::to_allocvec(&Old(vec![1, 2, 3])).unwrap());
        assert_eq!(postcard::from_bytes::<WireBytes>(&new).unwrap(), vec![1, 2, 3]);
    }
}
