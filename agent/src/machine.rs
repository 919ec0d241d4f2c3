//! The agent as a state machine: [`Agent::step`] takes one event and the
//! time and returns the messages to send. It reads no clock and touches no
//! bus; the run loop (`runner.rs`) feeds it and sends what comes out, and
//! its tests step a fake clock.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::time::{Duration, Instant};

use p2x_core::explore::Nearest;
use p2x_core::fleet::{plan_robot, PlanOutcome};
use p2x_core::frontier::is_frontier_with;
use p2x_core::nav::{astar, path_length_m};
use p2x_core::plan::{targets_seen, BlacklistDisc};
use p2x_core::{Cell, CellPos, Grid};
use p2x_protocol::msg::*;
use p2x_protocol::validate::duration_s;
use p2x_sim::lidar::Lidar;
use p2x_sim::mission::blank_like;

use crate::runner::{AgentConfig, AgentError, AgentReport};
use crate::tiles::{frame_of, pack_tile, tiles_around};

/// What the agent reacts to.
#[derive(Debug)]
pub enum AgentEvent {
    /// A message on the fleet's status route (a status, a coordinator stopping).
    Status(Envelope),
    /// A message on the robot's own downlink.
    Downlink(Envelope),
    /// A scan from the robot's sensor bridge.
    Scan(Scan),
    /// The bus heard a coordinator of this protocol version.
    VersionMismatch(u16),
    /// Time passed: registration, solo exploration, a move, publication.
    Tick,
}

/// What one step asks of the shell.
#[derive(Debug, Default)]
pub struct AgentOutputs {
    /// Messages for the robot's uplink, in order.
    pub send: Vec<Envelope>,
    /// The robot moved (or a scan arrived): the loop goes on without a pause.
    pub moved: bool,
}

struct Following {
    plan_id: u64,
    target: CellPos,
    route: VecDeque<CellPos>,
    solo: bool,
    /// A plan beyond the frontier ([`GoalPlan`]): the linear indices of the
    /// cells it is for. The robot steps onto a cell of the route only once
    /// its own map shows it free, and the plan ends when these are observed.
    plan_targets: Option<Vec<u32>>,
}

fn wire(p: CellPos) -> WireCell {
    WireCell { row: p.row, col: p.col }
}

/// One robot's state between events.
pub struct Agent<'a> {
    config: AgentConfig,
    /// The ground truth, when the agent drives a simulated robot.
    truth: Option<&'a Grid>,
    lidar: Lidar,
    range_cells: u32,
    map: Grid,
    frame: MapFrame,
    at: CellPos,
    path: Vec<CellPos>,
    tiles: TileLog,
    pose_seq: u64,
    started: Instant,
    /// The coordinator instance that welcomed this robot, if one did.
    welcomed: Option<u64>,
    welcomed_at: Instant,
    last_heard: Instant,
    last_hello: Option<Instant>,
    last_flush: Instant,
    next_step: Instant,
    following: Option<Following>,
    /// A scan arrived while following: check the goal at the next tick.
    scanned: bool,
    blacklist: Vec<BlacklistDisc>,
    goals: usize,
    solo_goals: usize,
    solo_decisions: u64,
    finished: bool,
    /// Alone with nothing left to explore.
    gave_up: bool,
}

impl<'a> Agent<'a> {
    /// A simulated robot on `truth` at `start`, its first scan taken.
    pub fn simulated(config: &AgentConfig, truth: &'a Grid, start: CellPos, now: Instant) -> Result<Self, AgentError> {
        if truth.get(start) != Some(Cell::Free) {
            return Err(AgentError::BadStart(start.row, start.col));
        }
        let mut map = blank_like(truth);
        let lidar = Lidar::new(config.lidar, truth.resolution_m());
        lidar.scan(truth, &mut map, start);
        Ok(Self::with_map(config, Some(truth), map, start, now))
    }

