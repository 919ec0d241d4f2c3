//! The coordinator daemon: robot registry, merged global grid, planning
//! cycle and fleet assignment, over any [`p2x_protocol::bus::Bus`].
//!
//! - Registry: a robot joins with `Hello` (a frame or version mismatch is
//!   refused with the reason) and leaves with `Bye`, when its liveliness
//!   token disappears (Zenoh), or after `silence_timeout_s` without a
//!   message. Its goal claim is then released and the others replan.
//! - Merge: tiles are joined cell by cell (`p2x_core::grid::merge`: occupied >
//!   free > unknown), so arrival order does not matter. Per-robot sequence
//!   numbers count lost and out-of-order tiles; a gap that stays open asks
//!   the robot for a resync.
//! - Planning: a robot that reports its goal done (feedback) is planned as
//!   soon as the merged map holds every tile it sent before the feedback;
//!   a timer cycle (frontiers, segmentation, goal checks) also replans
//!   robots whose goal another robot has cleared. A planning pass computes
//!   once what every robot planned in it shares: the frontier, the path-cost
//!   cache and, for the predictive strategies, one prediction of the merged
//!   map around every frontier cluster on the fleet's one model session
//!   (and for `p2` one segmentation and room graph of it). Each robot is
//!   then planned from its own pose with [`p2x_core::fleet::plan_robot_in`],
//!   the other robots' goals claimed; its goal carries the room its choice
//!   used.
//! - Hostile input: the bus has already dropped what does not decode, breaks
//!   a bound or names another robot than its key; the coordinator drops (and
//!   counts per cause in `drops`) messages of unregistered robots, cells
//!   outside the frame, sequence numbers far beyond the robot's, and tiles
//!   of a wrong size. A hello from a robot with a goal (it restarted) cancels
//!   the goal.

mod assign;
mod crowd;
mod cycle;
mod pass;
mod registry;
mod report;
mod rooms;
mod run;
mod state;
mod step;
mod view;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::error::Result;
use p2x_core::explore::registry::StrategyKind;
use p2x_core::fleet::{plan_robot_in, PlanOutcome, SharedPass};
use p2x_core::frontier::clusters::FrontierClusters;
use p2x_core::nav::paircost::PathCostCache;
use p2x_core::plan::{in_discs, BlacklistDisc, PlanContext};
use p2x_core::predict::Prediction;
use p2x_core::tsp::SolverOptions;
use p2x_core::{Cell, CellPos, Grid};
use p2x_protocol::bus::Route;
use p2x_protocol::codec::LogLimit;
use p2x_protocol::msg::*;
use pass::MapDerived;
pub use rooms::{BlockCells, MapUpdate, ObservedRooms, RoomSegmenter, SegmentRequest};

pub use registry::RobotEntry;
pub use report::{CoordinatorConfig, CoordinatorReport, Replans, RobotSummary};
pub use run::{run_coordinator, run_coordinator_observed};
pub use step::{Event, Outputs};
pub use view::{RobotView, ViewFrame};

/// Messages a step sends, in order, with their routes.
type Outbox = Vec<(Route, Envelope)>;

/// The coordinator's state between events.
pub struct Coordinator {
    config: CoordinatorConfig,
    instance: u64,
    merged: Option<Grid>,
    /// The frontier, its clusters and the free components of the merged map.
    derived: MapDerived,
    /// The robot a pass decided for last: a pass with a budget starts after it.
    plan_after: RobotId,
    /// The map to segment apart, for the next outputs.
    segment: Option<SegmentRequest>,
    /// A segmentation asked for has not come back.
    segmenting: bool,
    /// The rooms segmented inline (without `segment_apart`).
    inline_rooms: RoomSegmenter,
    /// Path costs between frontier representatives, refreshed at each pass.
    costs: PathCostCache,
    frame: Option<MapFrame>,
    robots: BTreeMap<RobotId, RobotEntry>,
    departed: Vec<RobotSummary>,
    blacklist: Vec<BlacklistDisc>,
    next_plan_id: u64,
    changed: bool,
    finished: bool,
    last_frontiers: u32,
    open_rooms: u32,
    last_stages: Vec<StageTime>,
    report: CoordinatorReport,
    started: Instant,
    joined: usize,
    /// Whether the expected fleet has assembled (or the wait for it is
    /// over): planning waits until then.
    assembled: bool,
    /// Robots refused for another protocol version, and when.
    refused: BTreeMap<RobotId, Instant>,
    /// Robots whose liveliness token went, and when: they leave after
    /// [`step::TOKEN_GRACE`] unless their bye comes first.
    token_gone: BTreeMap<RobotId, Instant>,
    /// Room per cell from the last cycle's segmentation of the merged map.
    rooms: Option<Vec<u32>>,
    /// Rate limit of the drop log lines.
    log: LogLimit,
    /// The fleet's one model session (every robot's strategy uses it too),
    /// set up at the first hello; `None` for strategies without prediction.
    prediction: Option<Prediction>,
    /// The last viewpoint split's shares ([`SharedPass::targets`]), which
    /// the next pass keeps unless a new split is much shorter. They name
    /// robots by their place in id order: one joining or leaving shifts
    /// them, and the makespan check then replaces shares that no longer fit.
    last_owner: Option<Vec<u8>>,
    /// Whether `share_model` has run.
    fleet_ready: bool,
    /// When the timers of [`Coordinator::step`] last fired.
    timers: step::Timers,
    /// What the live views need beyond the state (`None` until watched).
    view: Option<view::ViewLog>,
}

