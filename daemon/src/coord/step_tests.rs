//! The coordinator's state machine on a fake clock: every test steps
//! [`Coordinator::step`] with made-up times and reads what it would send.
//! Nothing sleeps and no bus is involved.

use std::time::{Duration, Instant};

use p2x_agent::tiles::{frame_of, pack_tile};
use p2x_core::Grid;
use p2x_protocol::bus::Route;
use p2x_protocol::msg::*;

use super::step::TOKEN_GRACE;
use super::*;

/// A coordinator and a fake clock.
pub(super) struct Clocked {
    pub(super) c: Coordinator,
    t0: Instant,
    now: Instant,
}

impl Clocked {
    pub(super) fn new(config: CoordinatorConfig) -> Self {
        let t0 = Instant::now();
        Self { c: Coordinator::new(config, 42, t0), t0, now: t0 }
    }
    /// Move the clock to `s` seconds after the start.
    pub(super) fn at(&mut self, s: f64) -> &mut Self {
        self.now = self.t0 + Duration::from_secs_f64(s);
        self
    }
    pub(super) fn step(&mut self, e: Event) -> Outputs {
        self.c.step(e, self.now).unwrap()
    }
    pub(super) fn send(&mut self, id: RobotId, m: Message) -> Outputs {
        self.step(Event::Message(Envelope::new(id, m)))
    }
    pub(super) fn tick(&mut self) -> Outputs {
        self.step(Event::Tick)
    }
    /// Robot `id` joins at `at` with `map` (its first tile and a pose that
    /// reports it).
    pub(super) fn join(&mut self, id: RobotId, map: &Grid, at: WireCell) -> Outputs {
        let mut out =
            self.send(id, Message::Hello(Hello { name: format!("r{id}"), frame: frame_of(map), at, map_seq: 0 }));
        out.send.extend(self.send(id, tile(map, 1)).send);
        out.send.extend(self.send(id, pose(at, 1)).send);
        out
    }
}

/// What `out` sends to robot `id`.
pub(super) fn to(out: &Outputs, id: RobotId) -> Vec<&Message> {
    out.send.iter().filter(|(r, _)| *r == Route::Downlink(id)).map(|(_, e)| &e.message).collect()
}

/// The goal with a target that `out` sends to robot `id`, if any.
pub(super) fn goal(out: &Outputs, id: RobotId) -> Option<Goal> {
    to(out, id).into_iter().find_map(|m| match m {
        Message::Goal(g) if g.target.is_some() => Some(g.clone()),
        _ => None,
    })
}

pub(super) fn tile(map: &Grid, seq: u64) -> Message {
    Message::MapTile(MapTile { seq, tx: 0, ty: 0, packed: pack_tile(map, 0, 0).into() })
}

pub(super) fn pose(at: WireCell, map_seq: u64) -> Message {
    Message::Pose(Pose { seq: map_seq, at, yaw_rad: 0.0, path_m: 0.0, mode: RobotMode::Idle, map_seq })
}

pub(super) fn reached(plan_id: u64, at: WireCell, map_seq: u64) -> Message {
    feedback(plan_id, GoalStatus::Reached, at, map_seq)
}

pub(super) fn feedback(plan_id: u64, status: GoalStatus, at: WireCell, map_seq: u64) -> Message {
    Message::Feedback(Feedback { plan_id, status, at, still_frontier: false, map_seq })
}

/// Whether a goal is at the corridor's left end.
pub(super) fn left_end(g: &Goal) -> bool {
    g.target.is_some_and(|t| t.col < 20)
}

/// The corridor with the end of `g` seen (and walled), the other unknown.
pub(super) fn end_seen(g: &Goal) -> Grid {
    if left_end(g) {
        corridor(true, false)
    } else {
        corridor(false, true)
    }
}

/// Robots 1 and 2 join in the middle of the unknown corridor and are
/// planned at the first cycle (0.5 s): one end each. Their goals.
fn one_end_each(k: &mut Clocked) -> (Goal, Goal) {
    let map = corridor(false, false);
    k.join(1, &map, cell_at(3, 18));
    k.join(2, &map, cell_at(3, 21));
    let out = k.at(0.5).tick();
    let (g1, g2) = (goal(&out, 1).expect("robot 1 planned"), goal(&out, 2).expect("robot 2 planned"));
    assert_ne!(left_end(&g1), left_end(&g2), "the two robots go to different ends: {g1:?} {g2:?}");
    (g1, g2)
}

