//! Byte copies of message fields (a map tile's cells) in chunks of
//! [`CHUNK_BYTES`]. glibc's `memcpy` copies a few KiB and more with
//! `rep movsb`, and on this project's AMD EPYC hosts that is 15–25× slower
//! when the destination lies 1–31 bytes after the source modulo 4 KiB
//! (64 KiB: 24–38 µs instead of 1.4 µs, measured in C). A decoded tile's
//! cells start a few bytes into the message and land in a new vector, so
//! which case a copy hits depends on where the allocator put it. Chunks of
//! 2 KiB are copied with vector loops instead, as fast in the good case
//! and without the slow one (`cargo bench -p p2x-protocol --bench codec`).

use std::mem::MaybeUninit;

/// Bytes per `memcpy` call: below glibc's `rep movsb` threshold.
pub const CHUNK_BYTES: usize = 2048;

/// Append `src` to `dst`.
pub fn extend(dst: &mut Vec<u8>, src: &[u8]) {
    dst.reserve(src.len());
    for chunk in src.chunks(CHUNK_BYTES) {
        dst.extend_from_slice(chunk);
    }
}

/// `src` in a new vector of its length.
pub fn to_vec(src: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(src.len());
    extend(&mut v, src);
    v
}

/// Write `src` to the start of `dst`; panics when `dst` is shorter.
pub fn write_uninit(dst: &mut [MaybeUninit<u8>], src: &[u8]) {
    let dst = &mut dst[..src.len()];
    for (d, s) in dst.chunks_mut(CHUNK_BYTES).zip(src.chunks(CHUNK_BYTES)) {
        d.write_copy_of_slice(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_equal_their_source_at_every_length_and_offset() {
        let src: Vec<u8> = (0..3 * CHUNK_BYTES + 17).map(|i| (i * 7 % 251) as u8).collect();
        for len in [0, 1, CHUNK_BYTES - 1, CHUNK_BYTES, CHUNK_BYTES + 1, 2 * CHUNK_BYTES + 5, src.len() - 3] {
            for offset in [0, 1, 3] {
                let part = &src[offset..offset + len];
                assert_eq!(to_vec(part), part);
                let mut v = vec![9u8; 5];
                extend(&mut v, part);
                assert_eq!((&v[..5], &v[5..]), (&[9u8; 5][..], part));
                let mut u = vec![MaybeUninit::new(0xee); len + 2];
                write_uninit(&mut u, part);
                #[allow(unsafe_code)]
                // SAFETY: every element was initialised when `u` was made
                let written: Vec<u8> = u.iter().map(|b| unsafe { b.assume_init() }).collect();
                assert_eq!((&written[..len], &written[len..]), (part, &[0xee, 0xee][..]));
            }
        }
    }
}
