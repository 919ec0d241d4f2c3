//! `shm-raw`, the floor that `p2x bench-transport` measures the iceoryx2
//! bus against: the same bytes moved between two processes the plainest
//! way. One POSIX shared-memory file holds, each way, a pool of slots and a
//! ring of messages naming them; the sender writes the payload in a free
//! slot, the receiver reads it in place and hands the slot back (as the bus
//! holds a received iceoryx2 sample), and a futex wakes a waiting receiver,
//! one system call a message, as an iceoryx2 event does. The sender takes the slot
//! freed last, so a message goes out through memory still in the caches
//! when one is in flight at a time. No codec, no iceoryx2: what the
//! machine's memory and scheduler cost.

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use rustix::fd::OwnedFd;
use rustix::fs::Mode;
use rustix::mm::{MapFlags, ProtFlags};
use rustix::shm::OFlags;
use rustix::thread::futex;

/// Bytes of the header: magic, slot count, slot size, then the two
/// directions' head and tail counters, each on a cache line of its own;
/// the two rings of slot numbers follow it, then the slots.
const HEADER: usize = 320;
const MAGIC: u32 = 0x7032_7872; // "p2xr"
/// Bytes before a slot's payload: its length.
const SLOT_HEAD: usize = 8;

/// One end of a shared-memory ring pair: it sends on one direction and
/// receives on the other.
pub struct ShmRing {
    base: *mut u8,
    len: usize,
    slots: usize,
    slot_bytes: usize,
    /// The direction this end sends on (0: the creator's).
    tx: usize,
    /// The next message to receive (the receiving direction's tail).
    next_rx: u32,
    /// Slots of the sending direction in flight, oldest first.
    in_flight: std::collections::VecDeque<u32>,
    /// Slots of the sending direction free, the one freed last on top.
    free: Vec<u32>,
    /// The file's name, unlinked by the creator on drop.
    owned_name: Option<String>,
    _fd: OwnedFd,
}

#[allow(unsafe_code)]
// SAFETY: the raw pointer is a process-wide mapping owned by this value; it
// is unmapped only in `drop`, and every access goes through `&self`/`&mut self`.
unsafe impl Send for ShmRing {}

impl ShmRing {
    /// Create the file `name` (a single path component, e.g. `/p2x-bench-1`)
    /// with `slots` slots of `slot_bytes` payload bytes each way, mapped.
    pub fn create(name: &str, slots: usize, slot_bytes: usize) -> Result<Self> {
        if slots == 0 || slots > 4096 || slot_bytes == 0 || slot_bytes > 64 << 20 {
            bail!("shm-raw: {slots} slots of {slot_bytes} bytes is out of bounds");
        }
        let len = layout(slots, slot_bytes).1;
        let fd = rustix::shm::open(name, OFlags::CREATE | OFlags::EXCL | OFlags::RDWR, Mode::from_raw_mode(0o600))
            .with_context(|| format!("shm-raw: creating {name}"))?;
        let mapped = rustix::fs::ftruncate(&fd, len as u64)
            .with_context(|| format!("shm-raw: sizing {name}"))
            .and_then(|()| Self::map(fd, len, 0));
        let mut ring = mapped.inspect_err(|_| {
            let _ = rustix::shm::unlink(name);
        })?;
        ring.owned_name = Some(name.to_string());
        ring.set_shape(slots, slot_bytes);
        ring.write_u64(8, slots as u64);
        ring.write_u64(16, slot_bytes as u64);
        ring.counter(4).store(MAGIC, Ordering::Release);
        Ok(ring)
    }

    /// Open the file another process created, as its peer.
    pub fn open(name: &str) -> Result<Self> {
        let fd =
            rustix::shm::open(name, OFlags::RDWR, Mode::empty()).with_context(|| format!("shm-raw: opening {name}"))?;
        let len = rustix::fs::fstat(&fd).context("shm-raw: fstat")?.st_size as usize;
        if len < HEADER {
            bail!("shm-raw: {name} is {len} bytes, no ring");
        }
        let mut ring = Self::map(fd, len, 1)?;
        if ring.counter(4).load(Ordering::Acquire) != MAGIC {
            bail!("shm-raw: {name} is not a ring (yet)");
        }
        let (slots, slot_bytes) = (ring.read_u64(8) as usize, ring.read_u64(16) as usize);
        if slots == 0 || slots > 4096 || slot_bytes == 0 || layout(slots, slot_bytes).1 != len {
            bail!("shm-raw: {name}'s header ({slots} slots of {slot_bytes} bytes) does not fit its {len} bytes");
        }
        ring.set_shape(slots, slot_bytes);
        Ok(ring)
    }