pub(super) const fn cell_at(row: u32, col: u32) -> WireCell {
    WireCell { row, col }
}

/// A corridor 40 cells long, each end unknown unless said known (then walled).
pub(super) fn corridor(left_known: bool, right_known: bool) -> Grid {
    let end = |known: bool| if known { "#...." } else { "?????" };
    let wall = "#".repeat(40);
    let inner = format!("{}{}{}", end(left_known), ".".repeat(30), end(right_known).chars().rev().collect::<String>());
    let rows: Vec<String> = std::iter::once(wall.clone()).chain(std::iter::repeat_n(inner, 5)).chain([wall]).collect();
    Grid::from_ascii(&rows.join("\n"), 0.2).unwrap()
}

pub(super) fn config() -> CoordinatorConfig {
    CoordinatorConfig { cycle_every_s: 0.5, ..CoordinatorConfig::default() }
}

#[test]
fn a_robot_that_joins_is_welcomed_and_asked_for_its_whole_map() {
    let mut k = Clocked::new(config());
    let out = k.send(
        1,
        Message::Hello(Hello {
            name: "a".into(),
            frame: frame_of(&corridor(false, false)),
            at: cell_at(3, 18),
            map_seq: 0,
        }),
    );
    let sent = to(&out, 1);
    assert!(matches!(sent[0], Message::Welcome(Welcome { coordinator: 42 })), "{sent:?}");
    assert!(matches!(sent[1], Message::ResyncSince(0)), "{sent:?}");
    // a hello repeated at once is welcomed, not asked again
    let again = k.at(0.1).send(
        1,
        Message::Hello(Hello {
            name: "a".into(),
            frame: frame_of(&corridor(false, false)),
            at: cell_at(3, 18),
            map_seq: 0,
        }),
    );
    assert_eq!(to(&again, 1).len(), 1);
    assert_eq!(k.c.robots.len(), 1);
}

#[test]
fn another_protocol_version_is_refused_with_the_reason_at_most_once_a_second() {
    let mut k = Clocked::new(config());
    let refusals = |out: &Outputs| to(out, 9).into_iter().filter(|m| matches!(m, Message::Refused(_))).count();
    let first = k.step(Event::VersionMismatch(9, p2x_protocol::PROTOCOL_VERSION + 1));
    match to(&first, 9)[..] {
        [Message::Refused(r)] => assert!(r.reason.contains("protocol version"), "{}", r.reason),
        ref other => panic!("{other:?}"),
    }
    assert_eq!(refusals(&k.at(0.5).step(Event::VersionMismatch(9, p2x_protocol::PROTOCOL_VERSION + 1))), 0);
    assert_eq!(refusals(&k.at(1.6).step(Event::VersionMismatch(9, p2x_protocol::PROTOCOL_VERSION + 1))), 1);
    assert!(k.c.robots.is_empty(), "a refused robot is not registered");
}

#[test]
fn a_revoked_robot_is_refused_with_the_reason_and_leaves_no_trace() {
    let revoked = [3].into_iter().collect();
    let mut k = Clocked::new(CoordinatorConfig { revoked, ..config() });
    let map = corridor(false, false);
    let out = k.join(3, &map, cell_at(3, 18));
    match to(&out, 3)[..] {
        [Message::Refused(r)] => assert!(r.reason.contains("revoked"), "{}", r.reason),
        ref other => panic!("{other:?}"),
    }
    assert!(k.c.robots.is_empty(), "a revoked robot is not registered");
    assert!(k.c.merged.is_none(), "a revoked robot's hello sets no frame and its tile merges nothing");
    // the others are welcomed as ever
    let out = k.join(1, &map, cell_at(3, 18));
    assert!(matches!(to(&out, 1)[0], Message::Welcome(_)));
}

