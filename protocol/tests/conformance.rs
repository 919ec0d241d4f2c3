//! One conformance suite, run against every `Bus` backend: in-memory,
//! Zenoh peers over loopback TCP, iceoryx2 shared memory. Every wait has a
//! timeout.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use p2x_protocol::bus::iceoryx::IceoryxBus;
use p2x_protocol::bus::memory::MemoryBus;
use p2x_protocol::bus::zenoh::{free_loopback_port, ZenohBus, ZenohMode, MAX_DECLARED_KEYS};
use p2x_protocol::bus::{Bus, Inbox, Listen, Presence, Route};
use p2x_protocol::msg::*;

const WAIT: Duration = Duration::from_secs(10);

fn fleet(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!("conf{tag}{}x{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

/// Two Zenoh peers of `fleet` over loopback TCP: the one that listens
/// (coordinator side) and the one that connects to it.
fn zenoh_pair(fleet: &str) -> (ZenohBus, ZenohBus) {
    let port = free_loopback_port().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let coord = ZenohBus::open(fleet, &ZenohMode::Peer { listen: vec![endpoint.clone()], connect: vec![] }).unwrap();
    let robot = ZenohBus::open(fleet, &ZenohMode::Peer { listen: vec![], connect: vec![endpoint] }).unwrap();
    (coord, robot)
}

/// (coordinator side, robot side) of one fleet.
fn pair(backend: &str) -> (Box<dyn Bus>, Box<dyn Bus>) {
    match backend {
        "memory" => {
            let a = MemoryBus::new();
            (Box::new(a.clone()), Box::new(a))
        }
        "zenoh" => {
            let (coord, robot) = zenoh_pair(&fleet("z"));
            (Box::new(coord), Box::new(robot))
        }
        "iceoryx2" => {
            let f = fleet("i");
            (Box::new(IceoryxBus::open(&f).unwrap()), Box::new(IceoryxBus::open(&f).unwrap()))
        }
        other => panic!("no backend {other}"),
    }
}

fn tile(seq: u64, bytes: usize) -> Message {
    Message::MapTile(MapTile { seq, tx: 0, ty: 0, packed: vec![(seq % 251) as u8; bytes].into() })
}

/// The robot repeats `Hello` until the coordinator hears one (links can
/// drop what is sent in their first moments): the readiness handshake.
fn handshake(coord_in: &Inbox, robot: &dyn Bus, id: RobotId) {
    let frame = MapFrame { width: 10, height: 10, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
    let hello = Envelope::new(
        id,
        Message::Hello(Hello { name: "r".into(), frame, at: WireCell { row: 1, col: 1 }, map_seq: 0 }),
    );
    let t0 = Instant::now();
    loop {
        robot.send(Route::Uplink(id), &hello).unwrap();
        if let Ok(e) = coord_in.recv_timeout(Duration::from_millis(100)) {
            if matches!(e.message, Message::Hello(_)) && e.robot == id {
                break;
            }
        }
        assert!(t0.elapsed() < WAIT, "no handshake");
    }
    // drain repeated hellos
    while coord_in.recv_timeout(Duration::from_millis(200)).is_ok() {}
}

/// Large tiles borrow their receive buffer where the backend can (iceoryx2
/// up to `MAX_HELD` samples at a time, Zenoh when the payload is one
/// buffer), and a consumer that keeps them all still gets each one whole;
/// a buffer released is lent again.
fn large_tiles_borrow_their_buffers(backend: &str, coord_in: &Inbox, robot: &dyn Bus) {
    let large = 256 << 10;
    let receive = |want: u64| match coord_in.recv_timeout(WAIT).unwrap().message {
        Message::MapTile(t) => {
            assert_eq!(t.seq, want, "{backend}: out of order");
            assert_eq!(t.packed.len(), large);
            assert!(t.packed.iter().all(|&b| b == (want % 251) as u8), "{backend}: tile {want} altered");
            t
        }
        m => panic!("{backend}: unexpected {m:?}"),
    };
    for seq in 10..22u64 {
        robot.send(Route::Uplink(1), &Envelope::new(1, tile(seq, large))).unwrap();
    }
    let kept: Vec<MapTile> = (10..22u64).map(receive).collect();
    let held = kept.iter().filter(|t| t.packed.is_held()).count();
    let lent = match backend {
        "iceoryx2" => p2x_protocol::bus::iceoryx::MAX_HELD,
        "zenoh" => kept.len(),
        _ => 0,
    };
    assert_eq!(held, lent, "{backend}: tiles borrowing their buffers");
    drop(kept);
    robot.send(Route::Uplink(1), &Envelope::new(1, tile(30, large))).unwrap();
    assert_eq!(receive(30).packed.is_held(), lent > 0, "{backend}: a released buffer is lent again");
}

fn suite(backend: &str) {
    let (coord, robot) = pair(backend);
    let coord_in = coord.listen(Listen::Uplinks).unwrap();
    let robot_in = robot.listen(Listen::Downlink(1)).unwrap();
    let other_in = robot.listen(Listen::Downlink(2)).unwrap();
    let status_a = robot.listen(Listen::Status).unwrap();
    let status_b = coord.listen(Listen::Status).unwrap();
    let uplink_3 = robot.listen(Listen::Uplink(3)).unwrap();
    handshake(&coord_in, robot.as_ref(), 1);

    // uplink: 2000 tiles, none lost, in order
    for seq in 1..=2000u64 {
        robot.send(Route::Uplink(1), &Envelope::new(1, tile(seq, 1024))).unwrap();
    }
    for want in 1..=2000u64 {
        let e = coord_in.recv_timeout(WAIT).unwrap_or_else(|_| panic!("{backend}: tile {want} lost"));
        assert_eq!(e.robot, 1);
        match e.message {
            Message::MapTile(t) => assert_eq!(t.seq, want, "{backend}: out of order"),
            m => panic!("{backend}: unexpected {m:?}"),
        }
    }

    // a 1 MiB message goes through whole
    robot.send(Route::Uplink(1), &Envelope::new(1, tile(7, 1 << 20))).unwrap();
    match coord_in.recv_timeout(WAIT).unwrap().message {
        Message::MapTile(t) => assert_eq!(t.packed.len(), 1 << 20),
        m => panic!("{m:?}"),
    }
    large_tiles_borrow_their_buffers(backend, &coord_in, robot.as_ref());

    // downlink reaches its robot only
    let goal = Goal {
        plan_id: 5,
        target: Some(WireCell { row: 2, col: 3 }),
        room: None,
        alternatives: vec![],
        route: vec![],
        expiry_ms: 1,
        plan: None,
    };
    coord.send(Route::Downlink(1), &Envelope::new(1, Message::Goal(goal.clone()))).unwrap();
    assert_eq!(robot_in.recv_timeout(WAIT).unwrap().message, Message::Goal(goal));
    assert!(other_in.recv_timeout(Duration::from_millis(300)).is_err(), "{backend}: robot 2 heard robot 1's goal");

    // status reaches every listener
    let status = CoordinatorStatus {
        coordinator: 1,
        cycles: 3,
        cycle_ms: 1.0,
        stages: vec![],
        robots: vec![],
        known_cells: 0,
        free_cells: 0,
        frontiers: 0,
        open_rooms: 0,
        finished: false,
    };
    coord.send(Route::Status, &Envelope::new(0, Message::Status(status.clone()))).unwrap();
    for inbox in [&status_a, &status_b] {
        assert_eq!(inbox.recv_timeout(WAIT).unwrap().message, Message::Status(status.clone()));
    }
    assert!(coord.counters().received >= 2001);
    assert_eq!(coord.counters().malformed, 0);

    // one robot's uplink: that robot's messages only, the others skipped
    // and not counted as dropped (robot 1's 2000 tiles above too)
    for id in [4, 3] {
        coord.send(Route::Uplink(id), &Envelope::new(id, tile(u64::from(id), 64))).unwrap();
    }
    let e = uplink_3.recv_timeout(WAIT).unwrap_or_else(|_| panic!("{backend}: robot 3's tile lost"));
    assert_eq!((e.robot, e.message), (3, tile(3, 64)), "{backend}");
    assert!(uplink_3.recv_timeout(Duration::from_millis(300)).is_err(), "{backend}: heard another robot");
    assert_eq!(robot.counters().dropped(), 0, "{backend}");

    // presence where the backend has it
    if let Some(events) = coord.presence().unwrap() {
        let token = robot.announce(9).unwrap().expect("a backend with presence gives tokens");
        let deadline = Instant::now() + WAIT;
        loop {
            match events.recv_timeout(WAIT) {
                Ok(Presence::Joined(9)) => break,
                Ok(_) => {}
                Err(_) => panic!("{backend}: no join"),
            }
            assert!(Instant::now() < deadline);
        }
        drop(token);
        loop {
            match events.recv_timeout(WAIT) {
                Ok(Presence::Left(9)) => break,
                Ok(_) => {}
                Err(_) => panic!("{backend}: no leave"),
            }
        }
    } else {
        assert!(robot.announce(9).unwrap().is_none());
    }
}

#[test]
fn memory_backend_conforms() {
    suite("memory");
}

#[test]
fn zenoh_backend_conforms() {
    suite("zenoh");
}

#[test]
fn iceoryx2_backend_conforms() {
    suite("iceoryx2");
}

/// A direct inbox ([`Bus::listen_direct`]) read by a thread and by a tokio
/// task on every backend: messages in order and whole (a tile built in
/// place by `send_tile` equal to the one `send` sends), a task woken by a
/// message sent from another thread, and the end once its bus is dropped.
fn direct_inboxes_deliver_to_their_reader(backend: &str) {
    let (coord, robot) = pair(backend);
    let coord_in = coord.listen_direct(Listen::Uplinks).unwrap();
    handshake(&coord_in, robot.as_ref(), 1);
    // read as they come: a direct inbox's senders wait while it is full
    for seq in 1..=600u64 {
        robot.send(Route::Uplink(1), &Envelope::new(1, tile(seq, 1024))).unwrap();
        let e = coord_in.recv_timeout(WAIT).unwrap_or_else(|_| panic!("{backend}: tile {seq} lost"));
        assert_eq!(e.message, tile(seq, 1024), "{backend}: out of order or altered");
    }
    for len in [100, 1 << 20] {
        let head = p2x_protocol::codec::TileHead { robot: 1, seq: 700, tx: 0, ty: 0 };
        robot.send_tile(Route::Uplink(1), head, len, &mut |w| w.put_repeated((700 % 251) as u8, len)).unwrap();
        let e = coord_in.recv_timeout(WAIT).unwrap();
        assert_eq!((e.robot, e.message), (1, tile(700, len)), "{backend}: a tile built in place, {len} bytes");
    }
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let got = std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(Duration::from_millis(100));
            robot.send(Route::Uplink(1), &Envelope::new(1, Message::Bye)).unwrap();
        });
        runtime.block_on(async { tokio::time::timeout(WAIT, coord_in.next()).await })
    });
    assert_eq!(got.expect("the task was never woken").map(|e| e.message), Some(Message::Bye), "{backend}");
    if backend == "iceoryx2" {
        drop(coord);
        let end = coord_in.recv_timeout(WAIT).unwrap_err();
        assert_eq!(end, std::sync::mpsc::RecvTimeoutError::Disconnected, "ends with its bus");
    }
}