    /// A robot that drives itself and sends scans: `map` holds its first
    /// scan, taken at `at`.
    pub fn bridged(config: &AgentConfig, map: Grid, at: CellPos, now: Instant) -> Self {
        Self::with_map(config, None, map, at, now)
    }

    fn with_map(config: &AgentConfig, truth: Option<&'a Grid>, map: Grid, at: CellPos, now: Instant) -> Self {
        let frame = frame_of(&map);
        let range_cells = (config.lidar.range_m / map.resolution_m()).ceil() as u32 + 1;
        Self {
            config: config.clone(),
            truth,
            lidar: Lidar::new(config.lidar, map.resolution_m()),
            range_cells,
            tiles: TileLog { dirty: tiles_around(&frame, at.row, at.col, range_cells).collect(), ..TileLog::default() },
            map,
            frame,
            at,
            path: vec![at],
            pose_seq: 0,
            started: now,
            welcomed: None,
            welcomed_at: now,
            last_heard: now,
            last_hello: None,
            last_flush: now,
            next_step: now,
            following: None,
            scanned: false,
            blacklist: Vec::new(),
            goals: 0,
            solo_goals: 0,
            solo_decisions: 0,
            finished: false,
            gave_up: false,
        }
    }

    /// The robot's path so far (m).
    pub fn path_m(&self) -> f64 {
        path_length_m(&self.path, self.map.resolution_m())
    }

    /// Whether the run is over: the coordinator declared exploration
    /// finished, or the robot is alone with nothing left to explore.
    pub fn is_done(&self) -> bool {
        self.finished || self.gave_up
    }

    /// Whether the robot has a goal.
    pub fn is_following(&self) -> bool {
        self.following.is_some()
    }

    /// The earliest time after `now` at which a [`AgentEvent::Tick`] can do
    /// something (say hello, move, publish, notice the coordinator's
    /// silence); `now` when a tick is due already. The run loop sleeps
    /// until then or until a message arrives, so an idle or walking robot
    /// wakes only when it has work.
    pub fn next_due(&self, now: Instant) -> Instant {
        let cfg = &self.config;
        let silent_at = self.last_heard + duration_s(cfg.solo_after_s);
        let has_worked = self.goals > 0 || self.welcomed.is_some() || self.solo_goals > 0;
        let plans_alone = self.truth.is_some() && self.following.is_none() && has_worked;
        // silence matters once: to drop the coordinator, or to plan alone
        let mut due = match now < silent_at {
            true => silent_at,
            false if self.welcomed.is_some() || plans_alone => now,
            false => now + duration_s(cfg.solo_after_s),
        };
        let never_welcomed = self.welcomed.is_none() && self.goals == 0;
        if cfg.give_up_after_s > 0.0 && never_welcomed {
            due = due.min((self.started + duration_s(cfg.give_up_after_s)).max(silent_at));
        }
        if self.welcomed.is_none() {
            due = due.min(self.last_hello.map_or(now, |t| t + duration_s(cfg.hello_every_s)));
        } else {
            due = due.min(self.last_flush + duration_s(1.0 / cfg.publish_hz));
        }
        if self.scanned {
            due = now;
        }
        if self.truth.is_some() && self.following.is_some() {
            due = due.min(self.next_step);
        }
        due.max(now)
    }

    /// Take one event at time `now`. An error ends the agent: refused, a
    /// coordinator of another protocol version, or none at all.
    pub fn step(&mut self, event: AgentEvent, now: Instant) -> Result<AgentOutputs, AgentError> {
        let mut out = AgentOutputs::default();
        match event {
            AgentEvent::Status(e) => self.status(e.message, now),
            AgentEvent::Downlink(e) => self.downlink(&mut out.send, e.message, now)?,
            AgentEvent::Scan(scan) => out.moved = self.scan(&scan),
            // another version's coordinator ends an unregistered agent; once
            // registered, its own coordinator speaks this version
            AgentEvent::VersionMismatch(v) if self.welcomed.is_none() => {
                return Err(AgentError::Version(v, p2x_protocol::PROTOCOL_VERSION))
            }
            AgentEvent::VersionMismatch(_) => {}
            AgentEvent::Tick => out.moved = self.tick(&mut out.send, now)?,
        }
        Ok(out)
    }

