//! Graceful stops and restarts, as separate processes over iceoryx2 on a
//! generated building: SIGTERM ends the daemon and agents with their files
//! written, and an agent killed and restarted within the silence timeout
//! finishes the mission. Every wait is bounded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use p2x_tests::{p2x, wait, Procs};
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::time::Duration;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("p2x-signals-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn terminate(child: &Child) {
    let pid = rustix::process::Pid::from_raw(child.id() as i32).unwrap();
    rustix::process::kill_process(pid, rustix::process::Signal::TERM).unwrap();
}

const WORLD: [&str; 6] = ["--building", "small-office", "--seed", "3", "--resolution", "0.2"];

fn daemon(fleet: &str, dir: &std::path::Path, extra: &[&str]) -> Child {
    daemon_logged(fleet, dir, extra, Stdio::null())
}

fn daemon_logged(fleet: &str, dir: &std::path::Path, extra: &[&str], stderr: Stdio) -> Child {
    p2x()
        .args(["daemon", "--transport", "iceoryx2", "--fleet", fleet])
        .args(WORLD)
        .args(["--evaluate", "--progress-every", "0", "--max-runtime", "120"])
        .args(extra)
        .arg("--summary-json")
        .arg(dir.join("summary.json"))
        .arg("--map-out")
        .arg(dir.join("merged.txt"))
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

fn agent(fleet: &str, id: u32, step_hz: u32, log: &std::path::Path) -> Child {
    p2x()
        .args(["agent", "--transport", "iceoryx2", "--fleet", fleet, "--id", &id.to_string()])
        .args(WORLD)
        .args(["--step-hz", &step_hz.to_string()])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

#[test]
fn sigterm_stops_daemon_and_agent_with_their_files_written() {
    let dir = temp("term");
    let fleet = format!("sig{}", std::process::id());
    let mut procs = Procs(vec![daemon(&fleet, &dir, &[])]);
    procs.0.push(agent(&fleet, 1, 10, &dir.join("agent.log")));
    std::thread::sleep(Duration::from_secs(4));
    terminate(&procs.0[0]);
    let status = wait(&mut procs.0[0], Duration::from_secs(20));
    assert!(status.success(), "the daemon stops cleanly on SIGTERM: {status}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["finished"], false);
    assert!(summary["tiles"].as_u64().unwrap() > 0, "the map it had is in the summary");
    assert!(dir.join("merged.txt").exists(), "and the map is written");
    // the agent heard the daemon stop and goes on alone; SIGTERM ends it cleanly
    terminate(&procs.0[1]);
    let status = wait(&mut procs.0[1], Duration::from_secs(20));
    let log = std::fs::read_to_string(dir.join("agent.log")).unwrap();
    assert!(status.success(), "the agent stops cleanly on SIGTERM: {status}\n{log}");
    assert!(log.contains("is stopping"), "the daemon told the agent it stopped:\n{log}");
}

#[test]
fn an_agent_restarted_within_the_silence_timeout_finishes_the_mission() {
    let dir = temp("restart");
    let fleet = format!("rst{}", std::process::id());
    let mut procs = Procs(vec![daemon(&fleet, &dir, &["--silence-timeout", "5"])]);
    procs.0.push(agent(&fleet, 1, 40, &dir.join("agent-a.log")));
    std::thread::sleep(Duration::from_secs(3));
    // kill -9: no bye; the restarted agent says hello under the same id while
    // the daemon still holds the old one's goal
    procs.0[1].kill().unwrap();
    let _ = procs.0[1].wait();
    procs.0.push(agent(&fleet, 1, 0, &dir.join("agent-b.log")));
    let status = wait(&mut procs.0[0], Duration::from_secs(150));
    assert!(status.success(), "daemon failed: {status}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["finished"], true, "{summary}");
    assert!(summary["coverage"].as_f64().unwrap() >= 0.99, "{}", summary["coverage"]);
    let status = wait(&mut procs.0[2], Duration::from_secs(20));
    assert!(status.success(), "the restarted agent finished: {status}");
}

#[test]
fn a_daemon_killed_and_restarted_from_its_state_dir_resumes_the_map() {
    let dir = temp("state");
    let state = dir.join("state");
    let fleet = format!("st{}", std::process::id());
    let state_args = ["--state-dir", state.to_str().unwrap(), "--snapshot-every", "0.5"];
    let mut procs = Procs(vec![daemon(&fleet, &dir, &state_args)]);
    procs.0.push(agent(&fleet, 1, 20, &dir.join("agent.log")));
    std::thread::sleep(Duration::from_secs(4));
    procs.0[0].kill().unwrap(); // -9: only the snapshots survive
    let _ = procs.0[0].wait();
    assert!(state.join("coordinator.state").exists(), "a snapshot was written");
    let log = std::fs::File::create(dir.join("daemon2.log")).unwrap();
    procs.0[0] = daemon_logged(&fleet, &dir, &state_args, Stdio::from(log));
    let status = wait(&mut procs.0[0], Duration::from_secs(150));
    let log = std::fs::read_to_string(dir.join("daemon2.log")).unwrap();
    assert!(status.success(), "{status}\n{log}");
    assert!(log.contains("resumed from"), "{log}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["finished"], true, "{summary}");
    assert!(summary["coverage"].as_f64().unwrap() >= 0.99, "{summary}");
    assert_eq!(summary["lost_tiles"], 0, "{summary}");
    // only what changed since the snapshot came again, not the whole map
    let (tiles, resent) = (summary["tiles"].as_u64().unwrap(), summary["resynced_tiles"].as_u64().unwrap());
    assert!(resent * 2 < tiles, "{resent} of {tiles} tiles re-sent");
    let robot = &summary["robots"][0];
    assert!(robot["goals"].as_u64().unwrap() > 1, "the robot's goal count carried over: {robot}");
    let status = wait(&mut procs.0[1], Duration::from_secs(20));
    assert!(status.success(), "the agent never noticed a restart it did not need to: {status}");
}

/// The children of process `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(child) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        // pid (comm) state ppid …: the comm may hold spaces, so read after the last ')'
        let ppid = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok());
        if ppid == Some(pid) {
            out.push(child);
        }
    }
    out
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| !s.rsplit_once(')').is_some_and(|(_, r)| r.trim_start().starts_with('Z')))
}

fn explore(dir: &std::path::Path) -> Child {
    p2x()
        .args(["explore", "--building", "small-office", "--robots", "2", "--step-hz", "5", "--out"])
        .arg(dir.join("run.png"))
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("explore.log")).unwrap())
        .spawn()
        .unwrap()
}

