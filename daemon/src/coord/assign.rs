//! Planning passes: feedback whose tiles are merged frees its robot, and
//! every robot that needs a goal is planned on the merged map (the pass's
//! shared work once, then a decision per robot, or the crowd of `nearest`
//! robots together).

use std::time::{Duration, Instant};

use super::crowd::{assign_crowd, send_goal, CrowdInputs, GoalSend};
use super::*;

impl Coordinator {
    /// Plan every robot that needs a goal and may have one.
    pub(super) fn assign(&mut self, out: &mut Outbox, now: Instant) {
        let t_pass = Instant::now();
        let Some(merged) = self.merged.as_ref() else { return };
        let waiting = self.joined < self.config.expect_robots;
        if !self.assembled {
            // the first plan waits for the whole expected fleet's first maps
            // (at most 10 s), so no robot explores alone before the others are seen
            let with_map = self.robots.values().filter(|r| r.has_map()).count();
            self.assembled = with_map >= self.config.expect_robots || now - self.started >= Duration::from_secs(10);
            if !self.assembled {
                return;
            }
        }
        // 1. feedback whose tiles are all merged ends the robot's goal
        let res = merged.resolution_m();
        for r in self.robots.values_mut() {
            let merged_up_to = r.contiguous_seq();
            let Some((f, at)) = r.pending.take_if(|(f, _)| merged_up_to >= f.map_seq) else { continue };
            report::count_replan(&mut self.report.replans, f.status);
            match &r.goal {
                // a plan beyond the frontier blacklists nothing; one that
                // stalled at its first cell gives way to its cluster
                Some(g) if g.plan_targets.is_some() => {
                    r.plan_stalled = matches!(f.status, GoalStatus::Blocked | GoalStatus::Unknown) && r.at == g.from;
                }
                Some(g) if matches!(f.status, GoalStatus::Reached | GoalStatus::Unreachable) && f.still_frontier => {
                    let radius_cells = self.config.blacklist_radius_m / res;
                    self.blacklist.push(BlacklistDisc { centre: g.target, radius_cells });
                }
                _ => {}
            }
            r.goal = None;
            r.freed_at = Some(at);
            self.changed = true;
        }
        // 2. every robot without a goal is planned (robots that found nothing
        // last time only when something changed)
        // the map holds still for this pass: every robot planned in it shares
        // the frontier and the path costs between representatives (kept
        // from pass to pass while they stay exact)
        let changed = self.changed;
        let needs_goal =
            |r: &RobotEntry| r.goal.is_none() && r.pending.is_none() && r.has_map() && (!r.done || changed);
        let planning = self.robots.values().any(needs_goal);
        // a strategy that looks only at its nearest clusters (by its own
        // path costs) needs no pair costs: they are kept for the others
        let nearest = |r: &RobotEntry| r.strategy.nearest_only().is_some();
        let pair_costs = self.robots.values().any(|r| needs_goal(r) && !nearest(r));
        let frontier = if planning {
            if pair_costs {
                self.costs.refresh(merged, None);
            }
            self.derived.frontier(merged, &self.config)
        } else {
            Vec::new()
        };
        // one prediction (and for p2 one segmentation of it) for every robot
        let t0 = Instant::now();
        let mut pass = match self.prediction.as_mut().filter(|_| planning) {
            Some(prediction) => {
                let spec = self.config.strategy.pass_spec(&self.config.options);
                let (blacklist, plan) = (&self.blacklist, &self.config.plan);
                let pass = SharedPass::predict(merged, &frontier, blacklist, plan, prediction, &spec);
                self.report.pass_prediction_ms.push(ms(t0.elapsed()));
                self.report.prediction_windows = (prediction.windows, prediction.inferred);
                pass
            }
            None => SharedPass::default(),
        };
        let ids: Vec<RobotId> = self.robots.keys().copied().collect();
        if planning && self.config.plan.allocate_rooms {
            // the open rooms divided among every robot, each tour starting
            // where the robot will be: its goal, if it has one
            let at: Vec<CellPos> = self.robots.values().map(|r| r.goal.as_ref().map_or(r.at, |g| g.target)).collect();
            let segment = self.config.options.guidance().segment;
            pass.allocate(merged, &frontier, &self.blacklist, &segment, &at, &SolverOptions::default());
        }
        if let Some(v) = self.view.as_mut() {
            if let Some(rooms) = pass.rooms.as_ref() {
                v.predicted(&rooms.seg.room);
            }
            if let Some(predicted) = pass.predicted.as_ref() {
                v.predicted_map(predicted);
            }
        }
        // the frontier's clusters (each decision reclusters only what its
        // claims touch) and, when the strategy looks at the nearest clusters
        // only, the free components (each decision then settles a small
        // field): found again only when the map changed
        if planning {
            let any_nearest = self.robots.values().any(|r| needs_goal(r) && nearest(r));
            self.derived.refresh(merged, &frontier, &self.config, any_nearest);
        }
        let (clusters, components) = self.derived.shared();
        let costs = pair_costs.then_some(&self.costs);
        let plan = &self.config.plan;
        let split = plan.split_tours.filter(|_| planning && !plan.allocate_rooms && ids.len() > 1);
        if let Some((c, rule)) = clusters.zip(split) {
            // the open clusters split into one tour per robot, each starting
            // where the robot will be: its goal, if it has one
            let open = c.without(merged, &in_discs(merged, c.frontier(), &self.blacklist));
            let starts: Vec<(CellPos, f64)> = self.robots.values().map(|r| r.tour_start(res)).collect();
            let tour = &self.config.options.tour;
            pass.split(merged, &open, &starts, rule, costs, tour, self.last_owner.as_deref());
            if let Some(t) = pass.targets.as_ref() {
                self.last_owner = Some(t.owner.clone());
            }
        }
        let shared = PlanContext { components, clusters, ..pass.context(&frontier, costs) };
        // and those clusters less the blacklist and every goal's claim, kept
        // as the pass hands out goals: a decision's claims are every other
        // robot's goal, and a robot planned has none
        let claim = |c: CellPos| BlacklistDisc { centre: c, radius_cells: self.config.plan.claim_radius_m / res };
        let mut claimed_clusters = clusters.filter(|_| planning && self.config.plan.robot_radius_m <= 0.0).map(|c| {
            let goals = self.robots.values().filter_map(|r| r.goal.as_ref().map(|g| claim(g.target)));
            let discs: Vec<BlacklistDisc> = self.blacklist.iter().copied().chain(goals).collect();
            let mut c = c.clone();
            c.leave_out(merged, &in_discs(merged, &frontier, &discs));
            c
        });
        let leave_out = |c: &mut Option<FrontierClusters>, disc: BlacklistDisc| {
            if let Some(c) = c.as_mut() {
                c.leave_out(merged, &in_discs(merged, &frontier, &[disc]));
            }
        };
        // the robots after the last one planned come first (a pass may
        // stop at its budget)
        let budget = p2x_protocol::validate::duration_s(self.config.pass_budget_ms / 1000.0);
        let first = match budget.is_zero() {
            true => 0,
            false => ids.iter().position(|&id| id > self.plan_after).unwrap_or(0),
        };
        let (mut cut_short, mut decided, t_decide) = (false, 0, Instant::now());
        // a robot is decided when it needs a goal and stands on the map
        // (one that found nothing last time only when something changed)
        let changed = self.changed;
        let due = |r: &RobotEntry| {
            let on_map = merged.get(r.at) == Some(Cell::Free);
            r.goal.is_none() && r.pending.is_none() && r.has_map() && on_map && (!r.done || changed)
        };
        // a crowd of `nearest` robots is decided from one field a round
        let together = self.config.strategy == StrategyKind::Nearest && split.is_none() && !plan.allocate_rooms;
        let crowd = clusters.zip(components).filter(|_| together && claimed_clusters.is_some());
        let crowd_waiting: Vec<RobotId> = match crowd {
            Some(_) => {
                let order = ids.iter().cycle().skip(first).take(ids.len());
                order.copied().filter(|id| self.robots.get(id).is_some_and(due)).collect()
            }
            None => Vec::new(),
        };
        let crowd = crowd.filter(|_| crowd_waiting.len() >= CROWD_MIN);
        if let (Some((c, components)), Some(open)) = (crowd, claimed_clusters.as_mut()) {
            let input = CrowdInputs {
                merged,
                components,
                clusters: c,
                blacklist: &self.blacklist,
                claim_radius_cells: plan.claim_radius_m / res,
                rooms: self.rooms.as_deref(),
                budget,
                started: t_decide,
                now,
            };
            let robots = &mut self.robots;
            let (n, last, cut) =
                assign_crowd(&input, open, robots, crowd_waiting, &mut self.next_plan_id, out, &mut self.report);
            (decided, cut_short) = (n, cut);
            self.plan_after = last.unwrap_or(self.plan_after);
        }
        let per_robot = if crowd.is_some() { 0 } else { self.robots.len() };
        for (k, id) in ids.into_iter().enumerate().cycle().skip(first).take(per_robot) {
            // at least one decision a pass, whatever the pass's shared work took
            if !budget.is_zero() && decided > 0 && t_decide.elapsed() >= budget {
                cut_short = true;
                break;
            }
            if !self.robots.get(&id).is_some_and(due) {
                continue;
            }
            let claimed: Vec<CellPos> =
                self.robots.values().filter(|o| o.id != id).filter_map(|o| o.goal.as_ref().map(|g| g.target)).collect();
            let Some(r) = self.robots.get_mut(&id) else { continue };
            let t0 = Instant::now();
            let outcome = loop {
                let seed =
                    p2x_core::rng::mix_seed(&[self.config.seed ^ (u64::from(id.saturating_sub(1)) << 32), r.decisions]);
                r.decisions += 1;
                let plan = &self.config.plan;
                let ctx = PlanContext { allotted: pass.allotment(k), claimed: claimed_clusters.as_ref(), ..shared };
                match plan_robot_in(merged, &ctx, r.at, &claimed, &self.blacklist, r.strategy.as_mut(), plan, seed) {
                    PlanOutcome::NoPath(t) => {
                        let disc = BlacklistDisc { centre: t, radius_cells: self.config.blacklist_radius_m / res };
                        self.blacklist.push(disc);
                        leave_out(&mut claimed_clusters, disc);
                    }
                    other => break other,
                }
            };
            self.report.decision_ms.push(ms(t0.elapsed()));
            (self.plan_after, decided) = (id, decided + 1);
            tracing::debug!("robot {id} at ({}, {}): {:?}", r.at.row, r.at.col, outcome_name(&outcome));
            match outcome {
                PlanOutcome::Goal(choice) => {
                    // the room the choice used: on the prediction for p2
                    let rooms = pass.rooms.as_ref().map(|r| r.seg.room.as_slice()).or(self.rooms.as_deref());
                    leave_out(&mut claimed_clusters, claim(choice.target));
                    let follow_plans = plan.robot_radius_m <= 0.0;
                    let how = GoalSend { merged, rooms, now, pass_elapsed: t_pass.elapsed(), follow_plans };
                    send_goal(out, r, self.next_plan_id, choice, &how, &mut self.report);
                    self.next_plan_id += 1;
                }
                PlanOutcome::Done | PlanOutcome::NoPath(_) => r.done = true,
            }
        }
        if planning {
            self.report.pass_ms.push(ms(t_pass.elapsed()));
        }
        // robots passed over keep what made them due
        self.changed = cut_short && self.changed;
        let all_done = !self.robots.is_empty()
            && self.robots.values().all(|r| r.goal.is_none() && r.pending.is_none() && r.done && r.has_map());
        if all_done && !waiting && !self.finished {
            self.finished = true;
            tracing::info!("exploration finished: no reachable frontier left");
        }
    }
}

fn outcome_name(o: &PlanOutcome) -> String {
    match o {
        PlanOutcome::Goal(g) => format!("goal ({}, {}) {:.1} m", g.target.row, g.target.col, g.cost_m),
        PlanOutcome::NoPath(t) => format!("no path to ({}, {})", t.row, t.col),
        PlanOutcome::Done => "done".into(),
    }
}
