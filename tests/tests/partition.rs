//! A real network partition across Linux network namespaces: a Zenoh router
//! (`p2x router`), the daemon and two agents each in a namespace of their
//! own, joined to the router's by veth links. One agent's link is cut for
//! longer than the silence timeout and then healed: the agent explores
//! alone, rejoins, its map re-merges, and the mission ends at ≥ 99 % with
//! nothing lost. Where namespaces are unavailable (not root, no `ip`), the
//! test says so and skips. Every wait is bounded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use p2x_tests::wait;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

fn must(args: &[&str]) {
    assert!(ip(args), "ip {}", args.join(" "));
}

/// Namespaces and processes, removed however the test ends.
struct Net {
    names: Vec<String>,
    procs: Vec<Child>,
}

impl Drop for Net {
    fn drop(&mut self) {
        for c in &mut self.procs {
            let _ = c.kill();
            let _ = c.wait();
        }
        for n in &self.names {
            ip(&["netns", "del", n]);
        }
    }
}

fn spawn_in(ns: &str, args: &[String], log: &PathBuf) -> Child {
    Command::new("ip")
        .args(["netns", "exec", ns])
        .arg(p2x_tests::p2x_bin())
        .args(args)
        .env("RUST_LOG", "warn,p2x_agent=info")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

#[test]
fn a_cut_off_agent_explores_alone_rejoins_and_nothing_is_lost() {
    let tag = std::process::id() % 100_000;
    let probe = format!("p2xprobe{tag}");
    if !ip(&["netns", "add", &probe]) {
        eprintln!("skipped: network namespaces are unavailable here (needs root and iproute2)");
        return;
    }
    ip(&["netns", "del", &probe]);
    let [router, daemon, a1, a2] = ["r", "d", "a1", "a2"].map(|n| format!("p2x{n}{tag}"));
    let mut net = Net { names: vec![], procs: vec![] };
    for n in [&router, &daemon, &a1, &a2] {
        must(&["netns", "add", n]);
        net.names.push(n.clone());
        must(&["-n", n, "link", "set", "lo", "up"]);
    }
    // one veth pair per namespace, 10.77.K.1 on the router's side
    for (k, n) in [(1, &daemon), (2, &a1), (3, &a2)] {
        let (outer, inner) = (format!("v{k}r{tag}"), format!("v{k}x{tag}"));
        must(&["link", "add", &outer, "netns", &router, "type", "veth", "peer", "name", &inner, "netns", n]);
        must(&["-n", &router, "addr", "add", &format!("10.77.{k}.1/24"), "dev", &outer]);
        must(&["-n", n, "addr", "add", &format!("10.77.{k}.2/24"), "dev", &inner]);
        must(&["-n", &router, "link", "set", &outer, "up"]);
        must(&["-n", n, "link", "set", &inner, "up"]);
    }
    let dir = std::env::temp_dir().join(format!("p2x-partition-{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let world = ["--building", "small-office", "--seed", "7", "--resolution", "0.2"];
    let fleet = format!("part{tag}");
    net.procs.push(spawn_in(&router, &s(&["router", "--listen", "tcp/0.0.0.0:7447"]), &dir.join("router.log")));
    std::thread::sleep(Duration::from_millis(500));
    // clients of the router (peers would expect a full mesh among themselves)
    let client = |k: u32| {
        let path = dir.join(format!("client{k}.json5"));
        let text = format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"tcp/10.77.{k}.1:7447\"], timeout_ms: -1, exit_on_failure: false }},\n\
             scouting: {{ multicast: {{ enabled: false }} }} }}"
        );
        std::fs::write(&path, text).unwrap();
        path.display().to_string()
    };
    let summary = dir.join("summary.json");
    let mut d = s(&["daemon", "--transport", "zenoh", "--fleet", &fleet, "--zenoh-config", &client(1)]);
    d.extend(s(&world));
    d.extend(s(&["--evaluate", "--progress-every", "0", "--max-runtime", "150", "--silence-timeout", "2"]));
    d.extend(s(&["--expect-robots", "2", "--summary-json", summary.to_str().unwrap()]));
    net.procs.push(spawn_in(&daemon, &d, &dir.join("daemon.log")));
    for (k, (ns, cell)) in [(&a1, "31,43"), (&a2, "30,43")].into_iter().enumerate() {
        let mut a = s(&["agent", "--transport", "zenoh", "--fleet", &fleet, "--id", &(k + 1).to_string()]);
        a.extend(s(&["--zenoh-config", &client(k as u32 + 2)]));
        a.extend(s(&world));
        a.extend(s(&["--start-cell", cell, "--step-hz", "6", "--solo-after", "2"]));
        net.procs.push(spawn_in(ns, &a, &dir.join(format!("agent{}.log", k + 1))));
    }
    // cut agent 1 off for 6 s (three silence timeouts), then heal the link
    std::thread::sleep(Duration::from_secs(5));
    must(&["-n", &router, "link", "set", &format!("v2r{tag}"), "down"]);
    std::thread::sleep(Duration::from_secs(6));
    must(&["-n", &router, "link", "set", &format!("v2r{tag}"), "up"]);
    let status = wait(&mut net.procs[1], Duration::from_secs(150));
    let daemon_log = std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();
    assert!(status.success(), "daemon failed: {status}\n{daemon_log}");
    for k in [2, 3] {
        let status = wait(&mut net.procs[k], Duration::from_secs(20));
        assert!(status.success(), "agent {} failed: {status}", k - 1);
    }
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let agent1 = std::fs::read_to_string(dir.join("agent1.log")).unwrap_or_default();
    assert_eq!(r["finished"], true, "{r}");
    assert!(r["coverage"].as_f64().unwrap() >= 0.99, "coverage {}", r["coverage"]);
    assert_eq!(r["lost_tiles"], 0, "{r}");
    let left = &r["left_reasons"];
    let noticed = left["silent"].as_u64().unwrap_or(0) + left["liveliness token gone"].as_u64().unwrap_or(0);
    assert!(noticed >= 1, "the cut was never noticed: {left}\n{daemon_log}");
    assert!(agent1.contains("exploring alone"), "agent 1 did not explore alone:\n{agent1}");
    let robot1 = r["robots"].as_array().unwrap().iter().find(|x| x["robot"] == 1).unwrap().clone();
    // it rejoined: the map it made alone came back by a resync (and it said bye only at the end)
    assert!(robot1["resynced_tiles"].as_u64().unwrap() > 0, "{robot1}");
    assert!(robot1["goals"].as_u64().unwrap() > 0, "{robot1}");
}
