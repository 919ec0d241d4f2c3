//! The coordinator as a state machine: [`Coordinator::step`] takes one
//! event and the time, and says what to send. It reads no clock and
//! touches no bus, so its tests step a fake clock; the run loop
//! (`run.rs`) turns the bus into events and sends what comes out.

use std::time::{Duration, Instant};

use crate::error::Result;
use p2x_protocol::bus::Route;
use p2x_protocol::msg::*;
use p2x_protocol::validate::duration_s;

use super::{ms, Coordinator, Outbox};

/// What the coordinator reacts to.
#[derive(Debug)]
pub enum Event {
    /// A message from a robot that the bus has validated (decoded, bounded,
    /// sent on its own robot's key).
    Message(Envelope),
    /// A robot's liveliness token disappeared.
    Left(RobotId),
    /// A robot spoke another protocol version than this coordinator.
    VersionMismatch(RobotId, u16),
    /// Time passed: silence, tile gaps, the planning cycle, assignment,
    /// the status, the state snapshot and the end are checked.
    Tick,
    /// The daemon is stopping (a signal): the robots are told if
    /// exploration is not finished.
    Shutdown,
    /// The observed rooms of the map an earlier step asked to segment
    /// ([`Outputs::segment`]).
    Rooms(super::ObservedRooms),
}

/// What one step asks of the shell.
#[derive(Debug, Default)]
pub struct Outputs {
    /// Messages to send, in order.
    pub send: Outbox,
    /// The status published in this step (it is in `send` too), for the
    /// shell's observers and heartbeat.
    pub status: Option<CoordinatorStatus>,
    /// Write the state snapshot now (the shell owns the files).
    pub save_state: bool,
    /// Segment this map apart and step the rooms back in as
    /// [`Event::Rooms`] (only with `CoordinatorConfig::segment_apart`).
    pub segment: Option<super::SegmentRequest>,
    /// The run is over: exploration finished and the robots had time to
    /// say bye, the runtime limit passed, or a shutdown was asked for.
    pub stop: bool,
}

/// When each periodic duty of [`Coordinator::step`] last ran.
#[derive(Debug)]
pub(super) struct Timers {
    last_cycle: Instant,
    last_status: Instant,
    last_save: Instant,
    finished_at: Option<Instant>,
    /// The duration of the last planning cycle (for the status).
    cycle_ms: f64,
    /// Time spent unpacking and merging tiles since the last cycle (ms).
    pub(super) merge_ms: f64,
}

impl Timers {
    pub(super) fn new(now: Instant) -> Self {
        Self { last_cycle: now, last_status: now, last_save: now, finished_at: None, cycle_ms: 0.0, merge_ms: 0.0 }
    }
}

/// A robot whose liveliness token went leaves this long after: Zenoh may
/// deliver the token's end before the robot's last tiles and its bye,
/// which are then still merged (and the bye gives the reason).
pub(super) const TOKEN_GRACE: Duration = Duration::from_millis(300);
/// A refused robot is told again at most this often.
const REFUSE_EVERY: Duration = Duration::from_secs(1);
/// After the end, how long robots that have said bye get to go quiet, and
/// how long the coordinator waits at most for the others.
const LINGER_EMPTY: Duration = Duration::from_millis(200);
const LINGER_MAX: Duration = Duration::from_secs(3);

impl Coordinator {
    /// Take one event at time `now`; what to send and do. An error is a
    /// fault of the set-up (the model or strategy cannot be made), never of
    /// a robot's input.
    pub fn step(&mut self, event: Event, now: Instant) -> Result<Outputs> {
        let mut out = Outputs::default();
        match event {
            Event::Message(e) => self.handle(&mut out.send, e, now)?,
            Event::Left(id) => {
                self.token_gone.entry(id).or_insert(now);
            }
            Event::VersionMismatch(id, version) => self.refuse_version(&mut out.send, id, version, now),
            Event::Tick => self.tick(&mut out, now),
            Event::Rooms(rooms) => self.take_rooms(rooms),
            Event::Shutdown => {
                if !self.finished {
                    // the robots go on alone and join the next coordinator
                    tracing::warn!("coordinator stopping before exploration finished; telling the robots");
                    let stopping = Stopping { coordinator: self.instance };
                    out.send.push((Route::Status, Envelope::new(0, Message::Stopping(stopping))));
                }
                out.stop = true;
            }
        }
        Ok(out)
    }

