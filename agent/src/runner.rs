//! The agent loop. Single-threaded and event-driven: it drains its inboxes,
//! moves one cell per step (paced by `step_hz`), scans after every move,
//! flushes changed tiles (and its pose) at `publish_hz` and always before
//! feedback, so the coordinator plans on what the robot has seen.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use p2x_protocol::validate::duration_s;

use p2x_core::fleet::{plan_robot, PlanOutcome, PlanParams};
use p2x_core::frontier::is_frontier_with;
use p2x_core::nav::{astar, path_length_m};
use p2x_core::strategy::{BlacklistDisc, Nearest};
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::{Bus, BusError, Listen, Route};
use p2x_protocol::msg::*;
use p2x_sim::lidar::{Lidar, LidarConfig};
use p2x_sim::mission::blank_like;

use crate::tiles::{frame_of, pack_tile, tiles_around};

/// Agent settings.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// Robot id (unique in the fleet).
    pub id: RobotId,
    /// Name shown by the coordinator.
    pub name: String,
    /// The simulated sensor.
    pub lidar: LidarConfig,
    /// Moves per second (0 = as fast as possible).
    pub step_hz: f64,
    /// Tile and pose publications per second.
    pub publish_hz: f64,
    /// Explore alone after this long without a word from the coordinator (s).
    pub solo_after_s: f64,
    /// Repeat `Hello` this often until welcomed (s).
    pub hello_every_s: f64,
    /// Give up after this long without ever being welcomed (s); 0 = never.
    pub give_up_after_s: f64,
    /// Planning settings of solo exploration.
    pub plan: PlanParams,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            id: 1,
            name: "robot".into(),
            lidar: LidarConfig::default(),
            step_hz: 0.0,
            publish_hz: 10.0,
            solo_after_s: 3.0,
            hello_every_s: 0.25,
            give_up_after_s: 30.0,
            plan: PlanParams::default(),
        }
    }
}

/// Why an agent stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The coordinator refused the robot.
    #[error("the coordinator refused robot {id}: {reason}")]
    Refused {
        /// Robot id.
        id: RobotId,
        /// Its reason.
        reason: String,
    },
    /// Nobody answered.
    #[error("no coordinator answered robot {0}'s hello")]
    NoCoordinator(RobotId),
    /// The robot's bridge sent no usable scan.
    #[error("no scan arrived from robot {0}'s sensor bridge")]
    NoScan(RobotId),
    /// The coordinator speaks another protocol version.
    #[error("the coordinator speaks protocol version {0}, this agent speaks {1}")]
    Version(u16, u16),
    /// The start is not a free cell.
    #[error("start ({0}, {1}) is not a free cell of the world")]
    BadStart(u32, u32),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// What the agent did.
#[derive(Debug, Clone)]
pub struct AgentReport {
    /// Cells it occupied, in order.
    pub path: Vec<CellPos>,
    /// Path length (m).
    pub path_m: f64,
    /// Coordinator goals followed.
    pub goals: usize,
    /// Goals it chose alone.
    pub solo_goals: usize,
    /// Map tile messages sent.
    pub tiles_sent: u64,
    /// Its final local map.
    pub map: Grid,
    /// Whether the coordinator declared exploration finished.
    pub finished: bool,
}

struct Following {
    plan_id: u64,
    target: CellPos,
    route: VecDeque<CellPos>,
    solo: bool,
}

fn wire(p: CellPos) -> WireCell {
    WireCell { row: p.row, col: p.col }
}

/// Where an agent's observations come from.
pub enum Sensing<'a> {
    /// The simulator: a LiDAR on the ground truth; the agent drives the robot
    /// along its goals' routes, one cell per step.
    Simulated {
        /// Ground truth.
        truth: &'a Grid,
        /// Start cell.
        start: CellPos,
    },
    /// A real robot (or a simulator bridge) publishing [`Scan`]s on its
    /// sensor route; the robot drives itself along the goals' routes (it
    /// reads them from its downlink) and the agent maps, publishes and
    /// reports. `frame` is a grid of the fleet's frame (its cells are ignored).
    Bridge {
        /// The map frame.
        frame: &'a Grid,
    },
}

/// Run one simulated robot on `truth` from `start` until the coordinator
/// declares exploration finished or `shutdown` is set.
pub fn run_agent(
    bus: &dyn Bus,
    config: &AgentConfig,
    truth: &Grid,
    start: CellPos,
    shutdown: &AtomicBool,
) -> Result<AgentReport, AgentError> {
    run_with(bus, config, Sensing::Simulated { truth, start }, shutdown)
}

