//! Mutual TLS and access control over real Zenoh sessions, with the files
//! `p2x certs` makes: an honest robot is heard; every spoof is refused — no
//! certificate, plain TCP, and another robot's certificate sending tiles,
//! `Bye`, `Hello` or `Refused` as robot 1 or reading robot 1's goals. Each
//! refusal is its own test; every wait is bounded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::time::{Duration, Instant};

use p2x_protocol::bus::zenoh::{free_loopback_port, ZenohBus, ZenohMode};
use p2x_protocol::bus::{Bus, Inbox, Listen, Route};
use p2x_protocol::codec::encode;
use p2x_protocol::keys::robot_key;
use p2x_protocol::msg::*;

const WAIT: Duration = Duration::from_secs(10);
const QUIET: Duration = Duration::from_millis(600);

struct Fleet {
    fleet: String,
    dir: PathBuf,
    port: u16,
    coordinator: ZenohBus,
    uplinks: Inbox,
}

fn frame() -> MapFrame {
    MapFrame { width: 64, height: 64, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 }
}

fn hello(id: RobotId) -> Envelope {
    Envelope::new(
        id,
        Message::Hello(Hello { name: format!("r{id}"), frame: frame(), at: WireCell { row: 1, col: 1 }, map_seq: 0 }),
    )
}

