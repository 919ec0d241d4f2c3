//! Plans beyond the frontier ([`GoalPlan`]) on a fake clock: the agent
//! steps onto a cell only once its own map shows it free, and the plan
//! ends when its targets are seen, at its viewpoint, or at a cell that is
//! not (yet) free, with the cause in the feedback.

use std::time::{Duration, Instant};

use p2x_core::{Cell, CellPos, Grid};
use p2x_protocol::msg::*;
use proptest::prelude::*;

use super::tests::world;
use super::*;
use crate::runner::AgentConfig;

fn w(c: CellPos) -> WireCell {
    WireCell { row: c.row, col: c.col }
}

fn plan_goal(route: &[CellPos], targets: &[CellPos]) -> Goal {
    Goal {
        plan_id: 9,
        target: route.last().map(|&c| w(c)),
        room: None,
        alternatives: vec![],
        route: route.iter().map(|&c| w(c)).collect(),
        expiry_ms: 0,
        plan: Some(GoalPlan { viewpoint: w(*route.last().unwrap()), targets: targets.iter().map(|&c| w(c)).collect() }),
    }
}

/// Follow `goal` from `start` tick by tick, checking before every move
/// that the robot's map showed the cell it moved onto free. Returns the
/// feedback's status (`None`: none within `ticks`) and where it stood.
fn follow(truth: &Grid, start: CellPos, goal: Goal, ticks: usize) -> (Option<GoalStatus>, CellPos) {
    let t0 = Instant::now();
    let mut agent = Agent::simulated(&AgentConfig::default(), truth, start, t0).unwrap();
    let mut send = Vec::new();
    agent.downlink(&mut send, Message::Welcome(Welcome { coordinator: 7 }), t0).unwrap();
    agent.downlink(&mut send, Message::Goal(goal), t0).unwrap();
    for n in 1..=ticks {
        let before = agent.map.clone();
        let at = agent.at;
        let now = t0 + Duration::from_millis(100 * n as u64);
        let out = agent.step(AgentEvent::Tick, now).unwrap();
        if agent.at != at {
            assert_eq!(before.get(agent.at), Some(Cell::Free), "stepped onto {:?}, not free on its map", agent.at);
            assert!(at.row.abs_diff(agent.at.row) <= 1 && at.col.abs_diff(agent.at.col) <= 1, "one move a tick");
        }
        let status = out.send.iter().find_map(|e| match &e.message {
            Message::Feedback(f) if f.plan_id == 9 => Some(f.status),
            _ => None,
        });
        if status.is_some() {
            assert!(!agent.is_following());
            return (status, agent.at);
        }
    }
    (None, agent.at)
}

fn c(row: u32, col: u32) -> CellPos {
    CellPos::new(row, col)
}

/// Along the upper corridor, down at the right and back along the lower.
fn round_route() -> Vec<CellPos> {
    (1..=11)
        .map(|col| c(1, col))
        .chain((2..=4).map(|row| c(row, 11)))
        .chain((1..=10).rev().map(|col| c(4, col)))
        .collect()
}

#[test]
fn a_plan_ends_as_soon_as_its_targets_are_seen() {
    let truth = world();
    let route = round_route();
    // the far end of the lower corridor: seen from its entry, long before the viewpoint
    let (status, at) = follow(&truth, c(1, 1), plan_goal(&route, &[c(5, 1), c(4, 1)]), 100);
    assert_eq!(status, Some(GoalStatus::Seen));
    let walked = route.iter().position(|&p| p == at).expect("on the route");
    assert!(walked > 10 && walked < route.len() - 1, "seen on the way, at {at:?}");
}

#[test]
fn a_plan_is_walked_to_its_viewpoint_when_its_targets_are_seen_only_there() {
    let truth = world();
    let route: Vec<CellPos> = (1..=6).map(|col| c(1, col)).collect();
    // a target already seen from the start: the plan ends at once, seen
    let (status, at) = follow(&truth, c(1, 1), plan_goal(&route, &[c(2, 3)]), 100);
    assert_eq!((status, at), (Some(GoalStatus::Seen), c(1, 2)), "checked after the first move");
    // an unknown target no cell on the way sees: the viewpoint is reached
    let (status, at) = follow(&truth, c(1, 1), plan_goal(&route, &[c(5, 1)]), 100);
    assert_eq!((status, at), (Some(GoalStatus::Reached), c(1, 6)));
}

