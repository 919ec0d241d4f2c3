//! The fleet end to end, as separate processes: the `p2x daemon` and
//! `p2x agent` binaries over Zenoh on loopback and over iceoryx2, on a real
//! dev scene. Every wait is bounded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use p2x_tests::{p2x, wait, Procs};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use p2x_core::{Cell, Grid};

fn scene_named(name: &str) -> PathBuf {
    p2x_tests::kth_scene(name)
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("p2x-fleet-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small dev scene (fast), and a medium one for the kill test.
fn scene() -> PathBuf {
    scene_named("0510030939_A_40_1_103")
}

/// Read an ASCII map written by `--map-out`.
fn read_map(path: &Path) -> Grid {
    Grid::from_ascii(&std::fs::read_to_string(path).unwrap(), 0.2).unwrap()
}

struct Run {
    summary: serde_json::Value,
    merged: Grid,
    agent_maps: Vec<Grid>,
}

/// Daemon + `starts.len()` agents; `kill_after` kills agent 1 after that long.
fn fleet(
    world: &Path,
    transport: &str,
    starts: &[(u32, u32)],
    step_hz: u32,
    kill_after: Option<Duration>,
) -> (Run, Option<f64>) {
    let tag = format!("{transport}{}{}", starts.len(), if kill_after.is_some() { "k" } else { "" });
    let dir = temp(&tag);
    let fleet = format!("t{}{tag}", std::process::id());
    let world_args = ["--world", world.to_str().unwrap()];
    let mut transport_args = vec!["--transport".to_string(), transport.into(), "--fleet".into(), fleet];
    let mut agent_transport = transport_args.clone();
    if transport == "zenoh" {
        let port = p2x_protocol::bus::zenoh::free_loopback_port().unwrap();
        transport_args.extend(["--zenoh-listen".into(), format!("tcp/127.0.0.1:{port}")]);
        agent_transport.extend(["--zenoh-connect".into(), format!("tcp/127.0.0.1:{port}")]);
    }
    let summary_path = dir.join("summary.json");
    let merged_path = dir.join("merged.txt");
    let t0 = Instant::now();
    let daemon = p2x()
        .arg("daemon")
        .args(&transport_args)
        .args(world_args)
        .args(["--evaluate", "--max-runtime", "240", "--progress-every", "0"])
        .args(["--expect-robots", &starts.len().to_string()])
        .arg("--summary-json")
        .arg(&summary_path)
        .arg("--map-out")
        .arg(&merged_path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut procs = Procs(vec![daemon]);
    for (k, (r, c)) in starts.iter().enumerate() {
        let agent = p2x()
            .arg("agent")
            .args(&agent_transport)
            .args(world_args)
            .args([
                "--id",
                &(k + 1).to_string(),
                "--start-cell",
                &format!("{r},{c}"),
                "--step-hz",
                &step_hz.to_string(),
            ])
            .arg("--map-out")
            .arg(dir.join(format!("agent{}.txt", k + 1)))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join(format!("agent{}.log", k + 1))).unwrap())
            .spawn()
            .unwrap();
        procs.0.push(agent);
    }
    let mut killed_at = None;
    if let Some(after) = kill_after {
        std::thread::sleep(after);
        procs.0[1].kill().unwrap();
        killed_at = Some(t0.elapsed().as_secs_f64());
    }
    let status = wait(&mut procs.0[0], Duration::from_secs(300));
    assert!(status.success(), "daemon failed: {status}");
    let mut agent_maps = Vec::new();
    for (k, child) in procs.0.iter_mut().enumerate().skip(1) {
        if killed_at.is_some() && k == 1 {
            continue;
        }
        let status = wait(child, Duration::from_secs(20));
        let log = std::fs::read_to_string(dir.join(format!("agent{k}.log"))).unwrap_or_default();
        assert!(status.success(), "agent {k} failed: {status}\n{log}");
        agent_maps.push(read_map(&dir.join(format!("agent{k}.txt"))));
    }
    let summary = serde_json::from_str(&std::fs::read_to_string(&summary_path).unwrap()).unwrap();
    (Run { summary, merged: read_map(&merged_path), agent_maps }, killed_at)
}

/// The join of the agents' maps (occupied > free > unknown).
fn join(maps: &[Grid]) -> Grid {
    let mut out = maps[0].clone();
    for m in &maps[1..] {
        for (o, &c) in out.cells_mut().iter_mut().zip(m.cells()) {
            *o = p2x_core::grid::merge::merge_cell(*o, c);
        }
    }
    out
}

fn start_cells(scene: &Path) -> Vec<(u32, u32)> {
    let world = p2x_sim::load_world(scene, 0.2, None).unwrap();
    let start = p2x_sim::bench::random_start(&world, 7).unwrap();
    p2x_sim::fleet::spread_starts(&world.grid, start, 3).iter().map(|p| (p.row, p.col)).collect()
}

#[test]
fn three_agents_over_zenoh_explore_a_dev_scene() {
    let medium = scene_named("50055637");
    let (run, _) = fleet(&medium, "zenoh", &start_cells(&medium), 0, None);
    assert_eq!(run.summary["finished"], true);
    assert!(run.summary["coverage"].as_f64().unwrap() >= 0.99, "{}", run.summary["coverage"]);
    assert_eq!(run.summary["lost_tiles"], 0);
    assert_eq!(run.summary["dropped_messages"], 0, "{}", run.summary["drops"]);
    assert_eq!(run.merged, join(&run.agent_maps), "the merged map is what the agents observed");
    let robots = run.summary["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 3);
    assert!(robots.iter().all(|r| r["goals"].as_u64().unwrap() > 0), "every robot got goals");
}

#[test]
fn one_agent_over_iceoryx2_explores_a_dev_scene() {
    let (run, _) = fleet(&scene(), "iceoryx2", &start_cells(&scene())[..1], 0, None);
    assert_eq!(run.summary["finished"], true);
    assert!(run.summary["coverage"].as_f64().unwrap() >= 0.99, "{}", run.summary["coverage"]);
    assert_eq!(run.merged, run.agent_maps[0], "the merged map is exactly the agent's");
    assert!(run.merged.count(Cell::Unknown) < run.merged.len());
}

#[test]
fn a_killed_agent_is_noticed_and_the_others_finish() {
    let medium = scene_named("50055637");
    let (run, killed_at) = fleet(&medium, "zenoh", &start_cells(&medium), 100, Some(Duration::from_secs(3)));
    let robots = run.summary["robots"].as_array().unwrap();
    let gone = robots.iter().find(|r| r["robot"] == 1).unwrap();
    assert_eq!(gone["left"], true);
    let noticed = gone["left_at_s"].as_f64().unwrap() - killed_at.unwrap();
    assert!(noticed < 3.5, "noticed {noticed:.2} s after the kill");
    assert_eq!(run.summary["finished"], true);
    assert!(run.summary["coverage"].as_f64().unwrap() >= 0.99, "{}", run.summary["coverage"]);
}

/// Distribution must not change the decisions: one robot over iceoryx2
/// drives the path the in-process benchmark drives (within 5 %).
#[test]
fn single_robot_explore_matches_the_benchmark() {
    let dir = temp("bench");
    let manifest = dir.join("one.tsv");
    std::fs::write(&manifest, format!("file\trow\tcol\n{}\t-1\t-1\n", scene().display())).unwrap();
    let json = dir.join("bench.json");
    let out = p2x()
        .args(["bench", "--manifest", manifest.to_str().unwrap(), "--strategy", "tsp", "--seed", "7", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bench: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let bench_m = bench["runs"][0]["path_length_m"].as_f64().unwrap();
    let (r, c) =
        (bench["runs"][0]["start_cell"][0].as_u64().unwrap(), bench["runs"][0]["start_cell"][1].as_u64().unwrap());
    let summary = dir.join("explore.json");
    let out = p2x()
        .args(["explore", "--world", scene().to_str().unwrap(), "--strategy", "tsp", "--seed", "7"])
        .args(["--start-cell", &format!("{r},{c}"), "--out"])
        .arg(dir.join("explore.png"))
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let explore_m = s["makespan_m"].as_f64().unwrap();
    assert!((explore_m - bench_m).abs() <= 0.05 * bench_m, "explore {explore_m:.1} m vs bench {bench_m:.1} m");
}