/// Run an agent with the given sensing until the coordinator declares
/// exploration finished or `shutdown` is set.
pub fn run_with(
    bus: &dyn Bus,
    config: &AgentConfig,
    sensing: Sensing<'_>,
    shutdown: &AtomicBool,
) -> Result<AgentReport, AgentError> {
    let id = config.id;
    let template = match &sensing {
        Sensing::Simulated { truth, start } => {
            if truth.get(*start) != Some(p2x_core::Cell::Free) {
                return Err(AgentError::BadStart(start.row, start.col));
            }
            *truth
        }
        Sensing::Bridge { frame } => *frame,
    };
    let lidar = Lidar::new(config.lidar, template.resolution_m());
    let range_cells = (config.lidar.range_m / template.resolution_m()).ceil() as u32 + 1;
    let mut map = blank_like(template);
    let frame = frame_of(&map);
    let downlink = bus.listen(Listen::Downlink(id))?;
    let status = bus.listen(Listen::Status)?;
    let scans = match &sensing {
        Sensing::Bridge { .. } => Some(bus.listen(Listen::Sensor(id))?),
        Sensing::Simulated { .. } => None,
    };
    let _presence = bus.announce(id)?;
    let mut at = match &sensing {
        Sensing::Simulated { truth, start } => {
            lidar.scan(truth, &mut map, *start);
            *start
        }
        Sensing::Bridge { .. } => first_scan(scans.as_ref(), &mut map, config, shutdown)?,
    };
    let mut path = vec![at];
    let mut out = Outbox {
        bus,
        id,
        dirty: tiles_around(&frame, at.row, at.col, range_cells).collect(),
        sent: HashMap::new(),
        seq: 0,
    };
    let mut pose_seq = 0u64;
    let t0 = Instant::now();
    let mut welcomed: Option<u64> = None; // coordinator instance
    let mut welcomed_at = t0;
    let mut last_heard = t0;
    let mut last_hello: Option<Instant> = None;
    let mut last_flush = t0;
    let mut next_step = t0;
    let mut following: Option<Following> = None;
    let mut blacklist: Vec<BlacklistDisc> = Vec::new();
    let (mut goals, mut solo_goals, mut solo_decisions) = (0usize, 0usize, 0u64);
    let mut finished = false;
    let hello = |bus: &dyn Bus, at: CellPos| {
        let msg = Hello { name: config.name.clone(), frame, at: wire(at) };
        bus.send(Route::Uplink(id), &Envelope::new(id, Message::Hello(msg)))
    };
    while !shutdown.load(Ordering::Relaxed) && !finished {
        let now = Instant::now();
        // 1. messages
        while let Ok(e) = status.try_recv() {
            match e.message {
                Message::Status(s) => {
                    last_heard = now;
                    if s.finished {
                        finished = true; // in case the final goal was missed
                    }
                    let listed = s.robots.iter().any(|r| r.robot == id);
                    let settled = now - welcomed_at > Duration::from_secs(1);
                    if !listed && (welcomed != Some(s.coordinator) || settled) {
                        // a coordinator that does not know us (new, restarted,
                        // or it dropped us): register again
                        if welcomed.is_some() {
                            tracing::warn!(
                                "robot {id}: the coordinator no longer lists this robot; saying hello again"
                            );
                        }
                        welcomed = None;
                    }
                }
                Message::Stopping(s) => {
                    tracing::warn!("robot {id}: coordinator {:x} is stopping", s.coordinator);
                    welcomed = None;
                    last_heard = now.checked_sub(duration_s(config.solo_after_s)).unwrap_or(last_heard);
                }
                _ => {}
            }
        }
        while let Ok(e) = downlink.try_recv() {
            last_heard = now;
            match e.message {
                Message::Welcome(w) => {
                    if welcomed != Some(w.coordinator) {
                        tracing::info!("robot {id}: welcomed by coordinator {:x}", w.coordinator);
                    }
                    welcomed = Some(w.coordinator);
                    welcomed_at = now;
                    if following.as_ref().is_some_and(|f| f.solo) {
                        following = None; // hand control back
                    }
                }
                // a coordinator refuses a hello; a refusal while registered
                // is not its word (a peer on the robot's key)
                Message::Refused(r) if welcomed.is_none() => return Err(AgentError::Refused { id, reason: r.reason }),
                Message::Refused(r) => {
                    tracing::warn!("robot {id}: ignored a refusal while registered ({})", r.reason);
                }
                Message::ResyncRequest => {
                    out.sent.clear();
                    let (tx, ty) = frame.tiles();
                    out.dirty.extend((0..ty).flat_map(|y| (0..tx).map(move |x| (x, y))));
                }
                Message::ResyncSince(since) => {
                    // only the tiles the coordinator may not have: last sent after `since`
                    let again: Vec<(u32, u32)> =
                        out.sent.iter().filter(|(_, (_, seq))| *seq > since).map(|(k, _)| *k).collect();
                    for key in again {
                        out.sent.remove(&key);
                        out.dirty.insert(key);
                    }
                }
                Message::CancelGoal(plan_id) if following.as_ref().is_some_and(|f| !f.solo && f.plan_id == plan_id) => {
                    following = None;
                    out.feedback(&map, plan_id, GoalStatus::Cleared, at, false)?;
                }
                Message::Goal(g) => match g.target {
                    None => finished = true,
                    Some(t) => {
                        let target = CellPos::new(t.row, t.col);
                        goals += 1;
                        // the coordinator's path when it starts here and is a real
                        // path in the frame (one king move a step), else A* on the own map
                        let given: Vec<CellPos> = g.route.iter().map(|c| CellPos::new(c.row, c.col)).collect();
                        let route = if given.first() == Some(&at) && is_path_in(&map, &given) {
                            Some(given)
                        } else {
                            astar(&map, at, target).map(|(r, _)| r)
                        };
                        match route {
                            Some(route) => {
                                following = Some(Following {
                                    plan_id: g.plan_id,
                                    target,
                                    route: route.into_iter().skip(1).collect(),
                                    solo: false,
                                });
                            }
                            None => {
                                following = None;
                                let still = is_frontier_with(&map, target, config.plan.frontier.ignore_wall_holes);
                                out.feedback(&map, g.plan_id, GoalStatus::Unreachable, at, still)?;
                            }
                        }
                    }
                },
                _ => {}
            }
        }
        // another version's coordinator ends an unregistered agent; once
        // registered, its own coordinator speaks this version
        if let Some(&(_, v)) = bus.take_version_mismatches().first().filter(|_| welcomed.is_none()) {
            return Err(AgentError::Version(v, p2x_protocol::PROTOCOL_VERSION));
        }
        // 2. registration, and solo exploration while the coordinator is silent
        if welcomed.is_none() && last_hello.is_none_or(|t| now - t >= duration_s(config.hello_every_s)) {
            hello(bus, at)?;
            last_hello = Some(now);
        }
        let silent = now - last_heard > duration_s(config.solo_after_s);
        if silent
            && config.give_up_after_s > 0.0
            && welcomed.is_none()
            && goals == 0
            && now - t0 > duration_s(config.give_up_after_s)
        {
            return Err(AgentError::NoCoordinator(id));
        }
        if silent && welcomed.is_some() {
            tracing::warn!("robot {id}: coordinator silent, exploring alone");
            welcomed = None;
        }
        let drives = matches!(sensing, Sensing::Simulated { .. });
        if drives && silent && following.is_none() && (goals > 0 || welcomed.is_some() || solo_goals > 0) {
            let seed = p2x_core::rng::mix_seed(&[u64::from(id), solo_decisions]);
            solo_decisions += 1;
            match plan_robot(&map, at, &[], &blacklist, &mut Nearest, &config.plan, seed) {
                PlanOutcome::Goal(c) => {
                    solo_goals += 1;
                    following = Some(Following {
                        plan_id: 0,
                        target: c.target,
                        route: c.route.into_iter().skip(1).collect(),
                        solo: true,
                    });
                }
                PlanOutcome::NoPath(t) => blacklist.push(BlacklistDisc { centre: t, radius_cells: 3.0 }),
                PlanOutcome::Done => {
                    tracing::warn!("robot {id}: nothing left to explore alone and no coordinator; stopping");
                    break;
                }
            }
        }
        // 3. one move along the route (simulated), or what the robot's scans say
        let mut moved = false;
        let mut stepped = false;
        match (&sensing, scans.as_ref()) {
            (Sensing::Simulated { truth, .. }, _) => {
                if let Some(f) = following.as_mut().filter(|_| now >= next_step) {
                    stepped = true;
                    if config.step_hz > 0.0 {
                        next_step = next_step.max(now - Duration::from_millis(50)) + duration_s(1.0 / config.step_hz);
                    }
                    if let Some(next) = f.route.pop_front() {
                        at = next;
                        path.push(next);
                        moved = true;
                        // the scan may reveal obstacles only: always look at its tiles
                        lidar.scan(truth, &mut map, at);
                        out.dirty.extend(tiles_around(&frame, at.row, at.col, range_cells));
                    }
                }
            }
            (Sensing::Bridge { .. }, Some(inbox)) => {
                while let Ok(e) = inbox.try_recv() {
                    let Message::Scan(scan) = e.message else { continue };
                    let Some(cell) = integrate(&mut map, &scan) else { continue };
                    out.dirty.extend(tiles_around(&frame, cell.row, cell.col, range_cells));
                    if cell != at {
                        at = cell;
                        path.push(cell);
                    }
                    moved = true;
                    stepped = following.is_some();
                    if let Some(f) = following.as_mut() {
                        // the robot drives: drop the route up to where it stands
                        if let Some(k) = f.route.iter().position(|&c| c == at) {
                            f.route.drain(..=k);
                        }
                    }
                }
            }
            (Sensing::Bridge { .. }, None) => {}
        }
        if let Some(f) = following.as_mut().filter(|_| stepped) {
            // a target this robot has not seen yet (another robot saw it) stays a goal
            let seen = map.get(f.target).is_some_and(|c| c != p2x_core::Cell::Unknown);
            let frontier = is_frontier_with(&map, f.target, config.plan.frontier.ignore_wall_holes);
            let status = if seen && !frontier {
                Some(GoalStatus::Cleared)
            } else if f.route.is_empty() {
                Some(GoalStatus::Reached)
            } else {
                None
            };
            if let Some(st) = status {
                let done = following.take();
                if let Some(f) = done.filter(|f| !f.solo) {
                    out.feedback(&map, f.plan_id, st, at, frontier)?;
                } else if st == GoalStatus::Reached {
                    blacklist.push(BlacklistDisc { centre: at, radius_cells: 3.0 });
                }
            }
        }
        // 4. publication, once a coordinator has registered this robot (tiles
        // sent before that would be dropped; until then they stay dirty)
        if welcomed.is_some() && now - last_flush >= duration_s(1.0 / config.publish_hz) {
            last_flush = now;
            out.flush(&map)?;
            pose_seq += 1;
            let mode = match &following {
                Some(f) if f.solo => RobotMode::Solo,
                Some(_) => RobotMode::Following,
                None => RobotMode::Idle,
            };
            let pose = Pose {
                seq: pose_seq,
                at: wire(at),
                yaw_rad: 0.0,
                path_m: path_length_m(&path, map.resolution_m()),
                mode,
                map_seq: out.seq,
            };
            bus.send(Route::Uplink(id), &Envelope::new(id, Message::Pose(pose)))?;
        }
        if !moved {
            std::thread::sleep(Duration::from_micros(if following.is_some() { 200 } else { 2000 }));
        }
    }
    out.flush(&map)?;
    let last = Pose {
        seq: pose_seq + 1,
        at: wire(at),
        yaw_rad: 0.0,
        path_m: path_length_m(&path, map.resolution_m()),
        mode: RobotMode::Finished,
        map_seq: out.seq,
    };
    bus.send(Route::Uplink(id), &Envelope::new(id, Message::Pose(last)))?;
    let _ = bus.send(Route::Uplink(id), &Envelope::new(id, Message::Bye));
    let res = map.resolution_m();
    Ok(AgentReport { path_m: path_length_m(&path, res), path, goals, solo_goals, tiles_sent: out.seq, map, finished })
}