#[test]
fn a_plan_into_a_wall_or_the_unknown_ends_before_the_cell() {
    let truth = world();
    let targets = [c(5, 1)];
    // into the wall between the corridors
    let route = [c(1, 1), c(1, 2), c(2, 3), c(3, 4)];
    assert_eq!(follow(&truth, c(1, 1), plan_goal(&route, &targets), 100), (Some(GoalStatus::Blocked), c(2, 3)));
    // onto a cell the robot has not seen: from the start, under the wall
    let t0 = Instant::now();
    let seen = Agent::simulated(&AgentConfig::default(), &truth, c(1, 1), t0).unwrap().map;
    let hidden = (1..13).map(|col| c(4, col)).find(|&p| seen.get(p) == Some(Cell::Unknown)).expect("a hidden cell");
    let from = c(4, hidden.col + 1);
    let mut route = p2x_core::nav::astar(&truth, c(1, 1), from).unwrap().0;
    route.push(hidden);
    let (status, at) = follow(&truth, c(1, 1), plan_goal(&route, &targets), 100);
    assert!(at != hidden, "never onto the hidden cell");
    // walking there revealed it on the way (then it is followed) or it is still unknown
    assert!(matches!(status, Some(GoalStatus::Unknown | GoalStatus::Reached | GoalStatus::Seen)), "{status:?}");
}

#[test]
fn a_plan_from_elsewhere_or_outside_the_frame_is_driven_to_its_target() {
    let truth = world();
    let t0 = Instant::now();
    let mut agent = Agent::simulated(&AgentConfig::default(), &truth, c(1, 1), t0).unwrap();
    let mut send = Vec::new();
    let mut goal = plan_goal(&[c(1, 1), c(1, 2)], &[c(u32::MAX, 0)]);
    agent.downlink(&mut send, Message::Goal(goal.clone()), t0).unwrap();
    assert!(agent.following.as_ref().is_some_and(|f| f.plan_targets.is_none()), "a target outside the frame");
    goal.plan = Some(GoalPlan { viewpoint: w(c(1, 2)), targets: vec![w(c(5, 1))] });
    goal.route = vec![w(c(2, 2)), w(c(1, 2))];
    agent.downlink(&mut send, Message::Goal(goal), t0).unwrap();
    assert!(agent.following.as_ref().is_some_and(|f| f.plan_targets.is_none()), "a route from another cell");
}

/// A random world: a walled box with random wall cells inside.
fn random_world(walls: &[(u32, u32)]) -> Grid {
    let (h, wd) = (16u32, 20u32);
    let mut rows: Vec<Vec<u8>> = (0..h)
        .map(|r| {
            (0..wd).map(|col| if r == 0 || col == 0 || r == h - 1 || col == wd - 1 { b'#' } else { b'.' }).collect()
        })
        .collect();
    for &(r, col) in walls {
        rows[(1 + r % (h - 2)) as usize][(1 + col % (wd - 2)) as usize] = b'#';
    }
    rows[1][1] = b'.';
    let text: Vec<String> = rows.into_iter().map(|r| String::from_utf8(r).unwrap()).collect();
    Grid::from_ascii(&text.join("\n"), 0.2).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// On random worlds and random plans (king walks through anything:
    /// walls, unseen cells, outside the box), the robot steps only onto
    /// cells its own map shows free, one move a tick, and every plan ends.
    #[test]
    fn a_robot_never_steps_onto_a_cell_its_map_does_not_show_free(
        walls in proptest::collection::vec((0u32..64, 0u32..64), 0..60),
        moves in proptest::collection::vec((0u32..3, 0u32..3), 1..60),
        targets in proptest::collection::vec((0u32..16, 0u32..20), 1..8),
    ) {
        let truth = random_world(&walls);
        let mut route = vec![c(1, 1)];
        for (dr, dc) in moves {
            let last = *route.last().unwrap();
            let next = c((last.row + dr).saturating_sub(1).min(15), (last.col + dc).saturating_sub(1).min(19));
            if next != last {
                route.push(next);
            }
        }
        let targets: Vec<CellPos> = targets.into_iter().map(|(r, col)| c(r, col)).collect();
        let (status, at) = follow(&truth, c(1, 1), plan_goal(&route, &targets), 200);
        prop_assert!(status.is_some(), "the plan ended");
        prop_assert_eq!(truth.get(at), Some(Cell::Free));
    }
}