#[test]
fn explore_forwards_sigterm_to_its_children_and_fails_when_one_dies() {
    let dir = temp("explore");
    // SIGTERM: forwarded, every child gone, a clear error
    let mut run = explore(&dir);
    std::thread::sleep(Duration::from_secs(3));
    let kids = children_of(run.id());
    assert_eq!(kids.len(), 3, "daemon and two agents");
    terminate(&run);
    let status = wait(&mut run, Duration::from_secs(20));
    let log = std::fs::read_to_string(dir.join("explore.log")).unwrap();
    assert!(!status.success() && log.contains("stopped by a signal"), "{status}\n{log}");
    assert!(kids.iter().all(|&k| !alive(k)), "children left running after SIGTERM");
    // an agent killed under it: explore ends at once with the agent named
    let mut run = explore(&dir);
    std::thread::sleep(Duration::from_secs(3));
    let kids = children_of(run.id());
    let agent = *kids.iter().max().unwrap(); // started last
    let pid = rustix::process::Pid::from_raw(agent as i32).unwrap();
    rustix::process::kill_process(pid, rustix::process::Signal::KILL).unwrap();
    let status = wait(&mut run, Duration::from_secs(20));
    let log = std::fs::read_to_string(dir.join("explore.log")).unwrap();
    assert!(!status.success() && log.contains("agent 2 failed"), "{status}\n{log}");
    assert!(kids.iter().all(|&k| !alive(k)), "children left running after an agent died");
}
