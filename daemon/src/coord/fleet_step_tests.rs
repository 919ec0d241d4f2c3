//! The coordinator's state machine on a fake clock with several robots:
//! the tour split, the crowd of `nearest` robots and an expected fleet
//! (the helpers are [`super::step_tests`]'s).

use p2x_agent::tiles::frame_of;
use p2x_core::fleet::allocate::SplitRule;
use p2x_core::Grid;
use p2x_protocol::msg::*;

use super::step_tests::*;
use super::*;

/// A corridor 301 cells long with three unknown pockets in its top wall
/// on each wing (columns 10, 50, 90 and 210, 250, 290).
fn two_wings() -> Grid {
    let mut top: Vec<char> = "#".repeat(301).chars().collect();
    for c in [10, 50, 90, 210, 250, 290] {
        top[c - 1..=c + 1].fill('?');
    }
    let wall = "#".repeat(301);
    let inner = format!("#{}#", ".".repeat(299));
    let rows: Vec<String> =
        std::iter::once(top.into_iter().collect()).chain(std::iter::repeat_n(inner, 5)).chain([wall]).collect();
    Grid::from_ascii(&rows.join("\n"), 0.2).unwrap()
}

/// The goals of two robots that join a little left of the middle of
/// [`two_wings`] and are planned at the first cycle.
fn two_wing_goals(config: CoordinatorConfig) -> (Goal, Goal) {
    two_wing_goals_on(config, &two_wings(), 0)
}

/// [`two_wing_goals`] on `map`, whose corridor starts `below` rows lower.
fn two_wing_goals_on(config: CoordinatorConfig, map: &Grid, below: u32) -> (Goal, Goal) {
    let mut k = Clocked::new(config);
    for (id, col) in [(1, 140), (2, 142)] {
        let at = cell_at(3 + below, col);
        k.send(id, Message::Hello(Hello { name: format!("r{id}"), frame: frame_of(map), at, map_seq: 0 }));
        let (tiles, rows) = frame_of(map).tiles();
        for (n, (tx, ty)) in (0..tiles).flat_map(|tx| (0..rows).map(move |ty| (tx, ty))).enumerate() {
            k.send(id, tile_at(map, tx, ty, n as u64 + 1));
        }
        k.send(id, pose(at, u64::from(tiles * rows)));
    }
    let out = k.at(0.5).tick();
    (goal(&out, 1).expect("robot 1 planned"), goal(&out, 2).expect("robot 2 planned"))
}

#[test]
fn two_robots_on_a_two_wing_floor_take_one_wing_each_with_the_tour_split() {
    let left_wing = |g: &Goal| g.target.is_some_and(|t| t.col < 150);
    // claims alone: robot 2 heads for the left wing too (its tour's start)
    let (g1, g2) = two_wing_goals(config());
    assert!(left_wing(&g1) && left_wing(&g2), "{g1:?} {g2:?}");
    for rule in [SplitRule::Makespan, SplitRule::Nearest] {
        let split = p2x_core::fleet::PlanParams { split_tours: Some(rule), ..config().plan };
        let (g1, g2) = two_wing_goals(CoordinatorConfig { plan: split, ..config() });
        assert!(left_wing(&g1), "{rule:?}: robot 1 takes the wing its tour is shorter to: {g1:?}");
        assert!(!left_wing(&g2), "{rule:?}: robot 2 the other one: {g2:?}");
    }
}

