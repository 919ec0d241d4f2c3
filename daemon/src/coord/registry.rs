//! One registered robot as the coordinator sees it.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use p2x_core::plan::Strategy;
use p2x_core::CellPos;
use p2x_protocol::msg::{Feedback, RobotId};

use super::RobotSummary;

/// A goal the coordinator sent.
#[derive(Debug, Clone)]
pub struct SentGoal {
    /// Its plan id.
    pub plan_id: u64,
    /// Target cell.
    pub target: CellPos,
    /// A cancel was sent: another robot cleared the target.
    pub cancelled: bool,
    /// The route sent with it (the robot's cell first).
    pub route: Vec<CellPos>,
    /// The strategy's tour when it was chosen, the next stop first.
    pub tour: Vec<CellPos>,
    /// A plan beyond the frontier: the cells it is for (linear indices of
    /// the merged map); it ends when they are all observed. `None` for a
    /// goal driven to its target.
    pub plan_targets: Option<Vec<u32>>,
    /// Where the robot stood when the goal was sent.
    pub from: CellPos,
}

/// A registered robot.
pub struct RobotEntry {
    /// Id.
    pub id: RobotId,
    /// Name from its hello.
    pub name: String,
    /// Last reported cell.
    pub at: CellPos,
    /// Path it reported (m).
    pub path_m: f64,
    /// Cells it reported, in order.
    pub trail: Vec<CellPos>,
    /// When it was last heard.
    pub last_heard: Instant,
    /// When a resync was last asked for.
    pub resync_sent: Option<Instant>,
    /// Its current goal.
    pub goal: Option<SentGoal>,
    /// Feedback waiting for the tiles it refers to.
    pub pending: Option<(Feedback, Instant)>,
    /// When the feedback that ended its last goal arrived, until it has a
    /// new goal (the goal latency).
    pub freed_at: Option<Instant>,
    /// The last plan for it found nothing.
    pub done: bool,
    /// Its last plan beyond the frontier ended where it began (the route's
    /// first cell not free on its own map): its next goal is driven to the
    /// plan's cluster instead, so it is not handed the same plan again.
    pub plan_stalled: bool,
    /// Its own strategy (some keep state between decisions).
    pub strategy: Box<dyn Strategy>,
    /// Decisions taken for it.
    pub decisions: u64,
    /// Goals sent.
    pub goals: u64,
    /// The robot's latest map sequence number, from its pose or feedback.
    pub reported_seq: u64,
    /// Highest sequence number with every earlier one received.
    contiguous: u64,
    /// Received numbers above `contiguous`.
    ahead: BTreeSet<u64>,
    /// Since when the oldest gap is open.
    gap_since: Option<Instant>,
    /// Tiles skipped over in gaps and not yet sent again by a resync.
    unrecovered: u64,
    /// Tiles skipped over and then sent again by a completed resync.
    recovered: u64,
    /// The highest sequence number when the open resync was asked for.
    resync_from: Option<u64>,
    /// Path (m) driven before it left and rejoined, added to what a
    /// restarted agent reports; `Some` until its first pose tells which.
    rejoined_path_m: Option<f64>,
    /// Added to the path the robot reports.
    path_base_m: f64,
}

/// What a snapshot keeps of a registered robot (see `state.rs`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SavedRobot {
    /// Id.
    pub id: RobotId,
    /// Name from its hello.
    pub name: String,
    /// Last reported cell (row, col).
    pub at: (u32, u32),
    /// Path it reported (m).
    pub path_m: f64,
    /// Cells it reported, in order.
    pub trail: Vec<(u32, u32)>,
    /// Goals sent.
    pub goals: u64,
    /// Highest sequence number with every earlier one received.
    pub contiguous: u64,
    /// Tiles skipped and not yet sent again.
    pub unrecovered: u64,
    /// Tiles skipped, then sent again.
    pub recovered: u64,
}

/// How a tile's sequence number fits.
pub enum SeqEvent {
    /// The next one expected.
    InOrder,
    /// Fills an earlier gap.
    Late,
    /// Opens or widens a gap.
    Gap,
}

impl RobotEntry {
    /// A robot that just said hello.
    pub fn new(id: RobotId, name: String, at: CellPos, strategy: Box<dyn Strategy>, now: Instant) -> Self {
        Self {
            id,
            name,
            at,
            path_m: 0.0,
            trail: vec![at],
            last_heard: now,
            resync_sent: None,
            goal: None,
            pending: None,
            freed_at: None,
            done: false,
            plan_stalled: false,
            strategy,
            decisions: 0,
            goals: 0,
            reported_seq: 0,
            contiguous: 0,
            ahead: BTreeSet::new(),
            gap_since: None,
            unrecovered: 0,
            recovered: 0,
            resync_from: None,
            rejoined_path_m: None,
            path_base_m: 0.0,
        }
    }