    fn set_shape(&mut self, slots: usize, slot_bytes: usize) {
        self.slots = slots;
        self.slot_bytes = slot_bytes;
        self.free = (0..slots as u32).rev().collect();
    }

    #[allow(unsafe_code)]
    fn map(fd: OwnedFd, len: usize, tx: usize) -> Result<Self> {
        // SAFETY: a fresh shared mapping of the whole file, at an address the
        // kernel chooses; it aliases no Rust object.
        let base = unsafe {
            rustix::mm::mmap(std::ptr::null_mut(), len, ProtFlags::READ | ProtFlags::WRITE, MapFlags::SHARED, &fd, 0)
        }
        .context("shm-raw: mmap")?;
        Ok(Self {
            base: base.cast(),
            len,
            slots: 0,
            slot_bytes: 0,
            tx,
            next_rx: 0,
            in_flight: Default::default(),
            free: Vec::new(),
            owned_name: None,
            _fd: fd,
        })
    }

    /// The word at `offset` of the header or the rings of slot numbers
    /// (4-byte aligned, before the slots).
    #[allow(unsafe_code)]
    fn counter(&self, offset: usize) -> &AtomicU32 {
        debug_assert!(offset.is_multiple_of(4) && offset + 4 <= HEADER.max(layout(self.slots, self.slot_bytes).0));
        // SAFETY: the mapping is page aligned and at least HEADER long (and
        // as long as `layout` says once the shape is known), so the address
        // is aligned and in bounds; both processes touch these words only
        // atomically.
        unsafe { &*self.base.add(offset).cast::<AtomicU32>() }
    }

    fn read_u64(&self, offset: usize) -> u64 {
        let lo = u64::from(self.counter(offset).load(Ordering::Acquire));
        let hi = u64::from(self.counter(offset + 4).load(Ordering::Acquire));
        lo | hi << 32
    }

    fn write_u64(&mut self, offset: usize, v: u64) {
        self.counter(offset).store(v as u32, Ordering::Release);
        self.counter(offset + 4).store((v >> 32) as u32, Ordering::Release);
    }

    /// Direction `d`'s count of messages written.
    fn head(&self, d: usize) -> &AtomicU32 {
        self.counter(64 + d * 128)
    }

    /// Direction `d`'s count of messages read.
    fn tail(&self, d: usize) -> &AtomicU32 {
        self.counter(128 + d * 128)
    }

    /// Direction `d`'s ring entry for message `k`: the slot it is in.
    fn entry(&self, d: usize, k: u32) -> &AtomicU32 {
        self.counter(HEADER + 4 * (d * self.slots + k as usize % self.slots))
    }

    /// The start of slot `i` of direction `d` (at most `slots - 1`): its
    /// length word, then `slot_bytes` of payload.
    #[allow(unsafe_code)]
    fn slot(&self, d: usize, i: u32) -> *mut u8 {
        let i = (i as usize).min(self.slots - 1);
        let at = layout(self.slots, self.slot_bytes).0 + (d * self.slots + i) * stride(self.slot_bytes);
        debug_assert!(at + SLOT_HEAD + self.slot_bytes <= self.len);
        // SAFETY: in bounds: the layout `create` sized and `open` checked.
        unsafe { self.base.add(at) }
    }