/// A pass decides its `nearest` robots together (one field from every open
/// cluster, `crowd.rs`) when at least this many wait for a goal; fewer are
/// decided one by one, each search from its robot ending at its nearest
/// clusters, which costs less than a field from every cluster (`p2x
/// loadtest`: 100 agents, goal latency p99 11.8 against 22.3 ms; 1,000
/// agents, 11.3 s against 0.9–1.2 s).
const CROWD_MIN: usize = 16;

/// Tile sequence numbers (and reported map sequence numbers) further than
/// this ahead of the highest one seen are dropped: no robot sends a million
/// tiles between two messages, and a forged number would count them lost.
const SEQ_WINDOW: u64 = 1 << 20;

fn cell(w: WireCell) -> CellPos {
    CellPos::new(w.row, w.col)
}

fn wire(p: CellPos) -> WireCell {
    WireCell { row: p.row, col: p.col }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

impl Coordinator {
    /// The merged map so far (`None` before the first tile).
    pub fn merged(&self) -> Option<&Grid> {
        self.merged.as_ref()
    }

    /// A coordinator with no robots yet, started at `now`; `instance` tells
    /// restarts apart.
    pub fn new(config: CoordinatorConfig, instance: u64, now: Instant) -> Self {
        let search_threads = config.options.search_threads;
        Self {
            config,
            instance,
            merged: None,
            derived: MapDerived::default(),
            plan_after: 0,
            segment: None,
            segmenting: false,
            inline_rooms: RoomSegmenter::default(),
            costs: PathCostCache::with_threads(search_threads),
            frame: None,
            robots: BTreeMap::new(),
            departed: Vec::new(),
            blacklist: Vec::new(),
            next_plan_id: 1,
            changed: false,
            finished: false,
            last_frontiers: 0,
            open_rooms: 0,
            last_stages: Vec::new(),
            started: now,
            timers: step::Timers::new(now),
            joined: 0,
            assembled: false,
            refused: BTreeMap::new(),
            token_gone: BTreeMap::new(),
            rooms: None,
            log: LogLimit::default(),
            prediction: None,
            last_owner: None,
            fleet_ready: false,
            view: None,
            report: CoordinatorReport {
                finished: false,
                robots: vec![],
                cycles: 0,
                cycle_ms: vec![],
                stage_ms: BTreeMap::new(),
                pass_ms: vec![],
                decision_ms: vec![],
                pass_prediction_ms: vec![],
                prediction_windows: (0, 0),
                goal_latency_ms: vec![],
                replans: Replans::default(),
                tiles: 0,
                lost_tiles: 0,
                resynced_tiles: 0,
                out_of_order_tiles: 0,
                dropped_messages: 0,
                drops: BTreeMap::new(),
                left_reasons: BTreeMap::new(),
                messages: 0,
                wall_s: 0.0,
                merged: None,
            },
        }
    }

    /// Count a message dropped for `cause`, with a rate-limited log line.
    fn drop_message(&mut self, cause: &'static str, line: impl FnOnce() -> String) {
        *self.report.drops.entry(cause.to_string()).or_default() += 1;
        self.log.warn(cause, line);
    }

    /// Drop a message (`what`) of a robot that is not registered: counted as
    /// `after_leaving` when the robot has left (a message it sent before its
    /// bye, or before its liveliness token went, arriving late), else as
    /// `unregistered`.
    fn drop_unregistered(&mut self, id: RobotId, what: &str) {
        if self.departed.iter().any(|d| d.robot == id) {
            self.drop_message("after_leaving", || format!("dropped a {what} of robot {id}: it has left"));
        } else {
            self.drop_message("unregistered", || format!("dropped a {what} of robot {id}: it has not said hello"));
        }
    }

    /// Whether a message of robot `id` that puts it on `at` and says its map
    /// reached `map_seq` may be acted on: the robot is registered, the cell
    /// is in the frame and the sequence number in the window. Otherwise the
    /// message is dropped and counted.
    fn plausible(&mut self, id: RobotId, at: WireCell, map_seq: u64) -> bool {
        let Some(r) = self.robots.get(&id) else {
            self.drop_unregistered(id, "message");
            return false;
        };
        let top = r.highest_seq();
        if !self.frame.is_some_and(|f| at.row < f.height && at.col < f.width) {
            self.drop_message("out_of_frame", || {
                format!("robot {id}: dropped a pose ({}, {}) outside the map frame", at.row, at.col)
            });
            return false;
        }
        if map_seq > top.saturating_add(SEQ_WINDOW) {
            self.drop_message("seq_window", || format!("robot {id}: dropped map sequence {map_seq}, far beyond {top}"));
            return false;
        }
        true
    }

    /// Handle one validated message from a robot at time `now`.
    fn handle(&mut self, out: &mut Outbox, e: Envelope, now: Instant) -> Result<()> {
        let id = e.robot;
        self.report.messages += 1;
        if let Some(r) = self.robots.get_mut(&id) {
            r.last_heard = now;
        }
        match e.message {
            Message::Hello(h) => self.hello(out, id, h, now)?,
            Message::MapTile(t) => self.tile(id, t, now),
            Message::Pose(p) => {
                if !self.plausible(id, p.at, p.map_seq) {
                    return Ok(());
                }
                if let Some(r) = self.robots.get_mut(&id) {
                    r.pose(cell(p.at), p.path_m);
                    r.report_seq(p.map_seq, now);
                }
            }
            Message::Feedback(f) => {
                if !self.plausible(id, f.at, f.map_seq) {
                    return Ok(());
                }
                if let Some(r) = self.robots.get_mut(&id) {
                    r.pose(cell(f.at), r.path_m);
                    r.report_seq(f.map_seq, now);
                    if r.goal.as_ref().is_some_and(|g| g.plan_id == f.plan_id) {
                        r.pending = Some((f, now));
                    }
                }
            }
            Message::Bye => self.leave(id, "said bye", now),
            _ => {}
        }
        Ok(())
    }

    fn hello(&mut self, out: &mut Outbox, id: RobotId, h: Hello, now: Instant) -> Result<()> {
        if self.config.revoked.contains(&id) {
            let reason = format!("robot {id} is revoked from this fleet (`p2x certs --revoke {id}`)");
            self.drop_message("revoked", || format!("refused robot {id}: {reason}"));
            out.push((Route::Downlink(id), Envelope::new(id, Message::Refused(Refused { reason }))));
            return Ok(());
        }
        // a robot saying hello again is alive, whatever its old token said
        self.token_gone.remove(&id);
        let frame = *self.frame.get_or_insert(h.frame);
        if frame != h.frame {
            let reason = format!(
                "map frame {}x{} at {} m differs from the fleet's {}x{} at {} m",
                h.frame.width, h.frame.height, h.frame.resolution_m, frame.width, frame.height, frame.resolution_m
            );
            self.drop_message("frame_mismatch", || format!("refused robot {id}: {reason}"));
            out.push((Route::Downlink(id), Envelope::new(id, Message::Refused(Refused { reason }))));
            return Ok(());
        }
        if h.at.row >= frame.height || h.at.col >= frame.width {
            self.drop_message("out_of_frame", || format!("dropped robot {id}'s hello: its cell is outside the frame"));
            return Ok(());
        }
        if self.merged.is_none() {
            // the codec bounds every frame (p2x_protocol::validate), so this holds
            let Ok(mut g) = Grid::filled(frame.width, frame.height, frame.resolution_m, Cell::Unknown) else {
                self.frame = None;
                self.drop_message("bad_frame", || format!("dropped robot {id}'s hello: no grid fits its frame"));
                return Ok(());
            };
            g.set_origin_m((frame.origin_x_m, frame.origin_y_m));
            self.merged = Some(g);
        }
        let fresh = !self.robots.contains_key(&id);
        if let Some(r) = self.robots.get_mut(&id).filter(|r| r.goal.is_some() || r.pending.is_some()) {
            // a hello from a robot with a goal: it restarted and forgot the goal
            tracing::warn!("robot {id} said hello again: its goal is cancelled and it is planned afresh");
            r.goal = None;
            r.pending = None;
            r.done = false;
            self.changed = true;
        }
        if fresh {
            self.share_model()?;
            let strategy = self.fleet_strategy()?;
            let mut entry = RobotEntry::new(id, h.name.clone(), cell(h.at), strategy, now);
            match self.departed.iter().position(|d| d.robot == id) {
                Some(k) => {
                    entry.rejoin(&self.departed.remove(k));
                    tracing::info!("robot {id} ({}) rejoined at ({}, {})", h.name, h.at.row, h.at.col);
                }
                None => {
                    self.joined += 1;
                    tracing::info!("robot {id} ({}) joined at ({}, {})", h.name, h.at.row, h.at.col);
                }
            }
            self.robots.insert(id, entry);
            self.changed = true;
        }
        let Some(r) = self.robots.get_mut(&id) else { return Ok(()) };
        out.push((Route::Downlink(id), Envelope::new(id, Message::Welcome(Welcome { coordinator: self.instance }))));
        if r.resync_sent.is_none_or(|t| now - t > Duration::from_secs(1)) {
            // new, restarted (numbering from 0 again) or back from a
            // partition: its tiles are counted from its hello on, and it
            // sends every tile it holds again after that number
            r.resync_sent = Some(now);
            r.restart_sequence(h.map_seq, now);
            out.push((Route::Downlink(id), Envelope::new(id, Message::ResyncSince(0))));
        }
        Ok(())
    }

    fn tile(&mut self, id: RobotId, t: MapTile, now: Instant) {
        let (Some(frame), Some(merged)) = (self.frame, self.merged.as_mut()) else { return };
        let Some(r) = self.robots.get_mut(&id) else {
            self.drop_unregistered(id, "tile");
            return;
        };
        let top = r.highest_seq();
        if t.seq > top.saturating_add(SEQ_WINDOW) {
            self.drop_message("seq_window", || {
                format!("robot {id}: dropped tile sequence {}, far beyond {top}", t.seq)
            });
            return;
        }
        let t_merge = Instant::now();
        let (tiles_x, tiles_y) = frame.tiles();
        let (w, h) = frame.tile_size(t.tx, t.ty);
        let states = (t.tx < tiles_x && t.ty < tiles_y).then(|| unpack_cells(&t.packed, (w * h) as usize)).flatten();
        let Some(states) = states else {
            self.drop_message("bad_tile", || format!("robot {id}: dropped tile ({}, {}) of a wrong size", t.tx, t.ty));
            return;
        };
        let cells: Vec<Cell> = states.into_iter().map(p2x_agent::tiles::from_wire).collect();
        p2x_core::grid::merge::merge_block(merged, t.ty * TILE_CELLS, t.tx * TILE_CELLS, w, h, &cells);
        self.derived.merged((t.ty * TILE_CELLS, t.tx * TILE_CELLS, w, h));
        self.timers.merge_ms += ms(t_merge.elapsed());
        if let Some(v) = self.view.as_mut() {
            v.merged(t.tx, t.ty, now);
        }
        self.report.tiles += 1;
        match r.sequence(t.seq, now) {
            registry::SeqEvent::InOrder => {}
            registry::SeqEvent::Late => self.report.out_of_order_tiles += 1,
            registry::SeqEvent::Gap => {}
        }
    }

    /// Ask every robot whose tiles have been missing for over a second to
    /// send its whole map again (checked on every loop, not only when a
    /// tile arrives: a robot waiting for its first goal sends no more).
    fn resync_stale(&mut self, out: &mut Outbox, now: Instant) {
        for (&id, r) in &mut self.robots {
            let since = r.contiguous_seq();
            if let Some(lost) = r.stale_gap(now) {
                r.resync_requested();
                tracing::warn!("robot {id}: {lost} tiles missing for over a second; asking for those since {since}");
                r.resync_sent = Some(now);
                out.push((Route::Downlink(id), Envelope::new(id, Message::ResyncSince(since))));
            }
        }
    }

    fn leave(&mut self, id: RobotId, why: &str, now: Instant) {
        if let Some(r) = self.robots.remove(&id) {
            *self.report.left_reasons.entry(why.to_string()).or_default() += 1;
            if self.finished {
                tracing::info!("robot {id} left ({why})");
            } else {
                tracing::warn!("robot {id} left ({why}); its claim is released");
            }
            let mut summary = r.summary(true);
            summary.left_at_s = Some((now - self.started).as_secs_f64());
            self.departed.push(summary);
            self.changed = true;
        }
    }
}

#[cfg(test)]
mod fleet_step_tests;
#[cfg(test)]
mod hostile_tests;
#[cfg(test)]
mod step_tests;
#[cfg(test)]
pub(crate) mod tests;
