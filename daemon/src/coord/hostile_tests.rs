//! Regression tests of hostile and broken input (issue "Trust nothing on
//! the wire"): each one a message that once took the fleet down, sent to a
//! coordinator over the in-memory bus, whose routes name the sender as a
//! Zenoh key does.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use p2x_protocol::bus::memory::MemoryBus;
use p2x_protocol::bus::{Bus, Inbox, Listen, Route};
use p2x_protocol::codec::encode;
use p2x_protocol::msg::*;

use super::tests::within;
use super::*;

const WAIT: Duration = Duration::from_secs(5);

fn frame() -> MapFrame {
    MapFrame { width: 64, height: 64, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 }
}

fn hello_with(frame: MapFrame) -> Message {
    Message::Hello(Hello { name: "t".into(), frame, at: WireCell { row: 1, col: 1 }, map_seq: 0 })
}

/// A coordinator on a fresh memory bus; stop it and take its report with [`Fleet::stop`].
struct Fleet {
    bus: MemoryBus,
    stop: Arc<AtomicBool>,
    handle: std::thread::JoinHandle<CoordinatorReport>,
}

impl Fleet {
    fn start() -> Self {
        let bus = MemoryBus::new();
        let stop = Arc::new(AtomicBool::new(false));
        let (b, s) = (bus.clone(), stop.clone());
        let cfg = CoordinatorConfig { max_runtime_s: 30.0, cycle_every_s: 0.1, ..CoordinatorConfig::default() };
        let status = bus.listen(Listen::Status).unwrap();
        let handle = std::thread::spawn(move || run_coordinator(&b, cfg, &s, &mut |_| {}).unwrap());
        // its first status: it listens from now on
        assert!(status.recv_timeout(WAIT).is_ok(), "the coordinator did not start");
        Self { bus, stop, handle }
    }
    /// Robot `id` says hello with `frame`; its downlink.
    fn join(&self, id: RobotId, frame: MapFrame) -> Inbox {
        let down = self.bus.listen(Listen::Downlink(id)).unwrap();
        self.bus.send(Route::Uplink(id), &Envelope::new(id, hello_with(frame))).unwrap();
        down
    }
    /// Robot `id` says hello, as an agent does, until it is welcomed; its downlink.
    fn register(&self, id: RobotId) -> Inbox {
        let down = self.bus.listen(Listen::Downlink(id)).unwrap();
        let t0 = std::time::Instant::now();
        while t0.elapsed() < WAIT {
            self.bus.send(Route::Uplink(id), &Envelope::new(id, hello_with(frame()))).unwrap();
            while let Ok(e) = down.recv_timeout(Duration::from_millis(100)) {
                if matches!(e.message, Message::Welcome(_)) {
                    return down;
                }
            }
        }
        panic!("robot {id} was not welcomed");
    }
    fn stop(self) -> CoordinatorReport {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap()
    }
}

fn all_occupied_tile(seq: u64) -> Message {
    let states = vec![WireState::Occupied; (TILE_CELLS * TILE_CELLS) as usize];
    Message::MapTile(MapTile { seq, tx: 0, ty: 0, packed: pack_cells(&states).into() })
}

#[test]
fn broken_frames_neither_end_the_daemon_nor_lock_the_fleet() {
    within(Duration::from_secs(60), || {
        let fleet = Fleet::start();
        // width 0 ended the daemon; 4e9 x 4e9 panicked it; NaN locked the frame
        for (id, bad) in [
            (5, MapFrame { width: 0, ..frame() }),
            (6, MapFrame { width: 4_000_000_000, height: 4_000_000_000, ..frame() }),
            (7, MapFrame { resolution_m: f64::NAN, ..frame() }),
        ] {
            let down = fleet.join(id, bad);
            assert!(down.recv_timeout(Duration::from_millis(300)).is_err(), "robot {id} got an answer");
        }
        fleet.register(1); // another real robot still joins
        let report = fleet.stop();
        assert_eq!(report.drops.get("invalid"), Some(&3), "{:?}", report.drops);
    });
}