    /// Send one message of `len` bytes that `fill` writes in the slot,
    /// waiting up to `within` for a free slot.
    pub fn send(&mut self, len: usize, within: Duration, fill: impl FnOnce(&mut [u8])) -> Result<()> {
        if len > self.slot_bytes {
            bail!("shm-raw: a message of {len} bytes in slots of {}", self.slot_bytes);
        }
        let d = self.tx;
        let head = self.head(d).load(Ordering::Relaxed);
        let deadline = Instant::now() + within;
        loop {
            let tail = self.tail(d).load(Ordering::Acquire);
            if (head.wrapping_sub(tail) as usize) < self.slots {
                break;
            }
            if !wait_change(self.tail(d), tail, deadline) {
                bail!("shm-raw: no free slot within {within:?}");
            }
        }
        // the slots of messages read since are free again, the last on top
        let unread = head.wrapping_sub(self.tail(d).load(Ordering::Acquire)) as usize;
        while self.in_flight.len() > unread {
            if let Some(i) = self.in_flight.pop_front() {
                self.free.push(i);
            }
        }
        let Some(i) = self.free.pop() else { bail!("shm-raw: no free slot although the ring has room") };
        self.in_flight.push_back(i);
        let slot = self.slot(d, i);
        // SAFETY: the slot is this sender's until its head count is
        // published below (the receiver reads only published messages), and
        // `len` is at most its payload bytes.
        #[allow(unsafe_code)]
        let bytes = unsafe { std::slice::from_raw_parts_mut(slot, SLOT_HEAD + len) };
        bytes[..SLOT_HEAD].copy_from_slice(&(len as u64).to_le_bytes());
        fill(&mut bytes[SLOT_HEAD..]);
        self.entry(d, head).store(i, Ordering::Relaxed);
        self.head(d).store(head.wrapping_add(1), Ordering::Release);
        futex::wake(self.head(d), futex::Flags::empty(), 1).context("shm-raw: futex wake")?;
        Ok(())
    }

    /// Receive one message within `within`: `read` sees its payload in
    /// place (no copy, as the bus hands on an iceoryx2 sample), then its
    /// slot goes back to the sender.
    pub fn recv<R>(&mut self, within: Duration, read: impl FnOnce(&[u8]) -> R) -> Option<R> {
        let (k, payload, len) = self.wait_message(within)?;
        // SAFETY: a published message's slot is the receiver's until the
        // tail passes it (`release`), and `len` is at most its payload.
        #[allow(unsafe_code)]
        let r = read(unsafe { std::slice::from_raw_parts(payload, len) });
        self.release(k);
        Some(r)
    }

    /// Receive one message within `within` and send it back, copied from
    /// its slot straight into a slot of the other direction (as the bench's
    /// echo copies a held sample into a loaned one): its length, or `None`
    /// when nothing came.
    pub fn echo(&mut self, within: Duration) -> Result<Option<usize>> {
        let Some((k, payload, len)) = self.wait_message(within) else { return Ok(None) };
        let sent = self.send(len, within, |dst| {
            // SAFETY: the received slot stays the receiver's until `release`
            // below; it lies in the other direction's pool, so it does not
            // overlap `dst`.
            #[allow(unsafe_code)]
            unsafe {
                std::ptr::copy_nonoverlapping(payload, dst.as_mut_ptr(), len)
            }
        });
        self.release(k);
        sent.map(|()| Some(len))
    }

    /// Wait for the next message: its count, its payload's address and length.
    fn wait_message(&mut self, within: Duration) -> Option<(u32, *const u8, usize)> {
        let d = 1 - self.tx;
        let k = self.next_rx;
        let deadline = Instant::now() + within;
        while self.head(d).load(Ordering::Acquire) == k {
            if !wait_change(self.head(d), k, deadline) {
                return None;
            }
        }
        let slot = self.slot(d, self.entry(d, k).load(Ordering::Relaxed));
        let mut len = [0u8; SLOT_HEAD];
        // SAFETY: the slot's length word, in bounds, published by the sender.
        #[allow(unsafe_code)]
        len.copy_from_slice(unsafe { std::slice::from_raw_parts(slot, SLOT_HEAD) });
        let len = (u64::from_le_bytes(len) as usize).min(self.slot_bytes);
        #[allow(unsafe_code)]
        // SAFETY: the payload follows the length word inside the slot.
        let payload = unsafe { slot.add(SLOT_HEAD) };
        Some((k, payload, len))
    }

    /// Hand message `k`'s slot back to the sender.
    fn release(&mut self, k: u32) {
        let d = 1 - self.tx;
        self.next_rx = k.wrapping_add(1);
        self.tail(d).store(self.next_rx, Ordering::Release);
        // a sender waits on the tail only when the ring is full
        let _ = futex::wake(self.tail(d), futex::Flags::empty(), 1);
    }
}