    /// What a snapshot keeps of it.
    pub fn saved(&self) -> SavedRobot {
        SavedRobot {
            id: self.id,
            name: self.name.clone(),
            at: (self.at.row, self.at.col),
            path_m: self.path_m,
            trail: self.trail.iter().map(|c| (c.row, c.col)).collect(),
            goals: self.goals,
            contiguous: self.contiguous,
            unrecovered: self.unrecovered,
            recovered: self.recovered,
        }
    }

    /// A robot from a snapshot, heard `now` (it is dropped after the silence
    /// timeout unless it speaks). The tiles it sent after the snapshot open a
    /// gap, and the gap asks for them alone (`ResyncSince`).
    pub fn restored(saved: &SavedRobot, strategy: Box<dyn Strategy>, now: Instant) -> Self {
        let at = CellPos::new(saved.at.0, saved.at.1);
        let mut r = Self::new(saved.id, saved.name.clone(), at, strategy, now);
        r.path_m = saved.path_m;
        r.trail = saved.trail.iter().map(|&(row, col)| CellPos::new(row, col)).collect();
        r.goals = saved.goals;
        r.contiguous = saved.contiguous;
        r.reported_seq = saved.contiguous;
        r.unrecovered = saved.unrecovered;
        r.recovered = saved.recovered;
        r
    }

    /// Record a reported pose.
    pub fn pose(&mut self, at: CellPos, path_m: f64) {
        if self.trail.last() != Some(&at) {
            self.trail.push(at);
        }
        self.at = at;
        if let Some(before) = self.rejoined_path_m.take() {
            // a process that lived on reports at least its old path; a
            // restarted one starts from 0 and its path continues the old one
            self.path_base_m = if path_m + 1e-6 >= before { 0.0 } else { before };
        }
        self.path_m = self.path_base_m + path_m;
    }

    /// Record a goal sent, with its route, the tour it was chosen from and,
    /// for a plan beyond the frontier, the cells it is for.
    pub fn assign(
        &mut self,
        plan_id: u64,
        target: CellPos,
        route: Vec<CellPos>,
        tour: Vec<CellPos>,
        plan_targets: Option<Vec<u32>>,
    ) {
        self.plan_stalled = false;
        self.goal = Some(SentGoal { plan_id, target, cancelled: false, route, tour, plan_targets, from: self.at });
        self.goals += 1;
        self.done = false;
    }

    /// Where the robot's next tour starts, and how far (m, straight) it is
    /// from there: its goal while it has one (a plan's viewpoint, the end
    /// of its route), else where it stands.
    pub fn tour_start(&self, resolution_m: f64) -> (CellPos, f64) {
        match &self.goal {
            Some(g) => {
                let end = match g.plan_targets {
                    Some(_) => g.route.last().copied().unwrap_or(g.target),
                    None => g.target,
                };
                let (dr, dc) =
                    (f64::from(end.row) - f64::from(self.at.row), f64::from(end.col) - f64::from(self.at.col));
                (end, dr.hypot(dc) * resolution_m)
            }
            None => (self.at, 0.0),
        }
    }

    /// Whether the merged map holds everything the robot said it has sent
    /// (so it can be planned on what it has seen).
    pub fn has_map(&self) -> bool {
        self.reported_seq > 0 && self.contiguous >= self.reported_seq
    }

    /// Highest sequence number with every earlier one received.
    pub fn contiguous_seq(&self) -> u64 {
        self.contiguous
    }

    /// Highest map sequence number seen from the robot (tiles or reports).
    pub fn highest_seq(&self) -> u64 {
        self.contiguous.max(self.reported_seq).max(self.ahead.last().copied().unwrap_or(0))
    }

    /// The robot said hello with its numbering at `map_seq` and is asked
    /// for every tile it holds: they come again numbered after `map_seq`, so
    /// the count starts there. Tiles it sent that never arrived (lost on the
    /// way, or, for a process that restarted and numbers from 0 again, left
    /// missing by the old one) are counted as skipped, and recovered once it
    /// has reported a map past `map_seq` and every tile up to that report
    /// arrived.
    pub fn restart_sequence(&mut self, map_seq: u64, now: Instant) {
        let lived_on = map_seq >= self.contiguous;
        let top = if lived_on { map_seq } else { self.highest_seq() };
        let arrived = self.ahead.iter().filter(|&&q| q <= top).count() as u64;
        // saturating: `map_seq` comes from the wire
        self.unrecovered = self.unrecovered.saturating_add(top.saturating_sub(self.contiguous.saturating_add(arrived)));
        if lived_on {
            self.ahead.retain(|&q| q > map_seq);
        } else {
            self.ahead.clear();
        }
        self.contiguous = map_seq;
        self.advance();
        self.reported_seq = map_seq;
        self.gap_since = if self.ahead.is_empty() { None } else { Some(self.gap_since.unwrap_or(now)) };
        self.resync_from = Some(map_seq);
    }

