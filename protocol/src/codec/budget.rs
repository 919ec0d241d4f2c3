//! Per-sender budgets: what a receiver takes from one robot, in messages
//! and bytes a second, each a token bucket with a burst. A robot with a
//! valid certificate that floods its own keys (max-size tiles in a tight
//! loop, malformed frames, poses at 10 kHz) is cut off at its budget before
//! its bytes are decoded, so it cannot starve the fleet of the receiver's
//! time or memory. Pure: the time is passed in.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

use crate::msg::RobotId;

/// What one sender may send: a sustained rate and a burst, in messages
/// and in bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SenderBudget {
    /// Messages a second, sustained.
    pub messages_per_s: f64,
    /// Messages at once above the rate (the bucket's size).
    pub message_burst: f64,
    /// Bytes a second, sustained.
    pub bytes_per_s: f64,
    /// Bytes at once above the rate.
    pub byte_burst: f64,
}

impl SenderBudget {
    /// The coordinator's budget per robot. An honest robot sends tens of
    /// messages a second (tiles that changed, its pose, feedback) of about
    /// a kilobyte, and after a coordinator restart its whole map at once
    /// (a campus: about a thousand tiles): far under 2,000 messages and
    /// 16 MB a second with bursts of four seconds' worth (the daemon's
    /// default `--robot-budget 2000,16`).
    pub const PER_ROBOT: SenderBudget =
        SenderBudget { messages_per_s: 2000.0, message_burst: 8000.0, bytes_per_s: 16e6, byte_burst: 64e6 };
}

/// Senders tracked at most; beyond them, new senders share one bucket.
pub const MAX_SENDERS: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Bucket {
    messages: f64,
    bytes: f64,
    at: Instant,
}

/// The buckets of every sender under one [`SenderBudget`].
#[derive(Debug)]
pub struct Budgets {
    limits: SenderBudget,
    buckets: Mutex<HashMap<RobotId, Bucket>>,
}

impl Budgets {
    /// Every sender starts with a full bucket.
    pub fn new(limits: SenderBudget) -> Self {
        Self { limits, buckets: Mutex::new(HashMap::new()) }
    }

    /// The limits.
    pub fn limits(&self) -> SenderBudget {
        self.limits
    }

    /// Take one message of `bytes` from `robot` at `now`: `true` when its
    /// budget holds it (the message is then charged), `false` when it is
    /// over (nothing is charged, so a flood that stops recovers at the rate).
    pub fn admit(&self, robot: RobotId, bytes: usize, now: Instant) -> bool {
        let Ok(mut buckets) = self.buckets.lock() else { return true };
        let l = self.limits;
        let key = if buckets.len() >= MAX_SENDERS && !buckets.contains_key(&robot) { RobotId::MAX } else { robot };
        let b = buckets.entry(key).or_insert(Bucket { messages: l.message_burst, bytes: l.byte_burst, at: now });
        let dt = now.saturating_duration_since(b.at).as_secs_f64();
        b.at = b.at.max(now);
        b.messages = (b.messages + dt * l.messages_per_s).min(l.message_burst);
        b.bytes = (b.bytes + dt * l.bytes_per_s).min(l.byte_burst);
        let cost = bytes as f64;
        if b.messages < 1.0 || b.bytes < cost {
            return false;
        }
        b.messages -= 1.0;
        b.bytes -= cost;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    const SMALL: SenderBudget =
        SenderBudget { messages_per_s: 10.0, message_burst: 20.0, bytes_per_s: 1000.0, byte_burst: 4000.0 };

    #[test]
    fn a_burst_passes_then_only_the_rate() {
        let b = Budgets::new(SMALL);
        let t0 = Instant::now();
        let taken = (0..100).filter(|_| b.admit(1, 10, t0)).count();
        assert_eq!(taken, 20, "the burst");
        // one second later: ten more messages, not the whole burst
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!((0..100).filter(|_| b.admit(1, 10, t1)).count(), 10);
    }

    #[test]
    fn bytes_are_budgeted_apart_from_messages() {
        let b = Budgets::new(SMALL);
        let t0 = Instant::now();
        assert!(b.admit(1, 3000, t0));
        assert!(!b.admit(1, 3000, t0), "over the byte burst");
        assert!(b.admit(1, 1000, t0), "what is left still passes");
        assert!(b.admit(1, 3000, t0 + Duration::from_secs(3)), "refilled at the byte rate");
    }

    #[test]
    fn one_flooding_sender_leaves_the_others_their_budget() {
        let b = Budgets::new(SMALL);
        let t0 = Instant::now();
        for i in 0..10_000u64 {
            b.admit(7, 100, t0 + Duration::from_micros(i * 100));
        }
        let t = t0 + Duration::from_secs(1);
        assert_eq!((0..20).filter(|_| b.admit(2, 10, t)).count(), 20, "robot 2 keeps its whole burst");
    }

    #[test]
    fn a_refused_message_costs_nothing_and_time_going_back_is_no_refill() {
        let b = Budgets::new(SMALL);
        let t0 = Instant::now() + Duration::from_secs(10);
        assert!(!b.admit(1, 10_000, t0));
        assert!(b.admit(1, 4000, t0), "the refused message took nothing");
        assert!(!b.admit(1, 1, t0 - Duration::from_secs(5)), "an earlier time refills nothing");
    }

    #[test]
    fn made_up_senders_beyond_the_limit_share_one_bucket() {
        let b = Budgets::new(SMALL);
        let t0 = Instant::now();
        for id in 0..MAX_SENDERS as u32 {
            assert!(b.admit(id, 1, t0));
        }
        let extra = (0..100u32).filter(|i| b.admit(MAX_SENDERS as u32 + i, 1, t0)).count();
        assert_eq!(extra, 20, "one shared burst for every sender past the limit");
        assert_eq!(b.buckets.lock().unwrap().len(), MAX_SENDERS + 1);
    }
}
