//! The coordinator over the in-memory bus: refusals, and a whole
//! exploration with in-process agents.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use p2x_agent::{run_agent, AgentConfig};
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::memory::MemoryBus;
use p2x_protocol::bus::{Bus, Listen, Route};
use p2x_protocol::msg::*;
use p2x_sim::lidar::LidarConfig;

use super::*;

/// Run `body` on a thread and fail (instead of hanging) if it takes longer than `limit`.
pub(super) fn within(limit: Duration, body: impl FnOnce() + Send + 'static) {
    let (tx, rx) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        body();
        let _ = tx.send(());
    });
    match rx.recv_timeout(limit) {
        Ok(()) => handle.join().unwrap(),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => std::panic::resume_unwind(handle.join().unwrap_err()),
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => panic!("test still running after {limit:?}"),
    }
}

fn config() -> CoordinatorConfig {
    CoordinatorConfig { max_runtime_s: 30.0, cycle_every_s: 0.2, ..CoordinatorConfig::default() }
}

fn frame(width: u32) -> MapFrame {
    MapFrame { width, height: 10, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 }
}

fn hello(width: u32) -> Message {
    Message::Hello(Hello { name: "t".into(), frame: frame(width), at: WireCell { row: 1, col: 1 }, map_seq: 0 })
}

/// Run a coordinator on `bus` in a thread until `stop` is set.
fn spawn(bus: MemoryBus, stop: std::sync::Arc<AtomicBool>) -> std::thread::JoinHandle<CoordinatorReport> {
    std::thread::spawn(move || run_coordinator(&bus, config(), &stop, &mut |_| {}).unwrap())
}

fn refusal(inbox: &p2x_protocol::bus::Inbox) -> String {
    loop {
        match inbox.recv_timeout(Duration::from_secs(5)).expect("no answer").message {
            Message::Refused(r) => return r.reason,
            _ => continue,
        }
    }
}

#[test]
fn another_protocol_version_or_map_frame_is_refused_with_the_reason() {
    within(Duration::from_secs(60), another_protocol_version_or_map_frame_is_refused_with_the_reason_body);
}

fn another_protocol_version_or_map_frame_is_refused_with_the_reason_body() {
    let bus = MemoryBus::new();
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let handle = spawn(bus.clone(), stop.clone());
    let to_7 = bus.listen(Listen::Downlink(7)).unwrap();
    let mut newer = Envelope::new(7, hello(20));
    newer.version = p2x_protocol::PROTOCOL_VERSION + 1;
    bus.inject_raw(Route::Uplink(7), &p2x_protocol::codec::encode(&newer).unwrap());
    let reason = refusal(&to_7);
    assert!(reason.contains("protocol version"), "{reason}");
    // the first robot fixes the fleet's frame; another frame is refused
    let to_1 = bus.listen(Listen::Downlink(1)).unwrap();
    let to_2 = bus.listen(Listen::Downlink(2)).unwrap();
    bus.send(Route::Uplink(1), &Envelope::new(1, hello(20))).unwrap();
    assert!(matches!(to_1.recv_timeout(Duration::from_secs(5)).unwrap().message, Message::Welcome(_)));
    bus.send(Route::Uplink(2), &Envelope::new(2, hello(30))).unwrap();
    assert!(refusal(&to_2).contains("map frame"));
    stop.store(true, Ordering::Relaxed);
    let report = handle.join().unwrap();
    assert!(report.dropped_messages >= 1, "the other version was counted");
}

#[test]
fn two_in_process_agents_explore_over_the_memory_bus() {
    within(Duration::from_secs(60), two_in_process_agents_explore_over_the_memory_bus_body);
}

