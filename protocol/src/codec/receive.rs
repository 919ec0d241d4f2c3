//! The receiving side of the codec: where bytes came from ([`Origin`]),
//! the [`Counters`] that accept or drop them (one count per cause) and the
//! rate limit of their log lines.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use super::{decode, decode_held, Budgets, DecodeError, SenderBudget};
use crate::msg::{Envelope, RobotId};
use crate::wire_bytes::HeldBuffer;

/// What the transport knows of where bytes came from: the robot id and the
/// message kind its key expression (or service) names, where it names them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Origin<'a> {
    /// The robot the key belongs to (0 for the coordinator's status).
    pub robot: Option<RobotId>,
    /// The message kind the key carries ([`Message::kind`]).
    pub kind: Option<&'a str>,
}

/// Why a receiver dropped bytes (one counter each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(usize)]
pub enum DropCause {
    /// Not a p2x message.
    Malformed,
    /// Over the size limit.
    Oversize,
    /// A p2x header of another protocol version.
    WrongVersion,
    /// Out of the bounds of [`crate::validate`].
    Invalid,
    /// The header's robot id is not the one of the key it came on.
    Spoofed,
    /// A message kind the key does not carry.
    WrongKey,
    /// The sender is over its budget ([`SenderBudget`]).
    OverBudget,
}

/// Drop causes, one counter each.
const CAUSES: usize = 7;

impl DropCause {
    /// Counter name.
    pub fn name(self) -> &'static str {
        match self {
            DropCause::Malformed => "malformed",
            DropCause::Oversize => "oversize",
            DropCause::WrongVersion => "wrong_version",
            DropCause::Invalid => "invalid",
            DropCause::Spoofed => "spoofed",
            DropCause::WrongKey => "wrong_key",
            DropCause::OverBudget => "over_budget",
        }
    }
}

/// A log line per cause at most once per period, with the count of lines
/// held back since the last one.
#[derive(Debug)]
pub struct LogLimit {
    period: Duration,
    last: Mutex<HashMap<&'static str, (Instant, u64)>>,
}

impl Default for LogLimit {
    fn default() -> Self {
        Self::new(Duration::from_secs(1))
    }
}

impl LogLimit {
    /// At most one line per cause per `period`.
    pub fn new(period: Duration) -> Self {
        Self { period, last: Mutex::new(HashMap::new()) }
    }
    /// Log `line()` as a warning unless a line of `cause` was logged within
    /// the period; returns whether it was logged.
    pub fn warn(&self, cause: &'static str, line: impl FnOnce() -> String) -> bool {
        let now = Instant::now();
        let Ok(mut last) = self.last.lock() else { return false };
        match last.get_mut(cause) {
            Some((at, held)) if now.duration_since(*at) < self.period => {
                *held += 1;
                false
            }
            entry => {
                let held = entry.map_or(0, |(_, h)| *h);
                last.insert(cause, (now, 0));
                drop(last);
                let more = if held > 0 { format!(" ({held} more like it not logged)") } else { String::new() };
                tracing::warn!("{}{more}", line());
                true
            }
        }
    }
}

/// Counts of what a receiver got: good messages and each kind of drop.
#[derive(Debug, Default)]
pub struct Counters {
    received: AtomicU64,
    dropped: [AtomicU64; CAUSES],
    /// Per-sender budgets, once set ([`Counters::set_budget`]).
    budgets: OnceLock<Budgets>,
    /// (robot, version) of messages from another protocol version, not yet taken.
    mismatches: Mutex<Vec<(RobotId, u16)>>,
    log: LogLimit,
}

/// A copy of [`Counters`] at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CounterSnapshot {
    /// Messages accepted.
    pub received: u64,
    /// Dropped: not a p2x message.
    pub malformed: u64,
    /// Dropped: over the size limit.
    pub oversize: u64,
    /// Dropped: another protocol version.
    pub wrong_version: u64,
    /// Dropped: out of bounds (sizes, numbers, frames).
    pub invalid: u64,
    /// Dropped: header robot id differs from the key's.
    pub spoofed: u64,
    /// Dropped: a message kind its key does not carry.
    pub wrong_key: u64,
    /// Dropped unread: the sender was over its budget.
    pub over_budget: u64,
}

impl CounterSnapshot {
    /// The drops as (cause name, count), one per [`DropCause`].
    pub fn by_cause(&self) -> [(&'static str, u64); CAUSES] {
        [
            (DropCause::Malformed.name(), self.malformed),
            (DropCause::Oversize.name(), self.oversize),
            (DropCause::WrongVersion.name(), self.wrong_version),
            (DropCause::Invalid.name(), self.invalid),
            (DropCause::Spoofed.name(), self.spoofed),
            (DropCause::WrongKey.name(), self.wrong_key),
            (DropCause::OverBudget.name(), self.over_budget),
        ]
    }
    /// Every message dropped, whatever the cause.
    pub fn dropped(&self) -> u64 {
        self.malformed
            + self.oversize
            + self.wrong_version
            + self.invalid
            + self.spoofed
            + self.wrong_key
            + self.over_budget
    }
}

fn cause_of(e: &DecodeError) -> DropCause {
    match e {
        DecodeError::Malformed(_) => DropCause::Malformed,
        DecodeError::Oversize(_) => DropCause::Oversize,
        DecodeError::Version { .. } => DropCause::WrongVersion,
        DecodeError::Invalid(_) => DropCause::Invalid,
        DecodeError::Spoofed { .. } => DropCause::Spoofed,
        DecodeError::WrongKey { .. } => DropCause::WrongKey,
        DecodeError::OverBudget { .. } => DropCause::OverBudget,
    }
}

impl Counters {
    /// Decode `bytes` with nothing known of their origin (see [`Counters::accept`]).
    pub fn decode(&self, bytes: &[u8]) -> Result<Envelope, DecodeError> {
        self.accept(bytes, Origin::default())
    }