#[test]
fn direct_inboxes_conform_on_every_backend() {
    for backend in ["memory", "zenoh", "iceoryx2"] {
        direct_inboxes_deliver_to_their_reader(backend);
    }
}

/// `n` iceoryx2 buses of `fleet`, each listening to the status.
fn status_listeners(fleet: &str, n: usize) -> Vec<(IceoryxBus, Inbox)> {
    (0..n)
        .map(|_| {
            let bus = IceoryxBus::open(fleet).unwrap();
            let inbox = bus.listen(Listen::Status).unwrap();
            (bus, inbox)
        })
        .collect()
}

/// Open files of this process.
fn open_files() -> usize {
    std::fs::read_dir("/proc/self/fd").map(|d| d.count()).unwrap_or(0)
}

/// Every iceoryx2 notifier holds a connection to each listener of its
/// event, so a bus keeps none it does not send with: 60 status listeners
/// (robots, viewers) hold a bounded number of files each, not one per
/// other listener.
#[test]
fn iceoryx2_listeners_hold_a_bounded_number_of_files_each() {
    let f = fleet("fd");
    let sender = IceoryxBus::open(&f).unwrap();
    sender.send(Route::Status, &Envelope::new(0, Message::Stopping(Stopping { coordinator: 1 }))).unwrap();
    let before = open_files();
    let listeners = status_listeners(&f, 60);
    let per_listener = open_files().saturating_sub(before) as f64 / 60.0;
    eprintln!("{per_listener:.1} files per status listener");
    assert!(per_listener <= 30.0, "{per_listener} files per status listener");
    sender.send(Route::Status, &Envelope::new(0, Message::Stopping(Stopping { coordinator: 2 }))).unwrap();
    for (_, inbox) in &listeners {
        assert_eq!(inbox.recv_timeout(WAIT).unwrap().message, Message::Stopping(Stopping { coordinator: 2 }));
    }
}