    /// The last words (every tile, the final pose, bye) and the report.
    pub fn finish(mut self) -> (Vec<Envelope>, AgentReport) {
        let id = self.config.id;
        let mut send = Vec::new();
        self.tiles.flush(&mut send, id, &self.map);
        let last = self.pose(RobotMode::Finished, self.pose_seq + 1);
        send.push(Envelope::new(id, Message::Pose(last)));
        send.push(Envelope::new(id, Message::Bye));
        let report = AgentReport {
            path_m: path_length_m(&self.path, self.map.resolution_m()),
            path: self.path,
            goals: self.goals,
            solo_goals: self.solo_goals,
            tiles_sent: self.tiles.seq,
            map: self.map,
            finished: self.finished,
        };
        (send, report)
    }

    fn pose(&self, mode: RobotMode, seq: u64) -> Pose {
        Pose {
            seq,
            at: wire(self.at),
            yaw_rad: 0.0,
            path_m: path_length_m(&self.path, self.map.resolution_m()),
            mode,
            map_seq: self.tiles.seq,
        }
    }

    fn status(&mut self, m: Message, now: Instant) {
        let id = self.config.id;
        match m {
            Message::Status(s) => {
                self.last_heard = now;
                if s.finished {
                    self.finished = true; // in case the final goal was missed
                }
                let listed = s.robots.iter().any(|r| r.robot == id);
                let settled = now - self.welcomed_at > Duration::from_secs(1);
                if !listed && (self.welcomed != Some(s.coordinator) || settled) {
                    // a coordinator that does not know us (new, restarted, or
                    // it dropped us): register again
                    if self.welcomed.is_some() {
                        tracing::warn!("robot {id}: the coordinator no longer lists this robot; saying hello again");
                    }
                    self.welcomed = None;
                }
            }
            Message::Stopping(s) => {
                tracing::warn!("robot {id}: coordinator {:x} is stopping", s.coordinator);
                self.welcomed = None;
                self.last_heard = now.checked_sub(duration_s(self.config.solo_after_s)).unwrap_or(self.last_heard);
            }
            _ => {}
        }
    }

    fn downlink(&mut self, send: &mut Vec<Envelope>, m: Message, now: Instant) -> Result<(), AgentError> {
        let id = self.config.id;
        self.last_heard = now;
        match m {
            Message::Welcome(w) => {
                if self.welcomed != Some(w.coordinator) {
                    tracing::info!("robot {id}: welcomed by coordinator {:x}", w.coordinator);
                }
                self.welcomed = Some(w.coordinator);
                self.welcomed_at = now;
                if self.following.as_ref().is_some_and(|f| f.solo) {
                    self.following = None; // hand control back
                }
            }
            // a coordinator refuses a hello; a refusal while registered is
            // not its word (a peer on the robot's key)
            Message::Refused(r) if self.welcomed.is_none() => return Err(AgentError::Refused { id, reason: r.reason }),
            Message::Refused(r) => tracing::warn!("robot {id}: ignored a refusal while registered ({})", r.reason),
            Message::ResyncRequest => {
                self.tiles.sent.clear();
                let (tx, ty) = self.frame.tiles();
                self.tiles.dirty.extend((0..ty).flat_map(|y| (0..tx).map(move |x| (x, y))));
            }
            Message::ResyncSince(since) => self.tiles.resend_since(since),
            Message::CancelGoal(plan_id)
                if self.following.as_ref().is_some_and(|f| !f.solo && f.plan_id == plan_id) =>
            {
                self.following = None;
                self.feedback(send, plan_id, GoalStatus::Cleared, false);
            }
            Message::Goal(g) => match g.target {
                None => self.finished = true,
                Some(t) => self.take_goal(send, &g, CellPos::new(t.row, t.col)),
            },
            _ => {}
        }
        Ok(())
    }

