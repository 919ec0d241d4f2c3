//! The coordinator's settings, its status and its final report.

use std::collections::BTreeMap;

use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_core::fleet::PlanParams;
use std::time::Duration;

use p2x_core::{Cell, CellPos, Grid};
use p2x_protocol::msg::{CoordinatorStatus, GoalStatus, RobotId, RobotStatus};
pub use p2x_sim::mission::Replans;

use super::wire;
use serde::Serialize;

/// Coordinator settings.
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// Strategy of every robot.
    pub strategy: StrategyKind,
    /// Room-order weight λ and the predictor of p2 / prebased.
    pub options: StrategyOptions,
    /// Planning settings (frontiers, claims, robot radius).
    pub plan: PlanParams,
    /// The simulated world, for the ground-truth predictor
    /// (`--model ground-truth`, evaluation only: the lockstep engine sets it).
    pub truth: Option<std::sync::Arc<Grid>>,
    /// Radius (m) blacklisted around unresolvable goals.
    pub blacklist_radius_m: f64,
    /// Seed of the strategies.
    pub seed: u64,
    /// A robot silent this long (s) has left.
    pub silence_timeout_s: f64,
    /// Timer planning cycle period (s).
    pub cycle_every_s: f64,
    /// Status heartbeat period (s).
    pub status_every_s: f64,
    /// Stop once exploration is finished (after telling the robots).
    pub exit_when_finished: bool,
    /// Stop after this long (s) even if not finished; 0 = never.
    pub max_runtime_s: f64,
    /// Hold planning until this many robots have joined and sent their first
    /// map (at most 10 s), so a fleet starts together; exploration cannot
    /// finish before they have.
    pub expect_robots: usize,
    /// Save the state here (and resume from it at start); `None` = keep nothing.
    pub state_dir: Option<std::path::PathBuf>,
    /// Save the state this often (s).
    pub snapshot_every_s: f64,
    /// A planning pass stops deciding once its decisions have taken this
    /// long (ms; 0 = never; one decision is always made): the robots left are planned first in the next pass, a tick
    /// later, so a crowd waiting for goals never holds the loop (messages,
    /// merges, the status) for long. 0 keeps runs reproducible (lockstep
    /// missions, tests); the daemon sets it.
    pub pass_budget_ms: f64,
    /// Ask the shell to segment the observed map (`Outputs::segment`, the
    /// rooms back as `Event::Rooms`) instead of segmenting it inside the
    /// cycle; the run loop sets it.
    pub segment_apart: bool,
    /// What each robot may send the coordinator's bus before the rest is
    /// dropped unread (`None` = no limit; the daemon sets one).
    pub robot_budget: Option<p2x_protocol::codec::SenderBudget>,
    /// Robots removed from the fleet (`p2x certs --revoke`): their hellos
    /// are refused with the reason.
    pub revoked: std::collections::BTreeSet<RobotId>,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        Self {
            strategy: StrategyKind::Tsp,
            options: StrategyOptions::default(),
            plan: PlanParams::default(),
            truth: None,
            blacklist_radius_m: 0.6,
            seed: 1,
            silence_timeout_s: 3.0,
            cycle_every_s: 1.0,
            status_every_s: 0.5,
            exit_when_finished: true,
            max_runtime_s: 0.0,
            expect_robots: 0,
            state_dir: None,
            snapshot_every_s: 2.0,
            pass_budget_ms: 0.0,
            segment_apart: false,
            robot_budget: None,
            revoked: Default::default(),
        }
    }
}

/// One robot in the final report.
#[derive(Debug, Clone, Serialize)]
pub struct RobotSummary {
    /// Robot id.
    pub robot: RobotId,
    /// Its name.
    pub name: String,
    /// Path it reported (m).
    pub path_m: f64,
    /// Goals it was sent.
    pub goals: u64,
    /// Whether it left before the end.
    pub left: bool,
    /// When the coordinator noticed it had left (s since the coordinator started).
    pub left_at_s: Option<f64>,
    /// Its tiles skipped in sequence gaps and never sent again.
    pub lost_tiles: u64,
    /// Its tiles skipped in gaps, then sent again by a resync.
    pub resynced_tiles: u64,
    /// Cells it reported standing on, in order.
    #[serde(skip)]
    pub trail: Vec<CellPos>,
}