/// iceoryx2 receivers wait without a timeout; a bus that is dropped wakes
/// its own, which end and close their inboxes, while another bus's
/// receiver on the same service, woken too, goes on receiving.
#[test]
fn iceoryx2_receivers_end_when_their_bus_is_dropped() {
    let f = fleet("w");
    let (staying, leaving) = (IceoryxBus::open(&f).unwrap(), IceoryxBus::open(&f).unwrap());
    let kept = staying.listen(Listen::Uplinks).unwrap();
    let ended = leaving.listen(Listen::Uplinks).unwrap();
    let sender = IceoryxBus::open(&f).unwrap();
    sender.send(Route::Uplink(1), &Envelope::new(1, Message::Bye)).unwrap();
    assert_eq!(kept.recv_timeout(WAIT).unwrap().message, Message::Bye);
    assert_eq!(ended.recv_timeout(WAIT).unwrap().message, Message::Bye);
    drop(leaving);
    assert_eq!(ended.recv_timeout(WAIT).unwrap_err(), std::sync::mpsc::RecvTimeoutError::Disconnected);
    sender.send(Route::Uplink(1), &Envelope::new(1, Message::Bye)).unwrap();
    assert_eq!(kept.recv_timeout(WAIT).unwrap().message, Message::Bye, "the other bus still receives");
    // buses dropped together each make a notifier to wake their own: the
    // status service, with 4 senders, takes more than 4 notifiers then
    let viewers = status_listeners(&f, 8);
    let _status_senders: Vec<IceoryxBus> = (0..4)
        .map(|_| {
            let bus = IceoryxBus::open(&f).unwrap();
            bus.send(Route::Status, &Envelope::new(0, Message::Stopping(Stopping { coordinator: 1 }))).unwrap();
            bus
        })
        .collect();
    let (buses, inboxes): (Vec<IceoryxBus>, Vec<Inbox>) = viewers.into_iter().unzip();
    for inbox in &inboxes {
        for _ in 0..4 {
            assert!(matches!(inbox.recv_timeout(WAIT).unwrap().message, Message::Stopping(_)));
        }
    }
    drop(buses);
    for inbox in &inboxes {
        assert_eq!(inbox.recv_timeout(WAIT).unwrap_err(), std::sync::mpsc::RecvTimeoutError::Disconnected);
    }
}