#[test]
fn a_tile_gap_that_stays_open_for_a_second_asks_for_a_resync() {
    let map = corridor(false, false);
    let mut k = Clocked::new(config());
    k.join(1, &map, cell_at(3, 18));
    k.at(0.2).send(1, tile(&map, 3)); // 2 is lost
    let resyncs = |out: &Outputs| {
        to(out, 1)
            .into_iter()
            .filter_map(|m| if let Message::ResyncSince(s) = m { Some(*s) } else { None })
            .collect::<Vec<_>>()
    };
    assert_eq!(resyncs(&k.at(0.9).tick()), Vec::<u64>::new(), "asked before the gap was a second old");
    assert_eq!(resyncs(&k.at(1.3).tick()), vec![1], "everything after the last tile in order");
    assert_eq!(resyncs(&k.at(1.4).tick()), Vec::<u64>::new(), "asked twice");
    let r = &k.c.robots[&1];
    assert_eq!((r.unrecovered(), r.contiguous_seq()), (1, 3));
    // the tile sent again closes it: recovered, not lost
    k.at(1.5).send(1, tile(&map, 4));
    k.send(1, pose(cell_at(3, 18), 4));
    assert_eq!((k.c.robots[&1].unrecovered(), k.c.robots[&1].recovered()), (0, 1));
}

#[test]
fn a_restarted_robot_numbering_from_zero_again_loses_nothing() {
    let map = corridor(false, false);
    let mut k = Clocked::new(config());
    k.join(1, &map, cell_at(3, 18));
    for seq in 2..=40 {
        k.at(0.1).send(1, tile(&map, seq));
    }
    k.send(1, pose(cell_at(3, 18), 45)); // 41..45 went to nowhere
    k.at(1.3).tick();
    assert_eq!(k.c.robots[&1].unrecovered(), 5, "skipped after a second");
    // killed before it sent them again; the new process says hello with its count
    let hello = Hello { name: "r1".into(), frame: frame_of(&map), at: cell_at(3, 18), map_seq: 2 };
    let out = k.at(2.5).send(1, Message::Hello(hello));
    assert!(to(&out, 1).iter().any(|m| matches!(m, Message::ResyncSince(0))), "asked for all it holds");
    // all it holds comes after its count, then a pose names the last
    k.send(1, tile(&map, 3));
    k.send(1, pose(cell_at(3, 18), 3));
    let r = &k.c.robots[&1];
    assert_eq!((r.unrecovered(), r.recovered()), (0, 5), "recovered by the new process's resend");
    k.at(4.0).tick();
    assert_eq!(k.c.robots[&1].unrecovered(), 0, "and no gap below its count");
}

#[test]
fn a_goal_ends_with_feedback_and_the_last_one_with_the_end() {
    let mut k = Clocked::new(config());
    k.join(1, &corridor(true, false), cell_at(3, 18));
    let out = k.at(0.5).tick();
    let g = goal(&out, 1).expect("a goal at the first cycle");
    assert!(g.target.is_some_and(|t| t.col >= 30), "the only frontier is on the right: {g:?}");
    assert!(out.status.is_some(), "a status every 0.5 s");
    // under way: nothing new
    assert!(goal(&k.at(0.7).tick(), 1).is_none());
    // reached, with the rest of the corridor seen: the end
    let at = g.target.unwrap();
    k.at(2.0).send(1, tile(&corridor(true, true), 2));
    k.send(1, reached(g.plan_id, at, 2));
    let out = k.at(2.1).tick();
    assert!(goal(&out, 1).is_none());
    let status = out.status.as_ref().expect("the end is published at once");
    assert!(status.finished && k.c.finished);
    assert!(
        to(&out, 1).iter().any(|m| matches!(m, Message::Goal(Goal { plan_id: 0, target: None, .. }))),
        "told it is over"
    );
    assert!(!out.stop, "it waits for the robot's bye");
    k.at(2.2).send(1, Message::Bye);
    assert!(k.at(2.5).tick().stop, "every robot has said bye");
}

