//! Handing out goals: one decided goal sent and recorded
//! ([`send_goal`]), and the pass that decides a crowd of `nearest`
//! robots at once ([`assign_crowd`], `p2x_core::fleet::crowd`).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use p2x_core::fleet::crowd::{CrowdDecision, NearestCrowd};
use p2x_core::fleet::GoalChoice;
use p2x_core::frontier::clusters::FrontierClusters;
use p2x_core::plan::{in_discs, BlacklistDisc, Viewpoint};
use p2x_core::rooms::segment::NO_ROOM;
use p2x_core::{Cell, Grid};
use p2x_protocol::bus::Route;
use p2x_protocol::msg::*;
use p2x_protocol::validate::MAX_PLAN_TARGETS;

use super::{ms, wire, CoordinatorReport, Outbox, RobotEntry};

/// What a goal is sent with.
pub(super) struct GoalSend<'a> {
    /// The merged map the goal was decided on.
    pub merged: &'a Grid,
    /// Room per cell of the rooms the pass used, if any.
    pub rooms: Option<&'a [u32]>,
    /// Now, and how long the pass has run: the goal latency is counted
    /// from the robot's feedback to the send.
    pub now: Instant,
    pub pass_elapsed: Duration,
    /// Whether robots follow plans beyond the frontier (point robots: the
    /// plan's route is not kept off walls by a radius).
    pub follow_plans: bool,
}

/// Send robot `r` its new goal `choice` as plan `plan_id`, and record it
/// (the robot's plan, its goal latency).
pub(super) fn send_goal(
    out: &mut Outbox,
    r: &mut RobotEntry,
    plan_id: u64,
    choice: GoalChoice,
    how: &GoalSend<'_>,
    report: &mut CoordinatorReport,
) {
    let merged = how.merged;
    // the strategy's plan beyond the frontier, where robots follow plans and
    // it can take its first step on the merged map (else, as for a robot
    // whose last plan stalled at its start, the plan's cluster)
    let first_free = |v: &Viewpoint| {
        v.route.first() == Some(&r.at) && v.route.get(1).is_some_and(|&n| merged.get(n) == Some(Cell::Free))
    };
    let plan = choice.viewpoint.filter(|v| how.follow_plans && !r.plan_stalled && first_free(v));
    let (route, plan_targets, wire_plan) = match plan {
        Some(v) => {
            // at most MAX_PLAN_TARGETS on the wire, evenly spaced; the
            // coordinator ends the plan on all of them
            let every = v.targets.len().div_ceil(MAX_PLAN_TARGETS).max(1);
            let targets = v.targets.iter().step_by(every).map(|&i| wire(merged.pos(i as usize))).collect();
            let on_wire = GoalPlan { viewpoint: wire(v.cell), targets };
            (v.route, Some(v.targets), Some(on_wire))
        }
        None => (choice.route, None, None),
    };
    let goal = Goal {
        plan_id,
        target: Some(wire(choice.target)),
        room: how.rooms.and_then(|rooms| rooms.get(merged.index(choice.target)).copied()).filter(|&l| l != NO_ROOM),
        alternatives: choice.alternatives.iter().map(|&(p, cost)| Alternative { target: wire(p), cost }).collect(),
        route: route.iter().map(|&p| wire(p)).collect(),
        expiry_ms: 120_000,
        plan: wire_plan,
    };
    out.push((Route::Downlink(r.id), Envelope::new(r.id, Message::Goal(goal))));
    r.assign(plan_id, choice.target, route, choice.tour, plan_targets);
    if let Some(at) = r.freed_at.take() {
        // the time since the feedback, planning included
        report.goal_latency_ms.push(ms((how.now - at) + how.pass_elapsed));
    }
}

/// What [`assign_crowd`] reads.
pub(super) struct CrowdInputs<'a> {
    /// The merged map and its free components.
    pub merged: &'a Grid,
    pub components: &'a [u32],
    /// The pass's clusters, and the blacklist (a robot that reaches no
    /// unclaimed cluster goes to the nearest of these).
    pub clusters: &'a FrontierClusters,
    pub blacklist: &'a [BlacklistDisc],
    /// The radius (cells) a goal claims.
    pub claim_radius_cells: f64,
    /// Room per cell of the observed map's rooms, if segmented.
    pub rooms: Option<&'a [u32]>,
    /// Decide no further round once this long has passed (zero: no limit).
    pub budget: Duration,
    pub started: Instant,
    /// The time of the step.
    pub now: Instant,
}

/// Decide every robot of `waiting` (all on free cells, needing a goal)
/// with the crowd's rounds, each goal's claim left out of `open`, until
/// every one is decided or the budget is spent; goals are sent as they are
/// decided. Returns the robots decided, the last of them, and whether the
/// budget cut the pass short.
pub(super) fn assign_crowd(
    input: &CrowdInputs<'_>,
    open: &mut FrontierClusters,
    robots: &mut BTreeMap<RobotId, RobotEntry>,
    waiting: Vec<RobotId>,
    next_plan_id: &mut u64,
    out: &mut Outbox,
    report: &mut CoordinatorReport,
) -> (usize, Option<RobotId>, bool) {
    let (merged, now) = (input.merged, input.now);
    let mut crowd = NearestCrowd::new(merged, input.components, input.claim_radius_cells);
    let (mut decided, mut last, mut left) = (0, None, waiting);
    while !left.is_empty() {
        if !input.budget.is_zero() && decided > 0 && input.started.elapsed() >= input.budget {
            return (decided, last, true);
        }
        let at: Vec<_> = left.iter().filter_map(|id| robots.get(id).map(|r| r.at)).collect();
        if at.len() != left.len() {
            break;
        }
        let t0 = Instant::now();
        let unclaimed =
            || input.clusters.without(merged, &in_discs(merged, input.clusters.frontier(), input.blacklist));
        let decisions = crowd.round(open, unclaimed, &at);
        let in_round = decisions.iter().filter(|(_, d)| *d != CrowdDecision::Later).count();
        let per_decision_ms = ms(t0.elapsed()) / in_round.max(1) as f64;
        let mut later = Vec::new();
        for (j, decision) in decisions {
            let id = left[j];
            let Some(r) = robots.get_mut(&id) else { continue };
            let choice = match decision {
                CrowdDecision::Later => {
                    later.push(id);
                    continue;
                }
                CrowdDecision::Done => None,
                CrowdDecision::Goal(choice) => Some(choice),
            };
            r.decisions += 1;
            report.decision_ms.push(per_decision_ms);
            (decided, last) = (decided + 1, Some(id));
            match choice {
                Some(choice) => {
                    tracing::debug!(
                        "robot {id}: goal ({}, {}) {:.1} m",
                        choice.target.row,
                        choice.target.col,
                        choice.cost_m
                    );
                    let pass_elapsed = input.started.elapsed();
                    let how = GoalSend { merged, rooms: input.rooms, now, pass_elapsed, follow_plans: false };
                    send_goal(out, r, *next_plan_id, choice, &how, report);
                    *next_plan_id += 1;
                }
                None => r.done = true,
            }
        }
        left = later;
    }
    (decided, last, false)
}