fn setup(tag: &str) -> Fleet {
    let port = free_loopback_port().unwrap();
    let fleet = format!("sec{tag}{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("p2x-secure-{tag}-{}", std::process::id()));
    let out = p2x_tests::p2x()
        .args(["certs", "--fleet", &fleet, "--robots", "2", "--endpoint", &format!("tls/127.0.0.1:{port}"), "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let coordinator = ZenohBus::open(&fleet, &ZenohMode::ConfigFile(dir.join("coordinator.json5"))).unwrap();
    let uplinks = coordinator.listen(Listen::Uplinks).unwrap();
    Fleet { fleet, dir, port, coordinator, uplinks }
}

impl Fleet {
    fn robot(&self, id: u32) -> ZenohBus {
        ZenohBus::open(&self.fleet, &ZenohMode::ConfigFile(self.dir.join(format!("robot-{id}.json5")))).unwrap()
    }
    /// `robot` sends `marker` until the coordinator hears it: the link is up
    /// and everything the robot sent before has been delivered or refused.
    fn heard(&self, robot: &ZenohBus, marker: &Envelope) -> Vec<Envelope> {
        let mut got = Vec::new();
        let t0 = Instant::now();
        while t0.elapsed() < WAIT {
            robot.send(Route::Uplink(marker.robot), marker).unwrap();
            while let Ok(e) = self.uplinks.recv_timeout(Duration::from_millis(200)) {
                if e == *marker {
                    return got;
                }
                got.push(e);
            }
        }
        panic!("the coordinator never heard robot {}", marker.robot);
    }
}

fn tile_of(id: RobotId) -> Envelope {
    let states = vec![WireState::Occupied; 4096];
    Envelope::new(id, Message::MapTile(MapTile { seq: 1, tx: 0, ty: 0, packed: pack_cells(&states).into() }))
}

/// Robot 2 (its own valid certificate) sends `spoof` as robot 1 on robot 1's
/// key `kind`, then its own hello: only the hello arrives.
fn refused_as_robot_1(tag: &str, kind: &str, spoof: Envelope) {
    let f = setup(tag);
    let mallory = f.robot(2);
    f.heard(&mallory, &hello(2));
    mallory.put_raw(&robot_key(&f.fleet, 1, kind), encode(&spoof).unwrap()).unwrap();
    let got = f.heard(&mallory, &hello(2));
    assert!(got.iter().all(|e| e.robot != 1), "robot 2 spoke as robot 1 on {kind}: {got:?}");
    assert!(f.uplinks.recv_timeout(QUIET).map_or(true, |e| e.robot != 1));
}

#[test]
fn an_honest_robot_is_heard_over_mutual_tls() {
    let f = setup("honest");
    let robot = f.robot(1);
    f.heard(&robot, &hello(1));
    // A publisher on a new key may drop its first put until Zenoh's interest
    // round trip completes (seen once in CI), so the tile is resent until heard.
    let got = f.heard(&robot, &tile_of(1));
    assert!(got.iter().all(|e| e.robot == 1), "{got:?}");
}

#[test]
fn another_robots_certificate_cannot_send_tiles_as_robot_1() {
    refused_as_robot_1("tile", "map", tile_of(1));
}

#[test]
fn another_robots_certificate_cannot_say_bye_as_robot_1() {
    refused_as_robot_1("bye", "bye", Envelope::new(1, Message::Bye));
}

#[test]
fn another_robots_certificate_cannot_say_hello_as_robot_1() {
    refused_as_robot_1("hello", "hello", hello(1));
}

#[test]
fn a_header_naming_another_robot_on_its_own_key_is_dropped() {
    let f = setup("header");
    let mallory = f.robot(2);
    f.heard(&mallory, &hello(2));
    // A first put on a new key can be lost before Zenoh's interest round trip
    // (seen once in CI): garbage on that key until the coordinator counts it
    // opens the route, then the spoof goes exactly once.
    let key = robot_key(&f.fleet, 2, "bye");
    let t0 = Instant::now();
    while f.coordinator.counters().malformed == 0 {
        assert!(t0.elapsed() < WAIT, "the coordinator never heard robot 2's bye key");
        mallory.put_raw(&key, b"not a p2x message".to_vec()).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    mallory.put_raw(&key, encode(&Envelope::new(1, Message::Bye)).unwrap()).unwrap();
    let got = f.heard(&mallory, &hello(2));
    assert!(got.is_empty(), "{got:?}");
    assert_eq!(f.coordinator.counters().spoofed, 1);
}

#[test]
fn another_robots_certificate_cannot_refuse_or_read_robot_1() {
    let f = setup("refused");
    let robot = f.robot(1);
    let robot_in = robot.listen(Listen::Downlink(1)).unwrap();
    f.heard(&robot, &hello(1));
    let mallory = f.robot(2);
    let stolen = mallory.listen(Listen::Downlink(1)).unwrap();
    f.heard(&mallory, &hello(2));
    let refused = Envelope::new(1, Message::Refused(Refused { reason: "forged".into() }));
    mallory.put_raw(&robot_key(&f.fleet, 1, "control"), encode(&refused).unwrap()).unwrap();
    // the coordinator's own word reaches robot 1, and only robot 1
    let welcome = Envelope::new(1, Message::Welcome(Welcome { coordinator: 5 }));
    let t0 = Instant::now();
    let mut got = Vec::new();
    while t0.elapsed() < WAIT && !got.contains(&welcome) {
        f.coordinator.send(Route::Downlink(1), &welcome).unwrap();
        got.extend(robot_in.recv_timeout(Duration::from_millis(200)));
    }
    assert!(got.contains(&welcome), "robot 1 hears the coordinator");
    assert!(!got.iter().any(|e| matches!(e.message, Message::Refused(_))), "the forged refusal arrived");
    // (robot 2's own forged put reaches its own subscriber inside its session)
    let leaked: Vec<Envelope> = std::iter::from_fn(|| stolen.recv_timeout(QUIET).ok()).collect();
    assert!(!leaked.contains(&welcome), "robot 2 read robot 1's downlink: {leaked:?}");
}

#[test]
fn no_certificate_or_plain_tcp_gets_nothing_through() {
    let f = setup("nocert");
    let ca = f.dir.join("ca.pem");
    let config = f.dir.join("nocert.json5");
    std::fs::write(
        &config,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"tls/127.0.0.1:{}\"], timeout_ms: 2000 }},\n\
             transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
            f.port,
            ca.display().to_string()
        ),
    )
    .unwrap();
    let tcp = ZenohMode::Peer { listen: vec![], connect: vec![format!("tcp/127.0.0.1:{}", f.port)] };
    for mode in [ZenohMode::ConfigFile(config), tcp] {
        // opening may fail outright; if it opens, nothing it sends arrives
        if let Ok(intruder) = ZenohBus::open(&f.fleet, &mode) {
            for _ in 0..5 {
                let _ = intruder.send(Route::Uplink(1), &Envelope::new(1, Message::Bye));
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    assert!(f.uplinks.recv_timeout(QUIET).is_err(), "an intruder without a certificate was heard");
    // and the honest robot still is
    f.heard(&f.robot(1), &hello(1));
}

/// The other topology: a standalone router (`p2x router` with `router.json5`)
/// holds the access control, and the coordinator is one of its clients.
#[test]
fn a_standalone_router_confines_robots_the_same_way() {
    let f = setup("router");
    drop(f.uplinks);
    drop(f.coordinator); // free the port for the router
    std::thread::sleep(Duration::from_millis(300));
    let mut router = p2x_tests::p2x()
        .args(["router", "--zenoh-config"])
        .arg(f.dir.join("router.json5"))
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let coordinator = ZenohBus::open(&f.fleet, &ZenohMode::ConfigFile(f.dir.join("coordinator-client.json5"))).unwrap();
    let uplinks = coordinator.listen(Listen::Uplinks).unwrap();
    let f = Fleet { uplinks, coordinator, ..f };
    let (robot, mallory) = (f.robot(1), f.robot(2));
    f.heard(&robot, &hello(1));
    f.heard(&mallory, &hello(2));
    mallory.put_raw(&robot_key(&f.fleet, 1, "map"), encode(&tile_of(1)).unwrap()).unwrap();
    mallory.put_raw(&robot_key(&f.fleet, 1, "bye"), encode(&Envelope::new(1, Message::Bye)).unwrap()).unwrap();
    let got = f.heard(&mallory, &hello(2));
    assert!(got.iter().all(|e| e.robot != 1), "robot 2 spoke as robot 1 through the router: {got:?}");
    // the coordinator's goals reach robot 1 through the router
    let robot_in = robot.listen(Listen::Downlink(1)).unwrap();
    let goal = Envelope::new(1, Message::CancelGoal(7));
    let t0 = Instant::now();
    let mut heard = false;
    while t0.elapsed() < WAIT && !heard {
        f.coordinator.send(Route::Downlink(1), &goal).unwrap();
        heard = robot_in.recv_timeout(Duration::from_millis(200)).is_ok_and(|e| e == goal);
    }
    let _ = router.kill();
    let _ = router.wait();
    assert!(heard, "robot 1 never heard the coordinator through the router");
}