/// [`two_wings`] as seen (the pockets unknown, and unknown rows above) and
/// the floor it is: a room of 7 × 5 cells behind each pocket.
fn two_wing_rooms() -> (Grid, Grid) {
    let seen = two_wings().to_ascii();
    let lines: Vec<&str> = seen.lines().collect();
    let width = lines[0].chars().count();
    let pockets = [10usize, 50, 90, 210, 250, 290];
    let room_row: String =
        (0..width).map(|c| if pockets.iter().any(|&p| c.abs_diff(p) <= 3) { '.' } else { '#' }).collect();
    let mut truth = vec!["#".repeat(width)];
    truth.extend(std::iter::repeat_n(room_row, 5));
    truth.extend(lines.iter().map(|l| l.replace('?', ".")));
    let mut observed = vec!["?".repeat(width); 6];
    observed.extend(lines.iter().map(|l| l.to_string()));
    let grid = |rows: &[String]| Grid::from_ascii(&rows.join("\n"), 0.2).unwrap();
    (grid(&observed), grid(&truth))
}

#[test]
fn two_robots_on_a_two_wing_floor_split_its_predicted_rooms_with_the_viewpoint_split() {
    use p2x_core::explore::registry::{PredictorFactory, PredictorSource, StrategyKind, StrategyOptions};
    use p2x_core::predict::{GroundTruth, WINDOW_CELLS};
    let (observed, truth) = two_wing_rooms();
    let factory: PredictorFactory =
        std::sync::Arc::new(move || Ok(Box::new(GroundTruth::new(truth.clone(), WINDOW_CELLS))));
    let options = StrategyOptions { predictor: Some(PredictorSource::Model(factory)), ..Default::default() };
    let tour = CoordinatorConfig { strategy: StrategyKind::P2Tour, options, ..config() };
    let left_wing = |g: &Goal| g.target.is_some_and(|t| t.col < 150);
    // claims alone: each robot tours the whole predicted floor, and both start on the left
    let (g1, g2) = two_wing_goals_on(tour.clone(), &observed, 6);
    assert!(left_wing(&g1) && left_wing(&g2), "{g1:?} {g2:?}");
    let split = p2x_core::fleet::PlanParams { split_tours: Some(SplitRule::Viewpoints), ..config().plan };
    let (g1, g2) = two_wing_goals_on(CoordinatorConfig { plan: split, ..tour }, &observed, 6);
    assert!(left_wing(&g1), "robot 1 covers the left wing's rooms: {g1:?}");
    assert!(!left_wing(&g2), "robot 2 the right wing's: {g2:?}");
}

#[test]
fn a_crowd_of_nearest_robots_is_planned_in_one_pass_nearest_robot_first() {
    use p2x_core::explore::registry::StrategyKind;
    let mut k = Clocked::new(CoordinatorConfig { strategy: StrategyKind::Nearest, ..config() });
    let map = corridor(false, false);
    // enough robots to be decided together, along the corridor
    let at: Vec<WireCell> = (0..super::CROWD_MIN as u32).map(|n| cell_at(1 + n % 5, 6 + n * 27 / 15)).collect();
    for (n, &a) in at.iter().enumerate() {
        k.join(n as RobotId + 1, &map, a);
    }
    let out = k.at(0.5).tick();
    let goals: Vec<Goal> =
        (1..=at.len() as RobotId).map(|id| goal(&out, id).expect("planned in the first pass")).collect();
    assert!(left_end(&goals[0]), "the robot nearest the left end takes it: {:?}", goals[0]);
    assert!(!left_end(&goals[at.len() - 1]), "the one nearest the right end that: {:?}", goals[at.len() - 1]);
    assert!(goals.iter().all(|g| g.alternatives.is_empty()), "decided together, without alternatives");
    for (g, &a) in goals.iter().zip(&at) {
        assert_eq!(g.route.first().copied(), Some(a), "a route from the robot: {g:?}");
        assert_eq!(g.route.last().copied(), g.target, "to its target: {g:?}");
    }
    // fewer robots are decided one by one, with alternatives
    let mut k = Clocked::new(CoordinatorConfig { strategy: StrategyKind::Nearest, ..config() });
    k.join(1, &map, cell_at(3, 18));
    let out = k.at(0.5).tick();
    assert!(!goal(&out, 1).expect("planned").alternatives.is_empty(), "the other end is an alternative");
}