/// What a coordinator run measured.
#[derive(Debug, Clone, Serialize)]
pub struct CoordinatorReport {
    /// Exploration finished (no frontier left).
    pub finished: bool,
    /// Robots, with their paths.
    pub robots: Vec<RobotSummary>,
    /// Timer planning cycles run.
    pub cycles: u64,
    /// Cycle durations (ms).
    pub cycle_ms: Vec<f64>,
    /// Every timer cycle's stage times (ms), by stage (`merge`: the tiles
    /// unpacked and merged since the last cycle, `frontiers`,
    /// `segmentation`, `goal-check`, `assignment`).
    pub stage_ms: BTreeMap<String, Vec<f64>>,
    /// Assignment passes that planned at least one robot: their durations
    /// (ms), the pass's shared work and every decision in it.
    pub pass_ms: Vec<f64>,
    /// Per-robot decisions: planning latency (ms).
    pub decision_ms: Vec<f64>,
    /// Goal latency: feedback received → new goal sent (ms).
    pub goal_latency_ms: Vec<f64>,
    /// How goals ended, by the robots' feedback: a plan's viewpoint reached
    /// (or a cluster goal's target), its targets seen, its next cell blocked
    /// or still unknown, a goal cleared (or cancelled by the coordinator).
    pub replans: Replans,
    /// The predictive strategies: the one prediction (and, for `p2`, room
    /// segmentation of it) of each planning pass, shared by its robots (ms).
    pub pass_prediction_ms: Vec<f64>,
    /// Prediction windows used, and how many of them ran through the model
    /// (the others came from the cache).
    pub prediction_windows: (u64, u64),
    /// Map tiles merged.
    pub tiles: u64,
    /// Tiles never received: skipped in a sequence gap and not sent again by
    /// a resync (the sum over robots).
    pub lost_tiles: u64,
    /// Tiles skipped in a gap (or sent to a previous coordinator) that a
    /// resync sent again.
    pub resynced_tiles: u64,
    /// Tiles that arrived after a later one.
    pub out_of_order_tiles: u64,
    /// Messages dropped, whatever the cause (the sum of `drops`).
    pub dropped_messages: u64,
    /// Messages dropped per cause: the bus's (malformed, oversize,
    /// wrong_version, invalid, spoofed, wrong_key) and the coordinator's
    /// (out_of_frame, seq_window, bad_tile, unregistered, after_leaving: a
    /// late message of a robot that has left, frame_mismatch).
    pub drops: BTreeMap<String, u64>,
    /// Why robots left, and how often (`said bye`, `silent`, `liveliness token gone`).
    pub left_reasons: BTreeMap<String, u64>,
    /// Messages received.
    pub messages: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// The merged map (absent when no robot ever joined).
    #[serde(skip)]
    pub merged: Option<Grid>,
}

/// Count a goal that ended with `status` in [`CoordinatorReport::replans`]
/// (an unreachable goal is blacklisted, not replanned; progress is no end).
pub(super) fn count_replan(replans: &mut Replans, status: GoalStatus) {
    match status {
        GoalStatus::Reached => replans.reached += 1,
        GoalStatus::Seen => replans.seen += 1,
        GoalStatus::Blocked => replans.blocked += 1,
        GoalStatus::Unknown => replans.unknown += 1,
        GoalStatus::Cleared => replans.cleared += 1,
        GoalStatus::Unreachable | GoalStatus::Progress { .. } => {}
    }
}

impl super::Coordinator {
    /// What the coordinator publishes as its status.
    pub(super) fn status(&self, cycle_ms: f64) -> CoordinatorStatus {
        let merged = self.merged.as_ref();
        CoordinatorStatus {
            coordinator: self.instance,
            cycles: self.report.cycles,
            cycle_ms,
            stages: self.last_stages.clone(),
            robots: self
                .robots
                .values()
                .map(|r| RobotStatus {
                    robot: r.id,
                    at: wire(r.at),
                    path_m: r.path_m,
                    goal: r.goal.as_ref().map(|g| wire(g.target)),
                })
                .collect(),
            known_cells: merged.map_or(0, |g| (g.len() - g.count(Cell::Unknown)) as u64),
            free_cells: merged.map_or(0, |g| g.count(Cell::Free) as u64),
            frontiers: self.last_frontiers,
            open_rooms: self.open_rooms,
            finished: self.finished,
        }
    }

    /// The final report of a run without a bus (the in-memory lockstep
    /// mission): wall time 0, no bus drop counters.
    pub fn into_report(self) -> CoordinatorReport {
        self.finish_report(Duration::ZERO, &[])
    }

    /// The final report, the bus's drop counters (`bus_drops`) added to the
    /// coordinator's own.
    pub(super) fn finish_report(mut self, wall: Duration, bus_drops: &[(String, u64)]) -> CoordinatorReport {
        let mut robots: Vec<RobotSummary> = self.robots.values().map(|r| r.summary(false)).collect();
        robots.append(&mut self.departed);
        robots.sort_by_key(|r| r.robot);
        self.report.lost_tiles = robots.iter().map(|r| r.lost_tiles).sum();
        self.report.resynced_tiles = robots.iter().map(|r| r.resynced_tiles).sum();
        for (cause, n) in bus_drops.iter().filter(|&(_, n)| *n > 0) {
            *self.report.drops.entry(cause.clone()).or_default() += n;
        }
        self.report.dropped_messages = self.report.drops.values().sum();
        CoordinatorReport {
            finished: self.finished,
            robots,
            wall_s: wall.as_secs_f64(),
            merged: self.merged,
            ..self.report
        }
    }
}
