//! The agent against a scripted coordinator over the in-memory bus: a
//! refusal from a peer while registered does not end it, and a coordinator
//! that stops listing it gets a new hello at once. Every wait is bounded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use p2x_agent::{run_agent, AgentConfig};
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::memory::MemoryBus;
use p2x_protocol::bus::{Bus, Inbox, Listen, Route};
use p2x_protocol::msg::*;

const WAIT: Duration = Duration::from_secs(10);

fn world() -> Grid {
    Grid::from_ascii("##########\n#........#\n#........#\n##########", 0.2).unwrap()
}

fn status(robots: &[RobotId]) -> Envelope {
    let at = WireCell { row: 1, col: 1 };
    Envelope::new(
        0,
        Message::Status(CoordinatorStatus {
            coordinator: 77,
            cycles: 1,
            cycle_ms: 0.0,
            stages: vec![],
            robots: robots.iter().map(|&robot| RobotStatus { robot, at, path_m: 0.0, goal: None }).collect(),
            known_cells: 0,
            free_cells: 0,
            frontiers: 0,
            open_rooms: 0,
            finished: false,
        }),
    )
}

/// Wait for robot 1's next hello on `uplinks`, answering status `listed` meanwhile.
fn next_hello(bus: &MemoryBus, uplinks: &Inbox, listed: &[RobotId]) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < WAIT {
        bus.send(Route::Status, &status(listed)).unwrap();
        if let Ok(e) = uplinks.recv_timeout(Duration::from_millis(100)) {
            if matches!(e.message, Message::Hello(_)) {
                return true;
            }
        }
    }
    false
}

fn welcome(bus: &MemoryBus) {
    bus.send(Route::Downlink(1), &Envelope::new(1, Message::Welcome(Welcome { coordinator: 77 }))).unwrap();
}

fn finish(bus: &MemoryBus) {
    let done = Goal::end();
    bus.send(Route::Downlink(1), &Envelope::new(1, Message::Goal(done))).unwrap();
}

#[test]
fn a_refusal_while_registered_is_ignored_and_a_dropped_robot_says_hello_again() {
    let truth = world();
    let bus = MemoryBus::new();
    let uplinks = bus.listen(Listen::Uplinks).unwrap();
    let stop = AtomicBool::new(false);
    let cfg = AgentConfig { solo_after_s: 30.0, ..AgentConfig::default() };
    std::thread::scope(|s| {
        let agent = s.spawn(|| run_agent(&bus, &cfg, &truth, CellPos::new(1, 1), &stop));
        assert!(next_hello(&bus, &uplinks, &[1]), "first hello");
        welcome(&bus);
        std::thread::sleep(Duration::from_millis(300));
        // a peer on robot 1's control key: the agent is registered and stays
        let refused = Refused { reason: "forged".into() };
        bus.send(Route::Downlink(1), &Envelope::new(1, Message::Refused(refused))).unwrap();
        std::thread::sleep(Duration::from_millis(1200));
        assert!(!agent.is_finished(), "a forged refusal ended the agent");
        // the coordinator dropped robot 1 (silence, a forged bye): its status no
        // longer lists it, and the agent registers again
        while uplinks.try_recv().is_ok() {}
        assert!(next_hello(&bus, &uplinks, &[]), "the dropped robot said hello again");
        welcome(&bus);
        finish(&bus);
        let t0 = Instant::now();
        while !agent.is_finished() && t0.elapsed() < WAIT {
            std::thread::sleep(Duration::from_millis(20));
        }
        stop.store(true, Ordering::Relaxed);
        let report = agent.join().unwrap().unwrap();
        assert!(report.finished);
    });
}

/// A forged goal whose route leaves the map (found by `p2x chaos`: the agent
/// drove off the map and died allocating for it) is planned on the own map.
#[test]
fn a_goal_whose_route_leaves_the_map_does_not_kill_the_agent() {
    let truth = world();
    let bus = MemoryBus::new();
    let uplinks = bus.listen(Listen::Uplinks).unwrap();
    let stop = AtomicBool::new(false);
    let cfg = AgentConfig { solo_after_s: 30.0, ..AgentConfig::default() };
    std::thread::scope(|s| {
        let agent = s.spawn(|| run_agent(&bus, &cfg, &truth, CellPos::new(1, 1), &stop));
        assert!(next_hello(&bus, &uplinks, &[1]));
        welcome(&bus);
        let far = WireCell { row: u32::MAX - 7, col: u32::MAX - 7 };
        let goal = Goal {
            plan_id: 3,
            target: Some(far),
            room: None,
            alternatives: vec![],
            route: vec![WireCell { row: 1, col: 1 }, far, WireCell { row: 2, col: 2 }],
            expiry_ms: 1000,
            plan: None,
        };
        bus.send(Route::Downlink(1), &Envelope::new(1, Message::Goal(goal))).unwrap();
        let t0 = Instant::now();
        let mut unreachable = false;
        while t0.elapsed() < WAIT && !unreachable {
            bus.send(Route::Status, &status(&[1])).unwrap();
            if let Ok(e) = uplinks.recv_timeout(Duration::from_millis(100)) {
                unreachable = matches!(e.message, Message::Feedback(f) if f.status == GoalStatus::Unreachable);
            }
        }
        assert!(unreachable, "the agent reports the goal unreachable");
        assert!(!agent.is_finished(), "the agent died");
        finish(&bus);
        let t0 = Instant::now();
        while !agent.is_finished() && t0.elapsed() < WAIT {
            std::thread::sleep(Duration::from_millis(20));
        }
        stop.store(true, Ordering::Relaxed);
        assert!(agent.join().unwrap().is_ok());
    });
}