#[test]
fn an_expected_fleet_is_planned_once_every_robot_s_first_map_is_merged() {
    let mut k = Clocked::new(CoordinatorConfig { expect_robots: 2, ..config() });
    let map = corridor(false, false);
    k.join(1, &map, cell_at(3, 18));
    let hello = Hello { name: "r2".into(), frame: frame_of(&map), at: cell_at(3, 21), map_seq: 0 };
    k.send(2, Message::Hello(hello));
    assert!(goal(&k.at(0.5).tick(), 1).is_none(), "robot 2 joined, but its map is not merged yet");
    k.send(2, tile(&map, 1));
    k.send(2, pose(cell_at(3, 21), 1));
    let out = k.at(1.0).tick();
    let g1 = goal(&out, 1).expect("robot 1 planned");
    assert!(goal(&out, 2).is_some(), "robot 2 planned in the same pass");
    // once assembled, a robot that leaves holds nobody up
    k.at(1.5).send(2, Message::Bye);
    k.at(1.7).send(1, reached(g1.plan_id, g1.target.unwrap(), 1));
    assert!(goal(&k.at(1.75).tick(), 1).is_some(), "robot 1 planned again before the next cycle");
}

#[test]
fn a_sure_plan_goes_on_the_wire_and_one_stalled_at_its_start_gives_way_to_its_cluster() {
    use p2x_core::explore::registry::{PredictorSource, StrategyKind, StrategyOptions};
    let truth = Grid::from_ascii(
        "####################
         #........#.........#
         #........#.........#
         #........#.........#
         ###...######...#####
         #..................#
         #..................#
         #..................#
         ####################",
        0.2,
    )
    .unwrap();
    // the corridor seen, the rooms above it not (their doors neither)
    let seen: Vec<String> = truth
        .to_ascii()
        .lines()
        .enumerate()
        .map(|(r, l)| {
            if r < 4 {
                "?".repeat(l.len())
            } else if r == 4 {
                l.replace('.', "?")
            } else {
                l.to_string()
            }
        })
        .collect();
    let observed = Grid::from_ascii(&seen.join("\n"), 0.2).unwrap();
    let options = StrategyOptions { predictor: Some(PredictorSource::GroundTruth), ..Default::default() };
    let truth = Some(std::sync::Arc::new(truth));
    let mut k = Clocked::new(CoordinatorConfig { strategy: StrategyKind::P2Tour, options, truth, ..config() });
    let at = cell_at(6, 2);
    k.join(1, &observed, at);
    let out = k.at(0.5).tick();
    let g1 = goal(&out, 1).expect("planned");
    let plan = g1.plan.clone().expect("a plan beyond the frontier");
    assert_eq!(g1.route.first(), Some(&at), "from the robot");
    assert_eq!(g1.route.last(), Some(&plan.viewpoint), "to the viewpoint");
    // for cells beyond the frontier (the plan may end where its scans see them)
    let unknown = |c: &WireCell| observed.get(CellPos::new(c.row, c.col)) == Some(Cell::Unknown);
    assert!(!plan.targets.is_empty() && plan.targets.iter().all(unknown), "{plan:?}");
    // the robot could not take the first step: its next goal is the cluster
    k.at(0.6).send(1, feedback(g1.plan_id, GoalStatus::Unknown, at, 1));
    let g2 = goal(&k.at(0.65).tick(), 1).expect("planned again before the next cycle");
    assert!(g2.plan.is_none() && g2.target == g1.target, "the plan's cluster: {g2:?}");
    assert_eq!(g2.route.last(), g2.target.as_ref());
    // that done, plans again
    k.at(0.7).send(1, feedback(g2.plan_id, GoalStatus::Cleared, at, 1));
    assert!(goal(&k.at(0.75).tick(), 1).expect("planned again").plan.is_some());
    assert_eq!((k.c.report.replans.unknown, k.c.report.replans.cleared), (1, 1), "{:?}", k.c.report.replans);
}