fn two_in_process_agents_explore_over_the_memory_bus_body() {
    let truth = two_rooms();
    let bus = MemoryBus::new();
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let coordinator = {
        let bus = bus.clone();
        let stop = stop.clone();
        std::thread::spawn(move || {
            // claims of 1 m on this 6 m floor: the first pass has a goal for
            // each robot, however fast the first one then walks
            let plan = p2x_core::fleet::PlanParams { claim_radius_m: 1.0, ..config().plan };
            let cfg = CoordinatorConfig { expect_robots: 2, plan, ..config() };
            run_coordinator(&bus, cfg, &stop, &mut |_| {}).unwrap()
        })
    };
    let agent_stop = AtomicBool::new(false);
    let reports: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = [CellPos::new(2, 2), CellPos::new(3, 2)]
            .into_iter()
            .enumerate()
            .map(|(k, start)| {
                let (bus, truth, agent_stop) = (&bus, &truth, &agent_stop);
                s.spawn(move || {
                    // 50 moves a second: the first robot cannot cover the
                    // floor (≥ 0.6 s) before the second's first map (sent
                    // within 0.1 s of its welcome) is merged and planned on
                    let cfg = AgentConfig {
                        id: k as u32 + 1,
                        lidar: LidarConfig { range_m: 2.0, rays: 180 },
                        step_hz: 50.0,
                        ..AgentConfig::default()
                    };
                    run_agent(bus, &cfg, truth, start, agent_stop).unwrap()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let report = coordinator.join().unwrap();
    assert!(report.finished, "exploration finished");
    assert!(reports.iter().all(|r| r.finished), "both agents were told");
    let merged = report.merged.unwrap();
    let free = truth.count(p2x_core::Cell::Free);
    assert_eq!(merged.count(p2x_core::Cell::Free), free, "every free cell was seen");
    assert_eq!(report.lost_tiles, 0);
    assert!(reports.iter().all(|r| r.goals > 0), "both robots worked");
}

/// A stand-in for a real robot: it publishes range scans (marched on the
/// ground truth) on its sensor route and drives along the goals' routes.
fn bridge(bus: &MemoryBus, truth: &Grid, id: RobotId, start: CellPos, stop: &AtomicBool) {
    let goals = bus.listen(Listen::Downlink(id)).unwrap();
    let (mut at, mut route) = (start, std::collections::VecDeque::new());
    let res = truth.resolution_m();
    let mut seq = 0;
    while !stop.load(Ordering::Relaxed) {
        while let Ok(e) = goals.try_recv() {
            match e.message {
                Message::Goal(g) if g.target.is_none() => return,
                Message::Goal(g) => route = g.route.iter().skip(1).map(|c| CellPos::new(c.row, c.col)).collect(),
                Message::CancelGoal(_) => route.clear(),
                _ => {}
            }
        }
        if let Some(next) = route.pop_front() {
            at = next;
        }
        let (x, y) = truth.cell_to_world(at);
        let ranges: Vec<f32> = (0..180)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 180.0;
                let mut d = 0.0;
                while d < 2.0 {
                    d += res / 4.0;
                    match truth.world_to_cell(x + d * a.cos(), y + d * a.sin()).and_then(|c| truth.get(c)) {
                        Some(p2x_core::Cell::Free) => {}
                        _ => return d as f32,
                    }
                }
                f32::INFINITY
            })
            .collect();
        seq += 1;
        let scan = Scan {
            seq,
            x_m: x,
            y_m: y,
            yaw_rad: 0.0,
            angle_min_rad: 0.0,
            angle_increment_rad: std::f64::consts::TAU / 180.0,
            range_max_m: 2.0,
            ranges_m: ranges,
        };
        bus.send(Route::Sensor(id), &Envelope::new(id, Message::Scan(scan))).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_bridged_robot_explores_from_its_own_scans() {
    within(Duration::from_secs(60), a_bridged_robot_explores_from_its_own_scans_body);
}

fn a_bridged_robot_explores_from_its_own_scans_body() {
    let truth = Grid::from_ascii(
        "
        ####################
        #........#.........#
        #........#.........#
        #..................#
        #........#.........#
        ####################",
        0.2,
    )
    .unwrap();
    let bus = MemoryBus::new();
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let coordinator = spawn(bus.clone(), stop.clone());
    let quit = AtomicBool::new(false);
    let blank = p2x_sim::mission::blank_like(&truth);
    let report = std::thread::scope(|s| {
        s.spawn(|| bridge(&bus, &truth, 1, CellPos::new(2, 2), &quit));
        let agent = s.spawn(|| {
            let cfg = AgentConfig { lidar: LidarConfig { range_m: 2.0, rays: 180 }, ..AgentConfig::default() };
            p2x_agent::runner::run_with(&bus, &cfg, p2x_agent::runner::Sensing::Bridge { frame: &blank }, &quit)
        });
        let r = agent.join().unwrap().unwrap();
        quit.store(true, Ordering::Relaxed);
        r
    });
    let c = coordinator.join().unwrap();
    assert!(report.finished && c.finished);
    let merged = c.merged.unwrap();
    // real scans are not the simulator's cell traversal: a ray grazing a wall
    // end marks the free cell beside it occupied (obstacles win over free, so
    // walls never get holes), but the map is the building and nothing is invented
    let seen = truth
        .cells()
        .iter()
        .zip(merged.cells())
        .filter(|(t, m)| **t == p2x_core::Cell::Free && **m == p2x_core::Cell::Free)
        .count();
    assert!(seen as f64 >= 0.9 * truth.count(p2x_core::Cell::Free) as f64, "{}", merged.to_ascii());
    let invented = truth
        .cells()
        .iter()
        .zip(merged.cells())
        .filter(|(t, m)| **t != p2x_core::Cell::Free && **m == p2x_core::Cell::Free)
        .count();
    assert_eq!(invented, 0, "{}", merged.to_ascii());
    assert!(report.path_m > 1.0, "the robot drove to the far room");
}

fn entry() -> RobotEntry {
    let now = std::time::Instant::now();
    RobotEntry::new(1, "r".into(), CellPos::new(0, 0), Box::new(p2x_core::explore::Nearest), now)
}

#[test]
fn reported_tiles_that_never_arrive_go_stale_and_are_skipped() {
    let t0 = std::time::Instant::now();
    let mut r = entry();
    r.report_seq(3, t0);
    assert!(!r.has_map());
    assert_eq!(r.stale_gap(t0 + Duration::from_millis(500)), None, "not stale yet");
    // nothing else arrives: after a second the three are counted and skipped
    assert_eq!(r.stale_gap(t0 + Duration::from_millis(1100)), Some(3));
    assert!(r.has_map());
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(5)), None, "asked once");
}

#[test]
fn a_gap_closed_in_time_is_not_lost() {
    let t0 = std::time::Instant::now();
    let mut r = entry();
    assert!(matches!(r.sequence(1, t0), registry::SeqEvent::InOrder));
    assert!(matches!(r.sequence(3, t0), registry::SeqEvent::Gap));
    r.report_seq(3, t0);
    assert!(matches!(r.sequence(2, t0), registry::SeqEvent::Late));
    assert!(r.has_map());
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(2)), None);
    // a gap left open after the last tile (no tile comes to trigger the check)
    assert!(matches!(r.sequence(5, t0), registry::SeqEvent::Gap));
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(2)), Some(1));
    assert_eq!(r.contiguous_seq(), 5);
}