#[test]
fn a_goal_another_robot_clears_is_cancelled_and_replaced_before_the_next_cycle() {
    // cycles at 0.5 s and 1.0 s; everything below happens between them
    let mut k = Clocked::new(config());
    let (g1, _) = one_end_each(&mut k);
    // robot 2 sees robot 1's end (and not its own) in its next tile
    let merged = k.at(0.55).send(2, tile(&end_seen(&g1), 2));
    let cancelled =
        |out: &Outputs| to(out, 1).iter().any(|m| matches!(m, Message::CancelGoal(id) if *id == g1.plan_id));
    let out = k.tick();
    assert!(cancelled(&merged) || cancelled(&out), "robot 1's goal is cancelled in the step after the tile");
    assert!(!cancelled(&k.at(0.6).tick()), "and only once");
    // robot 1 stops and says so (its own map, tile 1, merged): planned again at once
    k.at(0.65).send(1, feedback(g1.plan_id, GoalStatus::Cleared, cell_at(3, 18), 1));
    let next = goal(&k.tick(), 1).expect("robot 1 has its next plan before the cycle at 1.0 s");
    assert_ne!(left_end(&next), left_end(&g1), "towards the end still unseen: {next:?}");
    assert_eq!(k.c.report.cycles, 1, "no timer cycle ran in between");
}

#[test]
fn a_robot_that_leaves_hands_back_its_side_and_a_silent_one_is_dropped() {
    let cfg =
        CoordinatorConfig { plan: p2x_core::fleet::PlanParams { allocate_rooms: true, ..config().plan }, ..config() };
    let mut k = Clocked::new(cfg);
    let (g1, _) = one_end_each(&mut k);
    k.at(1.0).send(2, Message::Bye);
    assert_eq!(k.c.report.left_reasons.get("said bye"), Some(&1));
    // robot 1 clears its end; the other end, robot 2's, is now its own
    k.at(2.0).send(1, tile(&end_seen(&g1), 2));
    let out = {
        k.send(1, reached(g1.plan_id, g1.target.unwrap(), 2));
        k.at(2.1).tick()
    };
    let next = goal(&out, 1).expect("robot 1 planned again");
    assert_ne!(left_end(&next), left_end(&g1), "robot 1 takes over the end robot 2 left: {next:?}");
    // robot 1 then goes quiet: after the silence timeout it is dropped
    let out = k.at(2.1 + 3.5).tick();
    assert!(k.c.robots.is_empty());
    assert_eq!(k.c.report.left_reasons.get("silent"), Some(&1));
    assert!(out.status.is_some_and(|s| s.robots.is_empty()));
}

#[test]
fn a_shutdown_before_the_end_tells_the_robots_and_the_runtime_limit_stops() {
    let mut k = Clocked::new(CoordinatorConfig { max_runtime_s: 10.0, ..config() });
    k.join(1, &corridor(false, false), cell_at(3, 18));
    assert!(!k.at(9.0).tick().stop);
    assert!(k.at(10.5).tick().stop, "past the runtime limit");
    let out = k.step(Event::Shutdown);
    assert!(out.stop);
    assert!(out
        .send
        .iter()
        .any(|(r, e)| *r == Route::Status && matches!(e.message, Message::Stopping(Stopping { coordinator: 42 }))));
}

#[test]
fn a_robot_whose_token_goes_before_its_last_messages_still_says_bye_and_a_dead_one_leaves() {
    let mut k = Clocked::new(config());
    let map = corridor(false, false);
    k.join(1, &map, cell_at(3, 18));
    k.join(2, &map, cell_at(3, 21));
    k.at(0.5).tick();
    // robot 1's token ends before its last tile and bye arrive
    k.at(1.0).step(Event::Left(1));
    k.tick();
    k.at(1.1).send(1, tile(&corridor(true, false), 2));
    k.send(1, Message::Bye);
    assert_eq!(k.c.report.left_reasons.get("said bye"), Some(&1));
    assert!(k.c.report.drops.is_empty(), "its last messages were merged: {:?}", k.c.report.drops);
    // robot 2's token ends and nothing follows: it leaves after the grace
    k.at(2.0).step(Event::Left(2));
    k.at(2.0 + TOKEN_GRACE.as_secs_f64() / 2.0).tick();
    assert!(k.c.robots.contains_key(&2), "gone before the grace");
    k.at(2.0 + TOKEN_GRACE.as_secs_f64()).tick();
    assert!(k.c.robots.is_empty());
    assert_eq!(k.c.report.left_reasons.get("liveliness token gone"), Some(&1));
}