/// Whether `route` stays inside `map` and moves one cell (a king move) a
/// step: a route from the wire is followed only then.
fn is_path_in(map: &Grid, route: &[CellPos]) -> bool {
    let inside = |c: &CellPos| c.row < map.height() && c.col < map.width();
    route.iter().all(inside)
        && route.windows(2).all(|w| w[0].row.abs_diff(w[1].row) <= 1 && w[0].col.abs_diff(w[1].col) <= 1)
}

/// Integrate a scan; the sensor's cell, `None` when it is outside the map.
fn integrate(map: &mut Grid, scan: &Scan) -> Option<CellPos> {
    let range = p2x_core::scan::RangeScan {
        x_m: scan.x_m,
        y_m: scan.y_m,
        yaw_rad: scan.yaw_rad,
        angle_min_rad: scan.angle_min_rad,
        angle_increment_rad: scan.angle_increment_rad,
        range_max_m: scan.range_max_m,
        ranges_m: &scan.ranges_m,
    };
    p2x_core::scan::integrate_scan(map, &range)
}

/// Wait for the bridge's first scan (the robot's start).
fn first_scan(
    inbox: Option<&p2x_protocol::bus::Inbox>,
    map: &mut Grid,
    config: &AgentConfig,
    shutdown: &AtomicBool,
) -> Result<CellPos, AgentError> {
    let t0 = Instant::now();
    while !shutdown.load(Ordering::Relaxed) {
        if config.give_up_after_s > 0.0 && t0.elapsed() > duration_s(config.give_up_after_s) {
            break;
        }
        let Some(Ok(e)) = inbox.map(|i| i.recv_timeout(Duration::from_millis(50))) else { continue };
        if let Message::Scan(scan) = e.message {
            if let Some(cell) = integrate(map, &scan) {
                return Ok(cell);
            }
            tracing::warn!("robot {}: scan pose ({:.2}, {:.2}) m is outside the map", config.id, scan.x_m, scan.y_m);
        }
    }
    Err(AgentError::NoScan(config.id))
}

