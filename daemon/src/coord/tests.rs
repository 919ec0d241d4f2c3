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

fn config() -> CoordinatorConfig {
    CoordinatorConfig { max_runtime_s: 30.0, cycle_every_s: 0.2, ..CoordinatorConfig::default() }
}

fn frame(width: u32) -> MapFrame {
    MapFrame { width, height: 10, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 }
}

fn hello(width: u32) -> Message {
    Message::Hello(Hello { name: "t".into(), frame: frame(width), at: WireCell { row: 1, col: 1 } })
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
    let truth = Grid::from_ascii(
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
    .unwrap();
    let bus = MemoryBus::new();
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let coordinator = {
        let bus = bus.clone();
        let stop = stop.clone();
        std::thread::spawn(move || {
            let cfg = CoordinatorConfig { expect_robots: 2, ..config() };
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
                    let cfg = AgentConfig {
                        id: k as u32 + 1,
                        lidar: LidarConfig { range_m: 2.0, rays: 180 },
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
