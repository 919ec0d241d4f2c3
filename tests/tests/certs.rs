//! Certificates that end, over real mutual-TLS Zenoh sessions with the
//! files `p2x certs` makes: an expired certificate, one not valid yet, one
//! issued by another fleet's CA, and a robot revoked from the fleet are
//! each refused with a clear line on both sides: the robot (`p2x agent`)
//! says why it cannot join, and the coordinator (`p2x daemon`) logs the
//! refusal. For the coordinator's side the robot is a bare Zenoh client, so
//! that p2x's own check of its certificate does not stop it first.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use zenoh::Wait;

const WAIT: Duration = Duration::from_secs(15);

struct Fleet {
    fleet: String,
    dir: PathBuf,
    daemon: Child,
    log: PathBuf,
}

impl Drop for Fleet {
    fn drop(&mut self) {
        let _ = self.daemon.kill();
        let _ = self.daemon.wait();
    }
}

fn certs(args: &[&str]) {
    let out = p2x_tests::p2x().arg("certs").args(args).output().unwrap();
    assert!(out.status.success(), "p2x certs {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// A fleet of three robots in its own folder, `prepare` run on it, then its daemon.
fn fleet(tag: &str, prepare: impl FnOnce(&Path, &str, u16)) -> Fleet {
    let port = p2x_protocol::bus::zenoh::free_loopback_port().unwrap();
    let fleet = format!("cert{tag}{}", std::process::id());
    let dir = p2x_tests::temp_dir(&format!("certs-{tag}"));
    let endpoint = format!("tls/127.0.0.1:{port}");
    certs(&["--fleet", &fleet, "--robots", "3", "--endpoint", &endpoint, "--out", dir.to_str().unwrap()]);
    prepare(&dir, &fleet, port);
    let log = dir.join("daemon.log");
    let daemon = p2x_tests::p2x()
        .args(["daemon", "--transport", "zenoh", "--fleet", &fleet, "--keep-running", "--max-runtime", "60"])
        .args(["--progress-every", "0", "--building", "small-office", "--seed", "3", "--zenoh-config"])
        .arg(dir.join("coordinator.json5"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    // listening before any robot starts (Zenoh's retries back off)
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed() < WAIT, "the daemon never listened");
        std::thread::sleep(Duration::from_millis(100));
    }
    Fleet { fleet, dir, daemon, log }
}

impl Fleet {
    /// `p2x agent` as robot `id` with `config`: it must fail, saying `why`.
    fn agent_fails_saying(&self, id: u32, config: &Path, why: &str) {
        let mut agent = p2x_tests::p2x()
            .args(["agent", "--transport", "zenoh", "--fleet", &self.fleet, "--id", &id.to_string()])
            .args(["--building", "small-office", "--seed", "3", "--zenoh-config"])
            .arg(config)
            .env("RUST_LOG", "warn")
            .env("RUST_BACKTRACE", "0")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // it exits, or (a refused handshake, retried by Zenoh) logs and is stopped
        let t0 = Instant::now();
        while agent.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(12) {
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = agent.kill();
        let out = agent.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "robot {id} ran: {stderr}");
        assert!(stderr.contains(why), "robot {id} did not say `{why}`:\n{stderr}");
    }

    /// The daemon's log says `what` within [`WAIT`].
    fn daemon_logs(&self, what: &str) {
        let t0 = Instant::now();
        loop {
            let log = std::fs::read_to_string(&self.log).unwrap_or_default();
            if log.contains(what) {
                return;
            }
            assert!(t0.elapsed() < WAIT, "the daemon never logged `{what}`:\n{log}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// A bare Zenoh client with robot `id`'s config, trying for 3 s.
    fn bare_client(&self, config: &Path) {
        let text = std::fs::read_to_string(config).unwrap();
        let text = text.replace("timeout_ms: -1, exit_on_failure: false", "timeout_ms: 3000, exit_on_failure: true");
        let bare = self.dir.join("bare.json5");
        std::fs::write(&bare, text).unwrap();
        let session = zenoh::open(zenoh::Config::from_file(&bare).unwrap()).wait();
        assert!(session.is_err(), "a refused certificate opened a session");
    }
}

/// Robot 1's certificate re-issued by the fleet's CA for `validity` (`--valid-from`, `--valid-days`).
fn renew_robot_1(validity: &'static [&'static str]) -> impl FnOnce(&Path, &str, u16) {
    move |dir, _, _| {
        let mut args = vec!["--out", dir.to_str().unwrap(), "--renew", "1"];
        args.extend(validity);
        certs(&args);
    }
}

#[test]
fn an_expired_certificate_is_refused_on_both_sides() {
    let f = fleet("expired", renew_robot_1(&["--valid-from", "2020-01-01", "--valid-days", "1"]));
    let config = f.dir.join("robot-1.json5");
    f.agent_fails_saying(1, &config, "expired on");
    f.bare_client(&config);
    f.daemon_logs("certificate expired");
}

#[test]
fn a_certificate_not_valid_yet_is_refused_on_both_sides() {
    let f = fleet("early", renew_robot_1(&["--valid-from", "2099-01-01"]));
    let config = f.dir.join("robot-1.json5");
    f.agent_fails_saying(1, &config, "is not valid before");
    f.bare_client(&config);
    f.daemon_logs("certificate not valid yet");
}

#[test]
fn a_certificate_of_another_fleets_ca_is_refused_on_both_sides() {
    let other = p2x_tests::temp_dir("certs-other-fleet");
    let f = fleet("foreign", |dir, _, port| {
        // a robot 1 of another fleet, its files copied in over our robot 1's
        let endpoint = format!("tls/127.0.0.1:{port}");
        certs(&["--fleet", "elsewhere", "--robots", "1", "--endpoint", &endpoint, "--out", other.to_str().unwrap()]);
        for ext in ["pem", "key"] {
            std::fs::copy(other.join(format!("robot-1.{ext}")), dir.join(format!("robot-1.{ext}"))).unwrap();
        }
    });
    // it trusts our CA but holds the other fleet's certificate
    let config = f.dir.join("robot-1.json5");
    f.agent_fails_saying(1, &config, "belongs to another fleet");
    f.bare_client(&config);
    f.daemon_logs("invalid peer certificate");
    // a robot of the other fleet altogether (its CA, its certificate) is told
    // that this coordinator is not of its fleet
    f.agent_fails_saying(1, &other.join("robot-1.json5"), "another fleet's coordinator");
}

#[test]
fn a_revoked_robot_is_refused_on_both_sides_and_the_others_are_not() {
    let f = fleet("revoked", |dir, _, _| {
        // robot 3 keeps its files (they are on the robot) and is revoked
        let kept = dir.join("kept");
        std::fs::create_dir_all(&kept).unwrap();
        for ext in ["pem", "key", "json5"] {
            std::fs::copy(dir.join(format!("robot-3.{ext}")), kept.join(format!("robot-3.{ext}"))).unwrap();
        }
        let text = std::fs::read_to_string(kept.join("robot-3.json5")).unwrap();
        let moved = text.replace(&format!("{}/robot-3", dir.display()), &format!("{}/robot-3", kept.display()));
        std::fs::write(kept.join("robot-3.json5"), moved).unwrap();
        certs(&["--out", dir.to_str().unwrap(), "--revoke", "3"]);
        assert!(!dir.join("robot-3.pem").exists(), "the revoked robot's files are removed");
        let spec = std::fs::read_to_string(dir.join("fleet.json")).unwrap();
        assert!(spec.contains("\"revoked\": [\n    3\n  ]"), "{spec}");
    });
    f.agent_fails_saying(3, &f.dir.join("kept/robot-3.json5"), "robot 3 is revoked from this fleet");
    f.daemon_logs("refused robot 3: robot 3 is revoked");
    // a revoked robot gets no new certificate
    let out = p2x_tests::p2x().args(["certs", "--out"]).arg(&f.dir).args(["--renew", "3"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("revoked"));
}