    fn take_goal(&mut self, send: &mut Vec<Envelope>, g: &Goal, target: CellPos) {
        self.goals += 1;
        // the coordinator's path when it starts here and is a real path in
        // the frame (one king move a step), else A* on the own map
        let given: Vec<CellPos> = g.route.iter().map(|c| CellPos::new(c.row, c.col)).collect();
        let usable = given.first() == Some(&self.at) && is_path_in(&self.map, &given);
        // a plan beyond the frontier, when its route is usable and every
        // target lies in the frame; else the goal is driven to its target
        let inside = |c: &WireCell| c.row < self.map.height() && c.col < self.map.width();
        let plan = g.plan.as_ref().filter(|p| usable && p.targets.iter().all(inside));
        if let Some(p) = plan {
            let targets = p.targets.iter().map(|c| self.map.index(CellPos::new(c.row, c.col)) as u32).collect();
            let route = given.into_iter().skip(1).collect();
            self.following =
                Some(Following { plan_id: g.plan_id, target, route, solo: false, plan_targets: Some(targets) });
            return;
        }
        if g.plan.is_some() {
            tracing::warn!(
                "robot {}: goal {}'s plan is not usable here; driving to its target",
                self.config.id,
                g.plan_id
            );
        }
        let route = if usable { Some(given) } else { astar(&self.map, self.at, target).map(|(r, _)| r) };
        match route {
            Some(route) => {
                let route = route.into_iter().skip(1).collect();
                self.following = Some(Following { plan_id: g.plan_id, target, route, solo: false, plan_targets: None });
            }
            None => {
                self.following = None;
                let still = is_frontier_with(&self.map, target, self.config.plan.frontier.ignore_wall_holes);
                self.feedback(send, g.plan_id, GoalStatus::Unreachable, still);
            }
        }
    }

    /// Integrate a bridge's scan; whether it was usable.
    fn scan(&mut self, scan: &Scan) -> bool {
        let Some(cell) = integrate(&mut self.map, scan) else { return false };
        self.tiles.dirty.extend(tiles_around(&self.frame, cell.row, cell.col, self.range_cells));
        if cell != self.at {
            self.at = cell;
            self.path.push(cell);
        }
        if let Some(f) = self.following.as_mut() {
            // the robot drives: drop the route up to where it stands
            if let Some(k) = f.route.iter().position(|&c| c == cell) {
                f.route.drain(..=k);
            }
            self.scanned = true;
        }
        true
    }

    /// Registration, solo exploration, one move, the goal's end and the
    /// publication; whether the robot moved.
    fn tick(&mut self, send: &mut Vec<Envelope>, now: Instant) -> Result<bool, AgentError> {
        let (id, cfg) = (self.config.id, &self.config);
        if self.welcomed.is_none() && self.last_hello.is_none_or(|t| now - t >= duration_s(cfg.hello_every_s)) {
            let hello = Hello { name: cfg.name.clone(), frame: self.frame, at: wire(self.at), map_seq: self.tiles.seq };
            send.push(Envelope::new(id, Message::Hello(hello)));
            self.last_hello = Some(now);
        }
        let silent = now - self.last_heard > duration_s(cfg.solo_after_s);
        let never_welcomed = self.welcomed.is_none() && self.goals == 0;
        if silent && cfg.give_up_after_s > 0.0 && never_welcomed && now - self.started > duration_s(cfg.give_up_after_s)
        {
            return Err(AgentError::NoCoordinator(id));
        }
        if silent && self.welcomed.is_some() {
            tracing::warn!("robot {id}: coordinator silent, exploring alone");
            self.welcomed = None;
        }
        let has_worked = self.goals > 0 || self.welcomed.is_some() || self.solo_goals > 0;
        if self.truth.is_some() && silent && self.following.is_none() && has_worked {
            self.plan_alone();
        }
        let walked = self.path.len();
        let stepped = self.move_one(now) || std::mem::take(&mut self.scanned);
        let moved = self.path.len() > walked;
        if stepped {
            self.check_goal(send);
        }
        // publication, once a coordinator has registered this robot (tiles
        // sent before that would be dropped; until then they stay dirty)
        if self.welcomed.is_some() && now - self.last_flush >= duration_s(1.0 / self.config.publish_hz) {
            self.last_flush = now;
            self.tiles.flush(send, id, &self.map);
            self.pose_seq += 1;
            let mode = match &self.following {
                Some(f) if f.solo => RobotMode::Solo,
                Some(_) => RobotMode::Following,
                None => RobotMode::Idle,
            };
            send.push(Envelope::new(id, Message::Pose(self.pose(mode, self.pose_seq))));
        }
        Ok(moved)
    }