impl Drop for ShmRing {
    #[allow(unsafe_code)]
    fn drop(&mut self) {
        // SAFETY: the mapping `map` made, unmapped once; no reference into it
        // outlives `self`.
        let _ = unsafe { rustix::mm::munmap(self.base.cast(), self.len) };
        if let Some(name) = &self.owned_name {
            let _ = rustix::shm::unlink(name.as_str());
        }
    }
}

/// A slot's bytes: its length word and payload, rounded up to a cache line.
fn stride(slot_bytes: usize) -> usize {
    (SLOT_HEAD + slot_bytes).div_ceil(64) * 64
}

/// Where the slots start (after the header and the rings of slot
/// numbers), and the file's length.
fn layout(slots: usize, slot_bytes: usize) -> (usize, usize) {
    let slots_at = HEADER + (2 * slots * 4).div_ceil(64) * 64;
    (slots_at, slots_at + 2 * slots * stride(slot_bytes))
}

/// Wait until `word` is no longer `seen` or `deadline` passes; false when
/// it passed with `word` unchanged.
fn wait_change(word: &AtomicU32, seen: u32, deadline: Instant) -> bool {
    loop {
        if word.load(Ordering::Acquire) != seen {
            return true;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return false;
        }
        let timeout = futex::Timespec { tv_sec: left.as_secs() as i64, tv_nsec: i64::from(left.subsec_nanos()) };
        // EAGAIN (the word changed first), EINTR and a timeout all go round
        let _ = futex::wait(word, futex::Flags::empty(), seen, Some(&timeout));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_cross_in_order_and_a_full_ring_refuses_in_time() {
        let name = format!("/p2x-ring-test-{}", std::process::id());
        let mut a = ShmRing::create(&name, 2, 100).unwrap();
        let mut b = ShmRing::open(&name).unwrap();
        assert_eq!(b.slot_bytes, 100);
        let short = Duration::from_millis(20);
        a.send(3, short, |s| s.copy_from_slice(b"abc")).unwrap();
        a.send(100, short, |s| s.fill(7)).unwrap();
        assert!(a.send(1, short, |s| s.fill(0)).is_err(), "two slots, both full");
        assert!(a.send(101, short, |s| s.fill(0)).is_err(), "larger than a slot");
        assert_eq!(b.recv(short, <[u8]>::to_vec).unwrap(), b"abc");
        assert_eq!(b.recv(short, <[u8]>::to_vec).unwrap(), vec![7; 100]);
        assert!(b.recv(short, |_| ()).is_none(), "nothing more");
        b.send(1, short, |s| s[0] = 9).unwrap();
        assert_eq!(a.recv(short, <[u8]>::to_vec).unwrap(), vec![9], "the other way");
        assert!(a.recv(short, |_| ()).is_none(), "an end does not hear itself");
        // an echo sends back what came, and a slot read is free again
        a.send(4, short, |s| s.copy_from_slice(b"ping")).unwrap();
        assert_eq!(b.echo(short).unwrap(), Some(4));
        assert_eq!(a.recv(short, <[u8]>::to_vec).unwrap(), b"ping");
        assert_eq!(b.echo(short).unwrap(), None, "nothing to echo");
        for _ in 0..5 {
            a.send(2, short, |s| s.fill(1)).unwrap();
            assert_eq!(b.recv(short, <[u8]>::len), Some(2));
        }
        // a receiver that waits is woken by a send from another thread
        let sender = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            for k in 0..50u8 {
                a.send(1, Duration::from_secs(5), |s| s[0] = k).unwrap();
            }
        });
        for k in 0..50u8 {
            assert_eq!(b.recv(Duration::from_secs(5), <[u8]>::to_vec).unwrap(), vec![k]);
        }
        sender.join().unwrap();
        drop(b);
        assert!(ShmRing::open(&name).is_err(), "the creator unlinked it");
    }

    #[test]
    fn a_file_that_is_no_ring_is_refused() {
        let name = format!("/p2x-ring-bad-{}", std::process::id());
        let fd = rustix::shm::open(name.as_str(), OFlags::CREATE | OFlags::RDWR, Mode::from_raw_mode(0o600)).unwrap();
        rustix::fs::ftruncate(&fd, 4096).unwrap();
        assert!(ShmRing::open(&name).is_err(), "no magic");
        rustix::shm::unlink(name.as_str()).unwrap();
        assert!(ShmRing::create("/p2x-ring-none", 0, 8).is_err());
    }
}