    /// Decode `bytes` that came from `origin`: a message whose header robot
    /// differs from the origin's (another version's header included), or
    /// whose kind the origin does not carry, is dropped too. Every drop is
    /// counted by cause and logged, at most once a second per cause.
    /// With a budget set, a sender over it is dropped before decoding.
    pub fn accept(&self, bytes: &[u8], origin: Origin<'_>) -> Result<Envelope, DecodeError> {
        match self.over_budget(bytes.len(), origin) {
            Some(e) => self.judge(Err(e), origin),
            None => self.judge(decode(bytes), origin),
        }
    }

    /// [`Counters::accept`] through [`decode_held`]: a large map tile keeps
    /// borrowing `buffer` instead of a copy.
    pub fn accept_held(&self, buffer: Box<dyn HeldBuffer>, origin: Origin<'_>) -> Result<Envelope, DecodeError> {
        match self.over_budget(buffer.bytes().len(), origin) {
            Some(e) => self.judge(Err(e), origin),
            None => self.judge(decode_held(buffer), origin),
        }
    }

    /// From now on, hold every robot that a key names to `budget`
    /// (the first budget set stays; the coordinator sets it on its uplinks).
    pub fn set_budget(&self, budget: SenderBudget) {
        let _ = self.budgets.set(Budgets::new(budget));
    }

    /// The error for `bytes` from `origin` if its robot is over budget.
    fn over_budget(&self, bytes: usize, origin: Origin<'_>) -> Option<DecodeError> {
        let (budgets, robot) = (self.budgets.get()?, origin.robot?);
        if budgets.admit(robot, bytes, Instant::now()) {
            return None;
        }
        let l = budgets.limits();
        Some(DecodeError::OverBudget {
            robot,
            messages_per_s: l.messages_per_s as u64,
            bytes_per_s: l.bytes_per_s as u64,
        })
    }

    /// The origin checks and the counting of [`Counters::accept`].
    fn judge(&self, decoded: Result<Envelope, DecodeError>, origin: Origin<'_>) -> Result<Envelope, DecodeError> {
        let spoof = |header: RobotId| match origin.robot {
            Some(key) if key != header => Some(DecodeError::Spoofed { header, key }),
            _ => None,
        };
        let r = match decoded {
            Ok(e) => match (spoof(e.robot), origin.kind) {
                (Some(err), _) => Err(err),
                (None, Some(k)) if k != e.message.kind() => {
                    Err(DecodeError::WrongKey { kind: e.message.kind(), key_kind: k.to_string() })
                }
                _ => Ok(e),
            },
            Err(DecodeError::Version { robot, got }) => {
                Err(spoof(robot).unwrap_or(DecodeError::Version { robot, got }))
            }
            Err(e) => Err(e),
        };
        match &r {
            Ok(_) => {
                self.received.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                let cause = cause_of(e);
                self.dropped[cause as usize].fetch_add(1, Ordering::Relaxed);
                self.log.warn(cause.name(), || format!("dropped a message: {e}"));
                if let (DecodeError::Version { got, robot }, Ok(mut m)) = (e, self.mismatches.lock()) {
                    if m.len() < 1024 {
                        m.push((*robot, *got));
                    }
                }
            }
        }
        r
    }
    /// Count bytes that came on a key naming no robot (dropped unread).
    pub fn drop_bad_key(&self, key: &str) {
        self.dropped[DropCause::WrongKey as usize].fetch_add(1, Ordering::Relaxed);
        self.log.warn(DropCause::WrongKey.name(), || format!("dropped a message on key {key}: it names no robot"));
    }
    /// Take the (robot, version) pairs of messages dropped for another
    /// protocol version since the last call, so the receiver can refuse the
    /// sender with the reason.
    pub fn take_mismatches(&self) -> Vec<(RobotId, u16)> {
        self.mismatches.lock().map(|mut m| std::mem::take(&mut *m)).unwrap_or_default()
    }
    /// The counts now.
    pub fn snapshot(&self) -> CounterSnapshot {
        let n = |c: DropCause| self.dropped[c as usize].load(Ordering::Relaxed);
        CounterSnapshot {
            received: self.received.load(Ordering::Relaxed),
            malformed: n(DropCause::Malformed),
            oversize: n(DropCause::Oversize),
            wrong_version: n(DropCause::WrongVersion),
            invalid: n(DropCause::Invalid),
            spoofed: n(DropCause::Spoofed),
            wrong_key: n(DropCause::WrongKey),
            over_budget: n(DropCause::OverBudget),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_lines_are_rate_limited_per_cause() {
        let log = LogLimit::new(Duration::from_secs(3600));
        assert!(log.warn("a", || "first".into()));
        assert!(!log.warn("a", || "held".into()));
        assert!(log.warn("b", || "other cause".into()));
        let log = LogLimit::new(Duration::ZERO);
        assert!(log.warn("a", || "1".into()) && log.warn("a", || "2".into()));
    }
}
