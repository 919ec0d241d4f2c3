//! Regression test for eclipse-zenoh/zenoh#2557: Zenoh 1.10.2's TLS link
//! read and wrote one rustls stream from two threads at once (an
//! `UnsafeCell`, a lock per direction only). The fix is the patched copy in
//! `third_party/zenoh-link-tls` (one lock around the stream, taken per
//! poll). Here, in the spirit of the upstream report, the coordinator and a
//! robot (the files `p2x certs` makes: mutual TLS, access control) publish
//! 1 MB payloads to each other, both ways at once, while rustls renews its
//! traffic keys every 64 records (a cipher suite whose confidentiality limit
//! is lowered, installed as the process's crypto provider before Zenoh's):
//! a key update replaces the encrypter and the handshake state that the
//! other direction is using. Unpatched, this process crashes or the link
//! fails within seconds; patched, every payload arrives intact in both
//! directions for the whole run. It lives in a test binary of its own so
//! that a crash takes nothing else down.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rustls::crypto::CipherSuiteCommon;
use rustls::{SupportedCipherSuite, Tls13CipherSuite};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// Records between key updates.
const RECORDS_PER_KEY: u64 = 64;
/// One publication (the upstream report's size).
const PAYLOAD_BYTES: usize = 1_000_000;
/// How long both directions run.
const RUN: Duration = Duration::from_secs(20);
/// Longest a direction may go without delivering a payload.
const STALL: Duration = Duration::from_secs(5);

/// ring's provider with TLS 1.3 AES-128-GCM only, renewing its keys every
/// [`RECORDS_PER_KEY`] records.
fn install_fast_rekeying_provider() {
    let SupportedCipherSuite::Tls13(base) = rustls::crypto::ring::cipher_suite::TLS13_AES_128_GCM_SHA256 else {
        panic!("TLS13_AES_128_GCM_SHA256 is a TLS 1.3 suite");
    };
    let suite: &'static Tls13CipherSuite = Box::leak(Box::new(Tls13CipherSuite {
        common: CipherSuiteCommon { confidentiality_limit: RECORDS_PER_KEY, ..base.common },
        hkdf_provider: base.hkdf_provider,
        aead_alg: base.aead_alg,
        quic: base.quic,
    }));
    // ring's provider, as Zenoh itself installs it (rustls deprecates it for
    // lacking post-quantum key exchange; the key exchange is not under test)
    #[allow(deprecated)]
    let provider = rustls::crypto::CryptoProvider {
        cipher_suites: vec![SupportedCipherSuite::Tls13(suite)],
        ..rustls::crypto::ring::default_provider()
    };
    provider.install_default().expect("no crypto provider installed before this test's");
}

/// A payload whose every byte depends on its sequence number and place.
fn payload(seq: u64) -> Vec<u8> {
    let mut bytes = vec![0u8; PAYLOAD_BYTES];
    bytes[..8].copy_from_slice(&seq.to_le_bytes());
    for (i, b) in bytes.iter_mut().enumerate().skip(8) {
        *b = (seq as usize).wrapping_mul(31).wrapping_add(i) as u8;
    }
    bytes
}

/// Intact and corrupt payloads received.
#[derive(Default)]
struct Received {
    intact: AtomicU64,
    corrupt: AtomicU64,
    /// Milliseconds since the start at the last intact payload.
    last_ms: AtomicU64,
}

fn subscribe(session: &zenoh::Session, key: String, into: Arc<Received>, t0: Instant) -> zenoh::pubsub::Subscriber<()> {
    session
        .declare_subscriber(key)
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let seq = bytes.get(..8).map_or(u64::MAX, |b| u64::from_le_bytes(b.try_into().unwrap_or_default()));
            if bytes[..] != payload(seq)[..] {
                into.corrupt.fetch_add(1, Ordering::Relaxed);
                return;
            }
            into.intact.fetch_add(1, Ordering::Relaxed);
            into.last_ms.store(t0.elapsed().as_millis() as u64, Ordering::Relaxed);
        })
        .wait()
        .unwrap()
}