#[test]
fn tiles_skipped_then_resent_by_a_resync_are_not_lost() {
    let t0 = std::time::Instant::now();
    let mut r = entry();
    // a restarted coordinator: the robot's numbering is at 500 already
    r.resync_requested();
    r.report_seq(500, t0);
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(2)), Some(500));
    assert_eq!((r.unrecovered(), r.recovered()), (500, 0));
    r.resync_requested();
    // the resync: every tile again, numbered on, and a pose naming the last
    for seq in 501..=540 {
        r.sequence(seq, t0);
    }
    assert_eq!(r.unrecovered(), 500, "not done until the robot reports past the resync");
    r.report_seq(540, t0);
    assert_eq!((r.unrecovered(), r.recovered()), (0, 500));
    // a gap that no resync fills stays lost
    r.report_seq(545, t0);
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(4)), Some(5));
    assert_eq!(r.summary(true).lost_tiles, 5);
}

#[test]
fn a_robot_restarted_during_a_resync_recovers_by_its_hello() {
    let t0 = std::time::Instant::now();
    let mut r = entry();
    for seq in 1..=300 {
        r.sequence(seq, t0);
    }
    // the tiles after 300 were sent to a coordinator that died
    r.report_seq(315, t0);
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(2)), Some(15));
    r.resync_requested();
    // the robot is killed before it sent them again; its new process numbers
    // from 0, says hello with its count, and sends all it holds after it
    r.restart_sequence(4, t0);
    for seq in 5..=40 {
        assert!(matches!(r.sequence(seq, t0), registry::SeqEvent::InOrder), "{seq}");
    }
    assert_eq!(r.unrecovered(), 15, "not until it reports past its hello");
    r.report_seq(40, t0);
    assert_eq!((r.unrecovered(), r.recovered()), (0, 15));
    assert!(r.has_map());
    // a process that lived on through a partition (numbering at 900): the
    // tiles it sent meanwhile count as skipped until its resend has come
    r.restart_sequence(900, t0);
    assert_eq!(r.unrecovered(), 860);
    assert!(matches!(r.sequence(901, t0), registry::SeqEvent::InOrder));
    r.report_seq(901, t0);
    assert_eq!((r.unrecovered(), r.recovered()), (0, 875));
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(9)), None, "no gap below its hello");
}