#[test]
fn a_peer_cannot_speak_for_another_robot() {
    within(Duration::from_secs(60), || {
        let fleet = Fleet::start();
        fleet.register(1);
        // robot 1's header on robot 2's key: walls tiles and a bye
        let bytes = encode(&Envelope::new(1, all_occupied_tile(1))).unwrap();
        fleet.bus.inject_raw(Route::Uplink(2), &bytes);
        fleet.bus.inject_raw(Route::Uplink(2), &encode(&Envelope::new(1, Message::Bye)).unwrap());
        std::thread::sleep(Duration::from_millis(300));
        let report = fleet.stop();
        let merged = report.merged.unwrap();
        assert_eq!(merged.count(p2x_core::Cell::Occupied), 0, "the forged tile was not merged");
        assert_eq!(report.drops.get("spoofed"), Some(&2), "{:?}", report.drops);
        assert!(!report.robots.iter().any(|r| r.robot == 1 && r.left), "the forged bye dropped no robot");
    });
}

#[test]
fn garbage_never_gets_a_robot_refused() {
    within(Duration::from_secs(60), || {
        let fleet = Fleet::start();
        let down = fleet.register(3);
        for garbage in [&[9u8, 3, 0][..], &[0xff; 64], b"P2X", &[]] {
            fleet.bus.inject_raw(Route::Uplink(3), garbage);
        }
        let t0 = std::time::Instant::now();
        while t0.elapsed() < Duration::from_millis(500) {
            if let Ok(e) = down.recv_timeout(Duration::from_millis(50)) {
                assert!(!matches!(e.message, Message::Refused(_)), "garbage got robot 3 refused");
            }
        }
        let report = fleet.stop();
        assert_eq!(report.drops.get("malformed"), Some(&4), "{:?}", report.drops);
    });
}

#[test]
fn forged_sequence_numbers_count_nothing_lost() {
    within(Duration::from_secs(60), || {
        let fleet = Fleet::start();
        fleet.register(1);
        let bus = &fleet.bus;
        bus.send(Route::Uplink(1), &Envelope::new(1, all_occupied_tile(1_000_000_000_000))).unwrap();
        let pose = Pose {
            seq: 1,
            at: WireCell { row: 1, col: 1 },
            yaw_rad: 0.0,
            path_m: 0.0,
            mode: RobotMode::Idle,
            map_seq: u64::MAX,
        };
        bus.send(Route::Uplink(1), &Envelope::new(1, Message::Pose(pose.clone()))).unwrap();
        let outside = Pose { at: WireCell { row: 64, col: 0 }, map_seq: 0, ..pose };
        bus.send(Route::Uplink(1), &Envelope::new(1, Message::Pose(outside))).unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let report = fleet.stop();
        assert_eq!(report.lost_tiles, 0);
        assert_eq!(report.merged.unwrap().count(p2x_core::Cell::Occupied), 0);
        assert_eq!(report.drops.get("seq_window"), Some(&2), "{:?}", report.drops);
        assert_eq!(report.drops.get("out_of_frame"), Some(&1), "{:?}", report.drops);
    });
}

#[test]
fn late_messages_of_a_robot_that_left_are_counted_apart() {
    within(Duration::from_secs(60), || {
        let fleet = Fleet::start();
        fleet.register(1);
        let bus = &fleet.bus;
        bus.send(Route::Uplink(1), &Envelope::new(1, Message::Bye)).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        // what it sent before its bye, arriving after it; and a robot that never came
        bus.send(Route::Uplink(1), &Envelope::new(1, all_occupied_tile(1))).unwrap();
        bus.send(Route::Uplink(2), &Envelope::new(2, all_occupied_tile(1))).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let report = fleet.stop();
        assert_eq!(report.drops.get("after_leaving"), Some(&1), "{:?}", report.drops);
        assert_eq!(report.drops.get("unregistered"), Some(&1), "{:?}", report.drops);
        assert_eq!(report.merged.unwrap().count(p2x_core::Cell::Occupied), 0);
    });
}