#[test]
fn bad_bytes_are_dropped_and_counted() {
    let bus = MemoryBus::new();
    let inbox = bus.listen(Listen::Uplinks).unwrap();
    bus.inject_raw(Route::Uplink(1), &[1, 2, 3, 255, 255, 255]);
    bus.inject_raw(Route::Uplink(1), &[]);
    let mut other_version = Envelope::new(1, Message::Bye);
    other_version.version += 1;
    bus.inject_raw(Route::Uplink(1), &p2x_protocol::codec::encode(&other_version).unwrap());
    bus.send(Route::Uplink(1), &Envelope::new(1, Message::Bye)).unwrap();
    assert_eq!(inbox.recv_timeout(WAIT).unwrap().message, Message::Bye);
    assert!(inbox.recv_timeout(Duration::from_millis(50)).is_err());
    let c = bus.counters();
    assert_eq!((c.received, c.malformed, c.wrong_version), (1, 2, 1));
}

/// Over real Zenoh sessions the key names the sender: another robot's
/// header, a kind the key does not carry and oversize payloads are dropped
/// (the last by Zenoh itself while reassembling, before any copy of ours).
#[test]
fn zenoh_drops_spoofed_misrouted_and_oversize_messages() {
    let f = fleet("s");
    let (coord, peer) = zenoh_pair(&f);
    let inbox = coord.listen(Listen::Uplinks).unwrap();
    handshake(&inbox, &peer, 2);
    let key = |id: u32, kind: &str| p2x_protocol::keys::robot_key(&f, id, kind);
    let bye_of_1 = p2x_protocol::codec::encode(&Envelope::new(1, Message::Bye)).unwrap();
    peer.put_raw(&key(2, "bye"), bye_of_1.clone()).unwrap(); // robot 1's bye on robot 2's key
    peer.put_raw(&key(1, "map"), bye_of_1).unwrap(); // a bye on the map key
    peer.put_raw(&key(1, "map"), vec![0u8; 16 << 20]).unwrap(); // 16 MiB
    peer.send(Route::Uplink(2), &Envelope::new(2, Message::Bye)).unwrap();
    let e = inbox.recv_timeout(WAIT).unwrap();
    assert_eq!((e.robot, e.message), (2, Message::Bye), "only the honest bye arrives");
    assert!(inbox.recv_timeout(Duration::from_millis(300)).is_err());
    let c = coord.counters();
    assert_eq!((c.spoofed, c.wrong_key, c.oversize), (1, 1, 0), "{c:?}: Zenoh dropped the 16 MiB itself");
    assert_eq!(coord.declared_keys(), 2, "robot 2's hello and bye keys; nothing for the dropped messages");
}