#[test]
fn sequence_numbers_at_the_top_of_the_range_do_not_overflow() {
    let t0 = std::time::Instant::now();
    let mut r = entry();
    r.restart_sequence(u64::MAX - 1, t0);
    assert!(matches!(r.sequence(u64::MAX, t0), registry::SeqEvent::InOrder));
    r.restart_sequence(u64::MAX, t0);
    r.report_seq(u64::MAX, t0);
    assert!(matches!(r.sequence(u64::MAX, t0), registry::SeqEvent::Late));
    assert_eq!(r.stale_gap(t0 + Duration::from_secs(9)), None);
}

/// Hellos from the wire that jump to the top of the range and back again
/// count the skipped tiles up to the top, never past it.
#[test]
fn skipped_tiles_counted_by_hellos_stop_at_the_top_of_the_range() {
    let t0 = std::time::Instant::now();
    let mut r = entry();
    r.restart_sequence(u64::MAX, t0);
    r.restart_sequence(0, t0);
    r.restart_sequence(u64::MAX, t0);
    assert_eq!(r.unrecovered(), u64::MAX);
}

#[test]
fn a_rejoining_robot_continues_its_path_and_counters() {
    let mut before = entry();
    before.assign(1, CellPos::new(1, 1), vec![], vec![], None);
    before.pose(CellPos::new(0, 1), 12.0);
    let left = before.summary(true);
    // a restarted agent: its own odometry starts again at 0
    let mut restarted = entry();
    restarted.rejoin(&left);
    restarted.pose(CellPos::new(0, 2), 0.5);
    assert_eq!((restarted.path_m, restarted.goals), (12.5, 1));
    // a process that lived through a partition reports its whole path
    let mut lived = entry();
    lived.rejoin(&left);
    lived.pose(CellPos::new(0, 2), 14.0);
    assert_eq!(lived.path_m, 14.0);
    // the old trail, the hello cell, the new pose
    assert_eq!(lived.summary(false).trail.len(), 4, "the trail goes on");
}

/// Two rooms joined by a corridor, doors on both sides (also the lockstep test's floor).
pub(crate) fn two_rooms() -> Grid {
    Grid::from_ascii(
        "
    ##############################
    #............#...............#
    #............#...............#
    #............................#
    #............#...............#
    ######.#######...............#
    #............#######.#########
    #............................#
    ##############################",
        0.2,
    )
    .unwrap()
}

#[test]
fn a_robot_s_next_tour_starts_at_its_cluster_or_at_its_plan_s_viewpoint() {
    let mut r = entry();
    assert_eq!(r.tour_start(0.2), (r.at, 0.0), "idle: where it stands");
    let at = r.at;
    let route = vec![at, CellPos::new(at.row, at.col + 1), CellPos::new(at.row, at.col + 2)];
    r.assign(1, CellPos::new(at.row, at.col + 1), route.clone(), vec![], None);
    assert_eq!(r.tour_start(0.2).0, CellPos::new(at.row, at.col + 1), "a cluster goal: its cluster");
    r.assign(2, CellPos::new(at.row, at.col + 1), route, vec![], Some(vec![7]));
    let (start, m) = r.tour_start(0.2);
    assert_eq!(start, CellPos::new(at.row, at.col + 2), "a plan: its viewpoint");
    assert!((m - 0.4).abs() < 1e-9);
}
