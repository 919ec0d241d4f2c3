//! The hostile peer of `p2x chaos`: garbage, oversize payloads, hostile
//! `Hello` frames and headers that name another robot than their key, on
//! every key; with `--secure` also every spoof a stolen robot certificate
//! allows, and sessions with no certificate.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use p2x_protocol::bus::zenoh::{ZenohBus, ZenohMode};
use p2x_protocol::bus::Bus;
use p2x_protocol::codec::encode;
use p2x_protocol::fuzz::{self, FuzzRng};
use p2x_protocol::keys::{robot_key, DOWNLINK_KINDS, UPLINK_KINDS};
use p2x_protocol::msg::*;

use crate::certs_cmd::FleetFiles;

/// Counts shared with the hostile peer's thread.
#[derive(Default)]
pub(super) struct Hostile {
    pub(super) sent: Mutex<BTreeMap<String, u64>>,
    pub(super) spoofs: Mutex<u64>,
}

impl Hostile {
    fn count(&self, kind: &str) {
        if let Ok(mut m) = self.sent.lock() {
            *m.entry(format!("hostile_{kind}")).or_default() += 1;
        }
    }
}

/// The hostile peer: what any peer on the network can send, and with
/// `secure` the spoofs a stolen robot certificate allows.
#[allow(clippy::too_many_arguments)]
pub(super) fn hostile_peer(
    fleet: &str,
    endpoint: &str,
    mode: ZenohMode,
    secure: Option<&FleetFiles>,
    robots: u32,
    seed: u64,
    stop: &AtomicBool,
    out: &Hostile,
) {
    let mut rng = FuzzRng::new(seed ^ 0x5eed);
    let Ok(peer) = ZenohBus::open(fleet, &mode) else { return };
    let any_key = |rng: &mut FuzzRng| {
        let id = 1 + rng.below(u64::from(robots) + 1) as u32;
        let kinds: Vec<&str> = UPLINK_KINDS.iter().chain(DOWNLINK_KINDS.iter()).copied().collect();
        if rng.chance(10) {
            format!("p2x/{fleet}/coordinator/status")
        } else {
            robot_key(fleet, id, kinds[rng.below(kinds.len() as u64) as usize])
        }
    };
    let mut last_nocert = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20 + rng.below(80)));
        let key = any_key(&mut rng);
        match rng.below(10) {
            0..=3 => {
                let len = rng.below(200) as usize;
                let _ = peer.put_raw(&key, (0..len).map(|_| rng.next_u64() as u8).collect());
                out.count("garbage");
            }
            4 if rng.chance(20) => {
                let _ = peer.put_raw(&key, vec![0x50; 8 << 20]);
                out.count("oversize");
            }
            5 => {
                let id = 1 + rng.below(u64::from(robots)) as u32;
                let frame = match rng.below(3) {
                    0 => MapFrame { width: 0, height: 10, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 },
                    1 => MapFrame { width: 10, height: 10, resolution_m: f64::NAN, origin_x_m: 0.0, origin_y_m: 0.0 },
                    _ => MapFrame {
                        width: u32::MAX,
                        height: u32::MAX,
                        resolution_m: 0.2,
                        origin_x_m: 0.0,
                        origin_y_m: 0.0,
                    },
                };
                let hello = Hello { name: "chaos-spoof".into(), frame, at: WireCell { row: 0, col: 0 }, map_seq: 0 };
                if let Ok(b) = encode(&Envelope::new(id, Message::Hello(hello))) {
                    let _ = peer.put_raw(&robot_key(fleet, id, "hello"), b);
                }
                out.count("bad_hello");
            }
            6 | 7 => {
                // a message whose header names another robot than its key
                let key_id = 1 + rng.below(u64::from(robots)) as u32;
                let other = key_id % robots + 1;
                let e = fuzz::envelope(&mut rng, 1);
                let e = Envelope::new(other, e.message);
                if let Ok(b) = encode(&e) {
                    let _ = peer.put_raw(&robot_key(fleet, key_id, e.message.kind()), b);
                }
                out.count("header_not_key");
            }
            _ => {
                let Some(files) = secure else { continue };
                spoof(fleet, &peer, &mut rng, robots, out);
                if last_nocert.elapsed() > Duration::from_secs(2) {
                    last_nocert = Instant::now();
                    no_certificate(fleet, files, endpoint, out);
                }
            }
        }
    }
}

/// With robot 1's certificate (the peer's session), speak as another robot on its keys.
fn spoof(fleet: &str, peer: &ZenohBus, rng: &mut FuzzRng, robots: u32, out: &Hostile) {
    let victim = 2 + rng.below(u64::from(robots.max(2) - 1)) as u32;
    let wall = vec![WireState::Occupied; (TILE_CELLS * TILE_CELLS) as usize];
    let frame = MapFrame { width: 64, height: 64, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 };
    let (kind, message) = match rng.below(4) {
        0 => ("map", Message::MapTile(MapTile { seq: 1, tx: 0, ty: 0, packed: pack_cells(&wall).into() })),
        1 => ("bye", Message::Bye),
        2 => (
            "hello",
            Message::Hello(Hello { name: "chaos-spoof".into(), frame, at: WireCell { row: 1, col: 1 }, map_seq: 0 }),
        ),
        _ => ("control", Message::Refused(Refused { reason: "chaos-spoof".into() })),
    };
    if let Ok(b) = encode(&Envelope::new(victim, message)) {
        let _ = peer.put_raw(&robot_key(fleet, victim, kind), b);
        out.count(&format!("spoof_{kind}"));
        if let Ok(mut n) = out.spoofs.lock() {
            *n += 1;
        }
    }
}

/// A session with the fleet's CA but no certificate of its own: it must not get in.
fn no_certificate(fleet: &str, files: &FleetFiles, endpoint: &str, out: &Hostile) {
    let ca = files.dir.join("ca.pem");
    let config = format!(
        "{{ mode: \"client\", connect: {{ endpoints: [\"{endpoint}\"], timeout_ms: 500, exit_on_failure: true }},\n\
         transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
        ca.display().to_string()
    );
    let path = files.dir.join("chaos-nocert.json5");
    if std::fs::write(&path, config).is_ok() {
        if let Ok(intruder) = ZenohBus::open(fleet, &ZenohMode::ConfigFile(path)) {
            let _ = intruder.send(p2x_protocol::bus::Route::Uplink(2), &Envelope::new(2, Message::Bye));
        }
        out.count("spoof_no_certificate");
        if let Ok(mut n) = out.spoofs.lock() {
            *n += 1;
        }
    }
}
