//! The timer cycle: the frontier and its clusters brought up to date, the
//! observed rooms (inline, or asked of the run loop's worker, each brought
//! up to date with the blocks merged since), and the
//! goals another robot has cleared cancelled (that check also runs on
//! every step between cycles).

use std::time::Instant;

use p2x_core::frontier::clusters::FrontierClusters;
use p2x_core::frontier::is_frontier_with;
use p2x_core::plan::targets_seen;
use p2x_protocol::bus::Route;
use p2x_protocol::msg::*;

use super::{ms, Coordinator, Outbox, SegmentRequest};

impl Coordinator {
    /// The timer cycle: frontiers, rooms, goals another robot has cleared.
    pub(super) fn cycle(&mut self, out: &mut Outbox) -> Vec<StageTime> {
        let Some(merged) = self.merged.as_ref() else { return vec![] };
        let mut stages = Vec::new();
        let t = Instant::now();
        let frontier = self.derived.frontier(merged, &self.config);
        self.derived.refresh(merged, &frontier, &self.config, false);
        self.last_frontiers = self.derived.shared().0.map_or(0, FrontierClusters::len) as u32;
        stages.push(StageTime { stage: "frontiers".into(), ms: ms(t.elapsed()) });
        if !self.config.segment_apart {
            let t = Instant::now();
            let request = SegmentRequest { update: self.derived.segment_update(merged), frontier };
            let rooms = self.inline_rooms.segment(request);
            stages.push(StageTime { stage: "segmentation".into(), ms: ms(t.elapsed()) });
            self.take_rooms(rooms);
        } else if !self.segmenting {
            // the run loop's worker brings its copy up to date with the
            // blocks merged since its last request; one at a time
            self.segmenting = true;
            self.segment = Some(SegmentRequest { update: self.derived.segment_update(merged), frontier });
        }
        let t = Instant::now();
        self.cancel_cleared_goals(out);
        stages.push(StageTime { stage: "goal-check".into(), ms: ms(t.elapsed()) });
        stages
    }

    /// Cancel every goal that is no longer a frontier on the merged map
    /// (another robot saw it), and every plan whose targets the merged map
    /// has all observed: the robot stops and reports where it stands,
    /// and its feedback frees it for the next plan at once. Run on every
    /// step, not only on the timer cycle (one cell lookup per robot), so a
    /// goal cleared by a tile is cancelled in the step that merged it.
    pub(super) fn cancel_cleared_goals(&mut self, out: &mut Outbox) {
        let Some(merged) = self.merged.as_ref() else { return };
        let ignore = self.config.plan.frontier.ignore_wall_holes;
        for r in self.robots.values_mut() {
            let Some(g) = r.goal.as_mut() else { continue };
            let ended = match &g.plan_targets {
                Some(targets) => targets_seen(merged, targets),
                None => !is_frontier_with(merged, g.target, ignore),
            };
            if r.pending.is_none() && !g.cancelled && ended {
                g.cancelled = true;
                out.push((Route::Downlink(r.id), Envelope::new(r.id, Message::CancelGoal(g.plan_id))));
            }
        }
    }
}