    /// Move `contiguous` over the numbers received ahead of it (a robot's
    /// numbers come from the network: no overflow at `u64::MAX`).
    fn advance(&mut self) {
        while let Some(next) = self.contiguous.checked_add(1).filter(|n| self.ahead.remove(n)) {
            self.contiguous = next;
        }
    }

    /// A resync was asked for: every tile the robot has comes again after
    /// the highest sequence number seen so far.
    pub fn resync_requested(&mut self) {
        self.resync_from = Some(self.highest_seq());
    }

    /// Tiles skipped and never sent again (the merged map may miss them).
    #[cfg(test)]
    pub fn unrecovered(&self) -> u64 {
        self.unrecovered
    }

    /// Tiles skipped, then sent again by a resync.
    #[cfg(test)]
    pub fn recovered(&self) -> u64 {
        self.recovered
    }

    /// Close the open resync once the robot reported a map past it and
    /// every tile up to that report arrived: the skipped tiles are recovered.
    fn settle_resync(&mut self) {
        if self.resync_from.is_some_and(|from| self.reported_seq > from && self.has_map()) {
            self.recovered += std::mem::take(&mut self.unrecovered);
            self.resync_from = None;
        }
    }

    /// The robot says its map has reached sequence number `seq` (pose or
    /// feedback): until every tile up to it has arrived, tiles are missing.
    pub fn report_seq(&mut self, seq: u64, now: Instant) {
        self.reported_seq = self.reported_seq.max(seq);
        if self.reported_seq > self.contiguous {
            self.gap_since.get_or_insert(now);
        }
        self.settle_resync();
    }

    /// Account for a tile's sequence number.
    pub fn sequence(&mut self, seq: u64, now: Instant) -> SeqEvent {
        if seq <= self.contiguous {
            return SeqEvent::Late; // a duplicate or a restart; the merge is idempotent
        }
        if seq == self.contiguous + 1 {
            self.contiguous = seq;
            self.advance();
            let was_missing = self.gap_since.is_some();
            if self.ahead.is_empty() && self.contiguous >= self.reported_seq {
                self.gap_since = None;
            }
            self.settle_resync();
            return if was_missing { SeqEvent::Late } else { SeqEvent::InOrder };
        }
        self.ahead.insert(seq);
        self.gap_since.get_or_insert(now);
        SeqEvent::Gap
    }

    /// Tiles missing for over a second (a gap, or tiles the robot reported
    /// that never came, e.g. sent before it was registered or lost with a
    /// resync request): skip past them, counted as unrecovered until a
    /// resync sends the whole map again; the caller asks for it.
    pub fn stale_gap(&mut self, now: Instant) -> Option<u64> {
        let since = self.gap_since?;
        if now - since < Duration::from_secs(1) {
            return None;
        }
        let top = self.ahead.last().copied().unwrap_or(0).max(self.reported_seq);
        let lost = top.saturating_sub(self.contiguous.saturating_add(self.ahead.len() as u64));
        self.contiguous = top;
        self.ahead.clear();
        self.gap_since = None;
        self.unrecovered += lost;
        Some(lost)
    }

    /// Its line in the final report.
    pub fn summary(&self, left: bool) -> RobotSummary {
        RobotSummary {
            robot: self.id,
            name: self.name.clone(),
            path_m: self.path_m,
            goals: self.goals,
            left,
            left_at_s: None,
            lost_tiles: self.unrecovered,
            resynced_tiles: self.recovered,
            trail: self.trail.clone(),
        }
    }

    /// Take over what the coordinator knew of this robot before it left:
    /// its trail, goal count and tiles still missing (a resync recovers them).
    pub fn rejoin(&mut self, before: &RobotSummary) {
        let mut trail = before.trail.clone();
        trail.extend(self.trail.iter().copied().filter(|&c| Some(&c) != before.trail.last()));
        self.trail = trail;
        self.goals += before.goals;
        self.rejoined_path_m = Some(before.path_m);
        self.path_m = before.path_m;
        self.unrecovered += before.lost_tiles;
        self.recovered += before.resynced_tiles;
    }
}