/// Publish to `key` until `stop`; returns how many went out.
fn publish(session: zenoh::Session, key: String, stop: Instant) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let publisher = session.declare_publisher(key).congestion_control(CongestionControl::Block).wait().unwrap();
        let mut seq = 0;
        while Instant::now() < stop {
            if publisher.put(payload(seq)).wait().is_err() {
                break;
            }
            seq += 1;
        }
        seq
    })
}

#[test]
fn tls_peers_publishing_megabytes_both_ways_under_key_updates_stay_intact() {
    install_fast_rekeying_provider();
    let port = p2x_protocol::bus::zenoh::free_loopback_port().unwrap();
    let fleet = format!("race{}", std::process::id());
    let dir = p2x_tests::temp_dir("tls-race");
    let out = p2x_tests::p2x()
        .args(["certs", "--fleet", &fleet, "--robots", "1", "--endpoint", &format!("tls/127.0.0.1:{port}"), "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let open = |name: &str| zenoh::open(zenoh::Config::from_file(dir.join(name)).unwrap()).wait().unwrap();
    let coordinator = open("coordinator.json5");
    let robot = open("robot-1.json5");
    let (up, down) = (format!("p2x/{fleet}/robot/1/map"), format!("p2x/{fleet}/robot/1/goal"));

    let t0 = Instant::now();
    let (at_coordinator, at_robot) = (Arc::new(Received::default()), Arc::new(Received::default()));
    let _s1 = subscribe(&coordinator, up.clone(), at_coordinator.clone(), t0);
    let _s2 = subscribe(&robot, down.clone(), at_robot.clone(), t0);
    // the robot's subscription must have reached the router before the run counts
    let warm = Instant::now();
    while at_robot.intact.load(Ordering::Relaxed) == 0 || at_coordinator.intact.load(Ordering::Relaxed) == 0 {
        assert!(warm.elapsed() < Duration::from_secs(15), "the link never carried a payload both ways");
        coordinator.put(down.clone(), payload(0)).wait().unwrap();
        robot.put(up.clone(), payload(0)).wait().unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }

    let start = Instant::now();
    let stop = start + RUN;
    let senders = [publish(robot.clone(), up, stop), publish(coordinator.clone(), down, stop)];
    let mut worst_gap = Duration::ZERO;
    while Instant::now() < stop {
        std::thread::sleep(Duration::from_millis(250));
        let now_ms = t0.elapsed().as_millis() as u64;
        for side in [&at_coordinator, &at_robot] {
            let gap = Duration::from_millis(now_ms.saturating_sub(side.last_ms.load(Ordering::Relaxed)));
            worst_gap = worst_gap.max(gap);
            assert!(gap < STALL, "a direction delivered nothing for {gap:?}: the TLS link failed");
        }
    }
    let sent: Vec<u64> = senders.into_iter().map(|h| h.join().unwrap()).collect();
    // (the warm-up's payloads count as received too)
    let got = || [at_coordinator.intact.load(Ordering::Relaxed), at_robot.intact.load(Ordering::Relaxed)];
    let drain = Instant::now();
    while (got()[0] < sent[0] || got()[1] < sent[1]) && drain.elapsed() < STALL {
        std::thread::sleep(Duration::from_millis(50));
    }
    let got = got();
    let key_updates = (sent[0] + sent[1]) * (PAYLOAD_BYTES as u64 / 16_384 + 1) / RECORDS_PER_KEY;
    eprintln!(
        "sent {sent:?} MB, received {got:?} intact, ~{key_updates} key updates in {:?}, worst gap {worst_gap:?}",
        start.elapsed()
    );
    let corrupt = [at_coordinator.corrupt.load(Ordering::Relaxed), at_robot.corrupt.load(Ordering::Relaxed)];
    assert_eq!(corrupt, [0, 0], "corrupt payloads arrived");
    assert!(got[0] >= sent[0] && got[1] >= sent[1], "payloads were lost: sent {sent:?}, received {got:?}");
    // each direction carried a load that makes hundreds of key updates
    assert!(sent.iter().all(|&n| n >= 100), "too little traffic to exercise the link: {sent:?}");
}
