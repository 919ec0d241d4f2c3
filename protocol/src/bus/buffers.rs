//! Large message buffers kept for reuse by a Zenoh bus: the buffer a tile
//! is encoded into (handed to Zenoh, which drops it once sent) and the one
//! its fragments are joined into on receipt (dropped with the message).
//!
//! A fresh buffer of a megabyte is memory the system has not mapped yet:
//! writing it takes a page fault for every 4 KiB page (on the 2-core
//! development machine, most of the bus's cost at 1 MiB beyond raw Zenoh
//! puts). A buffer given back here is written again without one.

use std::sync::{Arc, Mutex};

/// Buffers shorter than this are not kept (the allocator reuses small
/// blocks by itself); the codec's in-place threshold.
pub const POOLED_MIN_BYTES: usize = crate::codec::HOLD_MIN_BYTES;

/// Idle bytes a pool keeps at most (beyond it a returned buffer is freed).
pub const POOL_IDLE_BYTES: usize = 16 << 20;

/// Idle buffers, taken and given back from any thread.
#[derive(Debug, Default)]
pub struct BufferPool {
    idle: Mutex<Vec<Vec<u8>>>,
}

impl BufferPool {
    /// An empty buffer with room for `len` bytes: an idle one when one is
    /// large enough, else a new one.
    pub fn take(&self, len: usize) -> Vec<u8> {
        let found = self.idle.lock().ok().and_then(|mut idle| {
            let at = idle.iter().position(|b| b.capacity() >= len)?;
            Some(idle.swap_remove(at))
        });
        let mut buf = found.unwrap_or_default();
        buf.clear();
        buf.reserve_exact(len);
        buf
    }

    /// Keep `buf` for a later [`BufferPool::take`] (freed when small or
    /// when the pool holds [`POOL_IDLE_BYTES`] already).
    pub fn give(&self, buf: Vec<u8>) {
        if buf.capacity() < POOLED_MIN_BYTES {
            return;
        }
        if let Ok(mut idle) = self.idle.lock() {
            let held: usize = idle.iter().map(Vec::capacity).sum();
            if held + buf.capacity() <= POOL_IDLE_BYTES {
                idle.push(buf);
            }
        }
    }

    /// Idle buffers now.
    pub fn idle(&self) -> usize {
        self.idle.lock().map_or(0, |idle| idle.len())
    }
}

/// A buffer that goes back to its pool when dropped.
#[derive(Debug)]
pub struct Pooled {
    buf: Vec<u8>,
    pool: Arc<BufferPool>,
}

impl Pooled {
    /// `buf`, to be given back to `pool`.
    pub fn new(buf: Vec<u8>, pool: Arc<BufferPool>) -> Self {
        Self { buf, pool }
    }
}

impl AsRef<[u8]> for Pooled {
    fn as_ref(&self) -> &[u8] {
        &self.buf
    }
}

impl Drop for Pooled {
    fn drop(&mut self) {
        self.pool.give(std::mem::take(&mut self.buf));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_given_back_buffer_is_taken_again_without_growing() {
        let pool = Arc::new(BufferPool::default());
        let mut first = pool.take(1 << 20);
        first.extend_from_slice(&[7u8; 1 << 20]);
        let at = first.as_ptr();
        drop(Pooled::new(first, pool.clone()));
        assert_eq!(pool.idle(), 1);
        let again = pool.take(1 << 19);
        assert_eq!(again.as_ptr(), at, "the same memory");
        assert!(again.is_empty() && again.capacity() >= 1 << 20);
        assert_eq!(pool.idle(), 0);
        // too small for what is asked: a new one, the idle one stays
        pool.give(again);
        let bigger = pool.take(2 << 20);
        assert!(bigger.capacity() >= 2 << 20);
        assert_eq!(pool.idle(), 1);
    }

    #[test]
    fn small_buffers_and_buffers_beyond_the_idle_limit_are_freed() {
        let pool = BufferPool::default();
        pool.give(Vec::with_capacity(POOLED_MIN_BYTES - 1));
        assert_eq!(pool.idle(), 0);
        for _ in 0..(POOL_IDLE_BYTES / (1 << 20)) + 3 {
            pool.give(Vec::with_capacity(1 << 20));
        }
        assert_eq!(pool.idle(), POOL_IDLE_BYTES / (1 << 20));
    }
}