    fn refuse_version(&mut self, out: &mut Outbox, id: RobotId, version: u16, now: Instant) {
        if self.refused.get(&id).is_some_and(|t| now - *t <= REFUSE_EVERY) {
            return;
        }
        self.refused.insert(id, now);
        let reason = format!(
            "robot {id} speaks protocol version {version}, this coordinator speaks {}",
            p2x_protocol::PROTOCOL_VERSION
        );
        tracing::error!("refused: {reason}");
        out.push((Route::Downlink(id), Envelope::new(id, Message::Refused(Refused { reason }))));
    }

    fn tick(&mut self, out: &mut Outputs, now: Instant) {
        let silence = duration_s(self.config.silence_timeout_s);
        let silent: Vec<RobotId> =
            self.robots.values().filter(|r| now - r.last_heard > silence).map(|r| r.id).collect();
        for id in silent {
            self.leave(id, "silent", now);
        }
        let gone: Vec<RobotId> =
            self.token_gone.iter().filter(|(_, at)| now - **at >= TOKEN_GRACE).map(|(id, _)| *id).collect();
        for id in gone {
            self.token_gone.remove(&id);
            self.leave(id, "liveliness token gone", now);
        }
        self.resync_stale(&mut out.send, now);
        if now - self.timers.last_cycle >= duration_s(self.config.cycle_every_s) {
            self.timers.last_cycle = now;
            let t = Instant::now();
            let merge = StageTime { stage: "merge".into(), ms: std::mem::take(&mut self.timers.merge_ms) };
            self.last_stages = std::iter::once(merge).chain(self.cycle(&mut out.send)).collect();
            out.segment = self.segment.take();
            let ta = Instant::now();
            self.assign(&mut out.send, now);
            self.last_stages.push(StageTime { stage: "assignment".into(), ms: ms(ta.elapsed()) });
            for s in &self.last_stages {
                self.report.stage_ms.entry(s.stage.clone()).or_default().push(s.ms);
            }
            self.timers.cycle_ms = ms(t.elapsed());
            self.report.cycles += 1;
            self.report.cycle_ms.push(self.timers.cycle_ms);
        } else {
            // goals cleared by the tiles merged since: the robots are
            // stopped now and planned again on their feedback, not a cycle later
            self.cancel_cleared_goals(&mut out.send);
            self.assign(&mut out.send, now);
        }
        if self.finished && self.timers.finished_at.is_none() {
            self.timers.finished_at = Some(now);
        }
        if self.config.state_dir.is_some() && now - self.timers.last_save >= duration_s(self.config.snapshot_every_s) {
            self.timers.last_save = now;
            out.save_state = true;
        }
        let just_finished = self.timers.finished_at == Some(now);
        if now - self.timers.last_status >= duration_s(self.config.status_every_s) || just_finished {
            self.timers.last_status = now;
            let s = self.status(self.timers.cycle_ms);
            out.send.push((Route::Status, Envelope::new(0, Message::Status(s.clone()))));
            out.status = Some(s);
            if self.finished {
                // the end, repeated until every robot has said bye
                for &id in self.robots.keys() {
                    out.send.push((Route::Downlink(id), Envelope::new(id, Message::Goal(Goal::end()))));
                }
            }
        }
        let lingered = self.timers.finished_at.map(|t| now - t);
        let all_gone = lingered.is_some_and(|d| (self.robots.is_empty() && d > LINGER_EMPTY) || d > LINGER_MAX);
        let max_runtime = self.config.max_runtime_s;
        let timed_out = max_runtime > 0.0 && now - self.started > duration_s(max_runtime);
        if (self.config.exit_when_finished && all_gone) || timed_out {
            out.stop = true;
        }
    }
}