    /// The coordinator is silent: the nearest frontier, alone.
    fn plan_alone(&mut self) {
        let seed = p2x_core::rng::mix_seed(&[u64::from(self.config.id), self.solo_decisions]);
        self.solo_decisions += 1;
        match plan_robot(&self.map, self.at, &[], &self.blacklist, &mut Nearest, &self.config.plan, seed) {
            PlanOutcome::Goal(c) => {
                self.solo_goals += 1;
                let route = c.route.into_iter().skip(1).collect();
                self.following =
                    Some(Following { plan_id: 0, target: c.target, route, solo: true, plan_targets: None });
            }
            PlanOutcome::NoPath(t) => self.blacklist.push(BlacklistDisc { centre: t, radius_cells: 3.0 }),
            PlanOutcome::Done => {
                tracing::warn!("robot {}: nothing left to explore alone and no coordinator; stopping", self.config.id);
                self.gave_up = true;
            }
        }
    }

    /// A simulated robot's move along its route, when one is due, and the
    /// scan from the new cell; whether it stepped.
    fn move_one(&mut self, now: Instant) -> bool {
        let Some(truth) = self.truth else { return false };
        let Some(f) = self.following.as_mut().filter(|_| now >= self.next_step) else { return false };
        if self.config.step_hz > 0.0 {
            let pace = duration_s(1.0 / self.config.step_hz);
            self.next_step = self.next_step.max(now.checked_sub(Duration::from_millis(50)).unwrap_or(now)) + pace;
        }
        // a plan's next cell only once this robot's map shows it free
        let free = |c: &CellPos| self.map.get(*c) == Some(Cell::Free);
        let may_step = f.plan_targets.is_none() || f.route.front().is_some_and(free);
        let next = if may_step { f.route.pop_front() } else { None };
        if let Some(next) = next {
            self.at = next;
            self.path.push(next);
            // the scan may reveal obstacles only: always look at its tiles
            self.lidar.scan(truth, &mut self.map, next);
            self.tiles.dirty.extend(tiles_around(&self.frame, next.row, next.col, self.range_cells));
        }
        true
    }

    /// End the goal when its target is seen or reached, with feedback for a
    /// coordinator's goal.
    fn check_goal(&mut self, send: &mut Vec<Envelope>) {
        let Some(f) = self.following.as_ref() else { return };
        // a target this robot has not seen yet (another robot saw it) stays a goal
        let seen = self.map.get(f.target).is_some_and(|c| c != Cell::Unknown);
        let frontier = is_frontier_with(&self.map, f.target, self.config.plan.frontier.ignore_wall_holes);
        let status = if let Some(targets) = &f.plan_targets {
            // a plan: its targets seen, its viewpoint reached, or its next
            // cell not (yet) free on this robot's map
            match f.route.front().map(|&c| self.map.get(c)) {
                _ if targets_seen(&self.map, targets) => GoalStatus::Seen,
                None => GoalStatus::Reached,
                Some(Some(Cell::Free)) => return,
                Some(Some(Cell::Unknown)) => GoalStatus::Unknown,
                Some(_) => GoalStatus::Blocked,
            }
        } else if seen && !frontier {
            GoalStatus::Cleared
        } else if f.route.is_empty() {
            GoalStatus::Reached
        } else {
            return;
        };
        match self.following.take() {
            Some(f) if !f.solo => self.feedback(send, f.plan_id, status, frontier),
            _ if status == GoalStatus::Reached => {
                self.blacklist.push(BlacklistDisc { centre: self.at, radius_cells: 3.0 });
            }
            _ => {}
        }
    }