/// What the robot publishes of its map: tiles changed since they were last
/// sent, numbered in order.
struct Outbox<'b> {
    bus: &'b dyn Bus,
    id: RobotId,
    /// Tiles that may have changed.
    dirty: BTreeSet<(u32, u32)>,
    /// What was last sent of each tile, and under which sequence number.
    sent: HashMap<(u32, u32), (Vec<u8>, u64)>,
    /// Sequence number of the last tile sent.
    seq: u64,
}

impl Outbox<'_> {
    /// Send every dirty tile that differs from what was last sent of it (one
    /// message each, increasing sequence numbers).
    fn flush(&mut self, map: &Grid) -> Result<(), BusError> {
        for key in std::mem::take(&mut self.dirty) {
            let packed = pack_tile(map, key.0, key.1);
            if self.sent.get(&key).is_some_and(|(last, _)| *last == packed) {
                continue;
            }
            self.seq += 1;
            let tile = MapTile { seq: self.seq, tx: key.0, ty: key.1, packed: packed.clone() };
            self.bus.send(Route::Uplink(self.id), &Envelope::new(self.id, Message::MapTile(tile)))?;
            self.sent.insert(key, (packed, self.seq));
        }
        Ok(())
    }

    /// Flush, then report how goal `plan_id` ended; the feedback names the
    /// last tile sent, so the coordinator merges the tiles before it plans.
    fn feedback(
        &mut self,
        map: &Grid,
        plan_id: u64,
        status: GoalStatus,
        at: CellPos,
        still_frontier: bool,
    ) -> Result<(), BusError> {
        self.flush(map)?;
        let fb = Feedback { plan_id, status, at: wire(at), still_frontier, map_seq: self.seq };
        self.bus.send(Route::Uplink(self.id), &Envelope::new(self.id, Message::Feedback(fb)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_protocol::bus::memory::MemoryBus;

    #[test]
    fn a_coordinator_of_another_protocol_version_is_a_clear_error() {
        let truth = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
        let bus = MemoryBus::new();
        let stop = AtomicBool::new(false);
        let err = std::thread::scope(|s| {
            let agent = s.spawn(|| run_agent(&bus, &AgentConfig::default(), &truth, CellPos::new(1, 2), &stop));
            let mut newer = Envelope::new(1, Message::Bye);
            newer.version = p2x_protocol::PROTOCOL_VERSION + 1;
            let bytes = p2x_protocol::codec::encode(&newer).unwrap();
            let t0 = Instant::now();
            while !agent.is_finished() && t0.elapsed() < Duration::from_secs(5) {
                bus.inject_raw(Route::Downlink(1), &bytes);
                std::thread::sleep(Duration::from_millis(20));
            }
            stop.store(true, Ordering::Relaxed);
            agent.join().unwrap().unwrap_err()
        });
        assert!(matches!(err, AgentError::Version(v, _) if v == p2x_protocol::PROTOCOL_VERSION + 1), "{err}");
        assert!(err.to_string().contains("protocol version"));
    }

    #[test]
    fn routes_from_the_wire_are_followed_only_inside_the_map_one_step_at_a_time() {
        let map = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
        let c = CellPos::new;
        assert!(is_path_in(&map, &[c(1, 1), c(1, 2), c(1, 3)]));
        assert!(!is_path_in(&map, &[c(1, 1), c(1, 3)]), "a jump");
        assert!(!is_path_in(&map, &[c(1, 1), c(u32::MAX, u32::MAX)]), "outside the map");
    }

    #[test]
    fn a_start_inside_a_wall_is_refused() {
        let truth = Grid::from_ascii("###\n#.#\n###", 0.2).unwrap();
        let bus = MemoryBus::new();
        let r = run_agent(&bus, &AgentConfig::default(), &truth, CellPos::new(0, 0), &AtomicBool::new(false));
        assert!(matches!(r, Err(AgentError::BadStart(0, 0))));
    }
}