/// The committed FPUNet on this process's backend, counting the batches and
/// windows that go through it.
struct Counted {
    model: p2x_onnx::OnnxPredictor,
    batches: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    windows: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl p2x_core::predict::Predictor for Counted {
    fn describe(&self) -> String {
        self.model.describe()
    }
    fn window_cells(&self) -> u32 {
        self.model.window_cells()
    }
    fn predict(&mut self, windows: &[u8], n: usize) -> Result<Vec<u8>, p2x_core::predict::PredictError> {
        use std::sync::atomic::Ordering::Relaxed;
        self.batches.fetch_add(1, Relaxed);
        self.windows.fetch_add(n, Relaxed);
        self.model.predict(windows, n)
    }
}

#[test]
fn a_pass_predicts_once_whatever_the_number_of_robots() {
    use p2x_core::explore::registry::{PredictorFactory, PredictorSource, StrategyKind, StrategyOptions};
    use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
    use std::sync::Arc;
    let candidates = p2x_onnx::onnxruntime_candidates(None);
    p2x_onnx::init_backend(&p2x_onnx::BackendRequest::Auto(candidates)).unwrap();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/fpunet.onnx");
    let mut seen = Vec::new();
    for robots in [1u32, 3] {
        let (batches, windows) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
        let (b, w, path) = (batches.clone(), windows.clone(), path.clone());
        let factory: PredictorFactory = Arc::new(move || {
            let model = p2x_onnx::OnnxPredictor::from_file(&path, 128, 1)?;
            Ok(Box::new(Counted { model, batches: b.clone(), windows: w.clone() }))
        });
        let options = StrategyOptions { predictor: Some(PredictorSource::Model(factory)), ..Default::default() };
        let mut k = Clocked::new(CoordinatorConfig { strategy: StrategyKind::P2, options, ..config() });
        let map = corridor(false, false);
        for id in 1..=robots {
            k.join(id, &map, cell_at(3, 18 + id));
        }
        let out = k.at(0.5).tick();
        for id in 1..=robots {
            assert!(goal(&out, id).is_some(), "robot {id} of {robots} planned");
        }
        assert_eq!(k.c.report.decision_ms.len(), robots as usize);
        assert_eq!(k.c.report.pass_prediction_ms.len(), 1, "one prediction for the pass");
        assert_eq!(batches.load(Relaxed), 1, "one batch through the model for {robots} robots");
        seen.push(windows.load(Relaxed));
    }
    assert!(seen[0] > 0 && seen[0] == seen[1], "windows for 1 and 3 robots: {seen:?}");
}

#[test]
fn the_rooms_are_segmented_apart_one_map_at_a_time_and_shown_when_back() {
    let map = corridor(false, false);
    let mut inline = Clocked::new(config());
    let mut apart = Clocked::new(CoordinatorConfig { segment_apart: true, ..config() });
    for k in [&mut inline, &mut apart] {
        k.join(1, &map, cell_at(3, 18));
    }
    assert!(inline.at(0.6).tick().segment.is_none(), "inline: segmented in the cycle");
    let request = apart.at(0.6).tick().segment.expect("apart: a map to segment");
    assert_eq!(request.update, MapUpdate::Whole(map.clone()), "the whole map first");
    assert!(apart.at(1.2).tick().segment.is_none(), "one at a time: the first has not come back");
    let mut worker = RoomSegmenter::default();
    let rooms = worker.segment(request);
    assert!(rooms.open_rooms > 0);
    apart.step(Event::Rooms(rooms.clone()));
    assert_eq!(apart.c.rooms.as_ref(), inline.c.rooms.as_ref(), "the same rooms as inline");
    assert_eq!(apart.c.status(0.0).open_rooms, inline.c.status(0.0).open_rooms);
    let next = apart.at(1.8).tick().segment.expect("back: the next cycle asks again");
    assert_eq!(next.update, MapUpdate::Blocks(vec![]), "nothing merged since");
    // rooms of a map of another size (replaced since) are not taken, and
    // the next request sends the whole map again
    apart.step(Event::Rooms(ObservedRooms { room: vec![0; 3], ..rooms }));
    assert_eq!(apart.c.rooms.as_ref().map(Vec::len), Some(map.len()));
    let again = apart.at(2.4).tick().segment.expect("asked again");
    assert_eq!(again.update, MapUpdate::Whole(map.clone()));
}

#[test]
fn a_pass_over_budget_leaves_the_robots_left_to_the_next_one_in_turn() {
    let map = corridor(false, false);
    // any decision uses up the budget: one robot a pass
    let mut k = Clocked::new(CoordinatorConfig { pass_budget_ms: 1e-3, ..config() });
    for id in 1..=3 {
        k.join(id, &map, cell_at(3, 16 + id));
    }
    let mut order = Vec::new();
    for n in 0..3 {
        let out = k.at(0.6 + 0.01 * f64::from(n)).tick();
        let planned: Vec<RobotId> = (1..=3).filter(|&id| goal(&out, id).is_some()).collect();
        assert_eq!(planned.len(), 1, "pass {n}: {planned:?}");
        order.extend(planned);
    }
    assert_eq!(order, vec![1, 2, 3], "each in turn");
    let mut unbounded = Clocked::new(config());
    for id in 1..=3 {
        unbounded.join(id, &map, cell_at(3, 16 + id));
    }
    let out = unbounded.at(0.6).tick();
    assert_eq!((1..=3).filter(|&id| goal(&out, id).is_some()).count(), 3, "no budget: all in one pass");
}

/// Robot 1's tile `(tx, ty)` of `map`.
pub(super) fn tile_at(map: &Grid, tx: u32, ty: u32, seq: u64) -> Message {
    Message::MapTile(MapTile { seq, tx, ty, packed: pack_tile(map, tx, ty).into() })
}

#[test]
fn the_worker_s_rooms_kept_up_to_date_from_merged_blocks_equal_a_full_segmentation() {
    use p2x_core::rooms::segment::{segment_rooms, SegmentParams};
    use p2x_sim::generate::{generate_building, BuildingParams};
    // an office of several tiles, revealed a random block at a time, the
    // rest at the end
    let truth = generate_building(&BuildingParams::sized(30.0, 20.0), 3);
    let frame = frame_of(&truth);
    let (tiles_x, tiles_y) = frame.tiles();
    assert!(tiles_x * tiles_y >= 4, "{tiles_x}x{tiles_y} tiles");
    let mut seen = Grid::filled(truth.width(), truth.height(), truth.resolution_m(), p2x_core::Cell::Unknown).unwrap();
    let mut k = Clocked::new(CoordinatorConfig { segment_apart: true, ..config() });
    k.join(1, &seen, cell_at(1, 1));
    let mut worker = RoomSegmenter::default();
    let mut rng = p2x_core::rng::SplitMix64::new(7);
    let (mut seq, mut whole, mut blocks) = (1u64, 0, 0);
    for step in 0..40u32 {
        // reveal a block of the truth and send the tiles it touches
        let (w, h) = (truth.width(), truth.height());
        let (r0, c0) = ((rng.next_u64() % u64::from(h)) as u32, (rng.next_u64() % u64::from(w)) as u32);
        let (r0, c0, r1, c1) = if step == 39 { (0, 0, h, w) } else { (r0, c0, (r0 + 40).min(h), (c0 + 60).min(w)) };
        for r in r0..r1 {
            for c in c0..c1 {
                let p = p2x_core::CellPos::new(r, c);
                seen.set(p, truth.get(p).unwrap());
            }
        }
        for ty in r0 / TILE_CELLS..=(r1 - 1) / TILE_CELLS {
            for tx in c0 / TILE_CELLS..=(c1 - 1) / TILE_CELLS {
                seq += 1;
                k.send(1, tile_at(&seen, tx, ty, seq));
            }
        }
        let out = k.at(0.6 * f64::from(step + 1)).tick();
        let Some(request) = out.segment else { continue };
        match &request.update {
            MapUpdate::Whole(_) => whole += 1,
            MapUpdate::Blocks(b) => blocks += usize::from(!b.is_empty()),
        }
        let merged = k.c.merged.clone().unwrap();
        let full = segment_rooms(&merged, &SegmentParams::default());
        let expected = ObservedRooms::of(&merged, &full, &request.frontier);
        let rooms = worker.segment(request);
        assert_eq!(rooms, expected, "step {step}: the worker's rooms equal a full segmentation of the merged map");
        k.step(Event::Rooms(rooms));
    }
    assert_eq!(seen, truth, "the whole floor was revealed");
    assert_eq!(whole, 1, "the whole map is sent once");
    assert!(blocks >= 20, "later requests carry the merged blocks ({blocks})");
}