    /// Flush, then report how goal `plan_id` ended; the feedback names the
    /// last tile sent, so the coordinator merges the tiles before it plans.
    fn feedback(&mut self, send: &mut Vec<Envelope>, plan_id: u64, status: GoalStatus, still_frontier: bool) {
        let id = self.config.id;
        self.tiles.flush(send, id, &self.map);
        let fb = Feedback { plan_id, status, at: wire(self.at), still_frontier, map_seq: self.tiles.seq };
        send.push(Envelope::new(id, Message::Feedback(fb)));
    }
}

/// Whether `route` stays inside `map` and moves one cell (a king move) a
/// step: a route from the wire is followed only then.
pub(crate) fn is_path_in(map: &Grid, route: &[CellPos]) -> bool {
    let inside = |c: &CellPos| c.row < map.height() && c.col < map.width();
    route.iter().all(inside)
        && route.windows(2).all(|w| w[0].row.abs_diff(w[1].row) <= 1 && w[0].col.abs_diff(w[1].col) <= 1)
}

/// Integrate a scan; the sensor's cell, `None` when it is outside the map.
pub(crate) fn integrate(map: &mut Grid, scan: &Scan) -> Option<CellPos> {
    let range = p2x_core::grid::scan::RangeScan {
        sensor: p2x_core::grid::frames::pose(scan.x_m, scan.y_m, scan.yaw_rad),
        angle_min_rad: scan.angle_min_rad,
        angle_increment_rad: scan.angle_increment_rad,
        range_max_m: scan.range_max_m,
        ranges_m: &scan.ranges_m,
    };
    p2x_core::grid::scan::integrate_scan(map, &range)
}

/// What the robot publishes of its map: tiles changed since they were last
/// sent, numbered in order.
#[derive(Default)]
struct TileLog {
    /// Tiles that may have changed.
    dirty: BTreeSet<(u32, u32)>,
    /// What was last sent of each tile, and under which sequence number.
    sent: HashMap<(u32, u32), (Vec<u8>, u64)>,
    /// Sequence number of the last tile sent.
    seq: u64,
}

impl TileLog {
    /// Every dirty tile that differs from what was last sent of it, one
    /// message each with increasing sequence numbers.
    fn flush(&mut self, send: &mut Vec<Envelope>, id: RobotId, map: &Grid) {
        for key in std::mem::take(&mut self.dirty) {
            let packed = pack_tile(map, key.0, key.1);
            if self.sent.get(&key).is_some_and(|(last, _)| *last == packed) {
                continue;
            }
            self.seq += 1;
            let tile = MapTile { seq: self.seq, tx: key.0, ty: key.1, packed: packed.clone().into() };
            send.push(Envelope::new(id, Message::MapTile(tile)));
            self.sent.insert(key, (packed, self.seq));
        }
    }

    /// Send again only what the coordinator may not have: the tiles last
    /// sent after `since`.
    fn resend_since(&mut self, since: u64) {
        let again: Vec<(u32, u32)> = self.sent.iter().filter(|(_, (_, seq))| *seq > since).map(|(k, _)| *k).collect();
        for key in again {
            self.sent.remove(&key);
            self.dirty.insert(key);
        }
    }
}

#[cfg(test)]
#[path = "plan_tests.rs"]
mod plan_tests;
#[cfg(test)]
#[path = "machine_tests.rs"]
mod tests;