/// The Zenoh bus declares each concrete key it receives valid messages on
/// (so Zenoh keeps the key's route instead of matching the wildcard
/// subscriptions for every message), up to a limit; messages on keys
/// beyond it still arrive.
#[test]
fn zenoh_declares_the_keys_it_receives_on_up_to_a_limit() {
    let f = fleet("k");
    let (coord, peer) = zenoh_pair(&f);
    let inbox = coord.listen(Listen::Uplinks).unwrap();
    handshake(&inbox, &peer, 1);
    assert_eq!(coord.declared_keys(), 1, "robot 1's hello key");
    let robots = MAX_DECLARED_KEYS as u32 + 10;
    for id in 1..=robots {
        let bye = p2x_protocol::codec::encode(&Envelope::new(id, Message::Bye)).unwrap();
        peer.put_raw(&p2x_protocol::keys::robot_key(&f, id, "bye"), bye).unwrap();
    }
    for id in 1..=robots {
        let e = inbox.recv_timeout(WAIT).unwrap_or_else(|_| panic!("bye {id} lost"));
        assert_eq!((e.robot, e.message), (id, Message::Bye));
    }
    assert_eq!(coord.declared_keys(), MAX_DECLARED_KEYS);
    assert_eq!(peer.declared_keys(), 0, "the sender received nothing");
}

/// Large Zenoh messages are encoded and joined into kept buffers: tiles of
/// changing content sent and dropped one after another all arrive whole
/// (a buffer is never written while a message still reads it), and each
/// side keeps its buffers for the next ones.
#[test]
fn zenoh_reuses_its_large_buffers_and_tiles_stay_whole() {
    let (coord, robot) = zenoh_pair(&fleet("zb"));
    let coord_in = coord.listen(Listen::Uplinks).unwrap();
    handshake(&coord_in, &robot, 1);
    let large = 256 << 10;
    let mut kept = Vec::new();
    for seq in 1..=40u64 {
        robot.send(Route::Uplink(1), &Envelope::new(1, tile(seq, large))).unwrap();
        match coord_in.recv_timeout(WAIT).unwrap().message {
            Message::MapTile(t) => {
                assert_eq!(t.seq, seq);
                assert!(t.packed.len() == large && t.packed.iter().all(|&b| b == (seq % 251) as u8), "tile {seq}");
                // every fourth kept to the end, the others dropped at once
                if seq % 4 == 0 {
                    kept.push(t);
                }
            }
            m => panic!("unexpected {m:?}"),
        }
    }
    for t in &kept {
        assert!(t.packed.iter().all(|&b| b == (t.seq % 251) as u8), "kept tile {} altered", t.seq);
    }
    assert!(robot.idle_buffers() >= 1, "the sender keeps its encode buffer");
    let n = kept.len();
    drop(kept);
    assert!(coord.idle_buffers() >= n, "the receiver keeps the join buffers of the tiles dropped");
}
