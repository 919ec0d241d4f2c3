//! The `p2x` binary end to end: the CI manifest through `p2x bench`, the main
//! job, and clear errors for bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;

fn p2x() -> Command {
    Command::new(env!("CARGO_BIN_EXE_p2x"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("p2x-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn bench_runs_the_ci_manifest() {
    let dir = temp("bench");
    let json = dir.join("runs.json");
    let out = p2x()
        .args(["bench", "--manifest"])
        .arg(repo().join("bench/ci-3.tsv"))
        .args(["--strategy", "nearest,nbv,tsp,p2-observed,oracle", "--threads", "2", "--json"])
        .arg(&json)
        .arg("--render")
        .arg(dir.join("png"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("all scenes: 3 scenes") && stdout.contains("oracle (eval only)"), "{stdout}");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 15);
    for r in runs {
        assert_eq!(r["outcome"], "complete", "{r}");
        assert!(r["coverage"].as_f64().unwrap() >= 0.99, "{r}");
    }
    assert_eq!(std::fs::read_dir(dir.join("png")).unwrap().count(), 15);
}

#[test]
fn explore_runs_the_built_in_building() {
    let dir = temp("explore");
    let png = dir.join("run.png");
    let out = p2x().args(["explore", "--building", "small-office", "--out"]).arg(&png).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("outcome          Complete"), "{stdout}");
    assert!(stdout.contains("coverage         100.00 %"), "{stdout}");
    assert!(stdout.contains("robot 1") && stdout.contains("separate processes"), "{stdout}");
    let ended = stdout.lines().find(|l| l.starts_with("goals ended")).expect("how goals ended");
    assert!(ended.contains(" cleared") && !ended.contains("null") && !ended.contains(" 0 cleared"), "{ended}");
    assert!(std::fs::metadata(&png).unwrap().len() > 100);
}

#[test]
fn explore_with_the_ground_truth_sends_p2_tour_s_plans_to_the_agent() {
    let dir = temp("explore-gt");
    let png = dir.join("run.png");
    let args = ["explore", "--building", "small-office", "--strategy", "p2-tour", "--model", "ground-truth", "--out"];
    let out = p2x().args(args).arg(&png).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("outcome          Complete"), "{stdout}");
    assert!(stdout.contains("coverage         100.00 %"), "{stdout}");
    // every goal a plan beyond the frontier, ended when its cells were seen
    let ended = stdout.lines().find(|l| l.starts_with("goals ended")).expect("how goals ended");
    let seen: u32 = ended.split(", ").find_map(|p| p.strip_suffix(" seen")?.parse().ok()).expect(ended);
    assert!(seen > 0 && ended.contains(" 0 cleared"), "{ended}");
    // the daemon alone has no world to read the truth from
    let out = p2x().args(["daemon", "--strategy", "p2-tour", "--model", "ground-truth"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("--evaluate"), "{stderr}");
}

#[test]
fn explore_secure_runs_the_fleet_over_mutual_tls() {
    let dir = temp("secure");
    let json = dir.join("summary.json");
    let out = p2x()
        .args(["explore", "--secure", "--robots", "2", "--building", "small-office", "--out"])
        .arg(dir.join("run.png"))
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("mutual TLS"), "{stderr}");
    assert!(stdout.contains("outcome          Complete") && stdout.contains("over zenoh"), "{stdout}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // the one drop allowed: a robot's last message arriving after its
    // liveliness token has gone at the end (seen once in CI), counted apart
    let drops = s["drops"].as_object().unwrap();
    assert!(drops.keys().all(|cause| cause == "after_leaving"), "{s}");
    assert!(s["dropped_messages"].as_u64().unwrap() <= 2, "{s}");
    assert_eq!(s["lost_tiles"], 0, "{s}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = temp("bad");
    let manifest = dir.join("m.tsv");
    std::fs::write(&manifest, "file\trow\tcol\nmissing.png\t1\t1\n").unwrap();
    let out = p2x().args(["bench", "--manifest"]).arg(&manifest).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("missing.png") && err.contains("m.tsv:2"), "{err}");
    let out = p2x().args(["bench", "--manifest"]).arg(&manifest).args(["--strategy", "bogus"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown strategy `bogus`"));
    let out = p2x().args(["explore", "--building", "castle"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("unknown building preset"));
    // numbers that once panicked or were silently changed: each error names its flag
    for (cmd, flag, value) in [
        ("daemon", "--silence-timeout", "-1"),
        ("daemon", "--silence-timeout", "NaN"),
        ("daemon", "--max-runtime", "1e300"),
        ("agent", "--publish-hz", "0"),
        ("agent", "--solo-after", "inf"),
        ("explore", "--timeout", "-5"),
        ("loadtest", "--rate-hz", "nan"),
        ("loadtest", "--agent-sched", "bogus"),
    ] {
        let out = p2x().args([cmd, &format!("{flag}={value}")]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(flag) && !err.contains("panicked"),
            "{cmd} {flag}={value}: {err}"
        );
    }
    let out = p2x().args(["explore", "--start-cell=-1,-1"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--start-cell"), "{err}");
}

#[test]
fn fuzzing_the_receive_path_coordinator_and_agent_finds_no_panic() {
    let dir = temp("fuzz");
    let json = dir.join("fuzz.json");
    let out = p2x().args(["fuzz", "--inputs", "300000", "--seed", "5", "--json"]).arg(&json).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["panics"], 0);
    assert!(r["accepted"].as_u64().unwrap() > 10_000, "{r}");
    assert!(r["coordinator_messages"].as_u64().unwrap() > 10_000, "{r}");
    assert!(r["dropped"]["malformed"].as_u64().unwrap() > 10_000, "{r}");
    assert!(r["dropped"]["spoofed"].as_u64().unwrap() > 1_000, "{r}");
}

#[test]
fn tsp_solves_a_tsplib_file() {
    let dir = temp("tsp");
    let file = dir.join("sq.tsp");
    std::fs::write(&file, "NAME: sq\nTYPE: TSP\nDIMENSION: 4\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n1 0 0\n2 0 10\n3 10 10\n4 10 0\nEOF\n").unwrap();
    let out = p2x().arg("tsp").arg(&file).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && stdout.contains("tour length 40 "), "{stdout}");
    let out = p2x().arg("tsp").arg(&file).args(["--open-from", "2"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("open path length 30 "));
    let out = p2x().arg("tsp").arg(&file).args(["--open-from", "9"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("not a node"));
}

/// Published TSPLIB optima (Reinelt 1991): the solver must reach them within
/// 1 % and can never beat them.
#[test]
fn tsp_reaches_published_tsplib_optima() {
    for (file, optimum) in [("br17.atsp", 39.0), ("kroA100.tsp", 21282.0)] {
        let out = p2x().arg("tsp").arg(repo().join("bench/tsplib").join(file)).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let length: f64 = stdout
            .split("tour length ")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{file}: {stdout}"));
        assert!(length >= optimum && length <= optimum * 1.01, "{file}: {length} vs optimum {optimum}");
    }
}

#[test]
fn segment_draws_rooms_and_writes_json() {
    let dir = temp("segment");
    let map = repo().join("../shared/data/ipa_maps/test_maps/office_a_furnitures.png");
    let json = dir.join("rooms.json");
    let out =
        p2x().arg("segment").arg(&map).arg("--out").arg(dir.join("seg.png")).arg("--json").arg(&json).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rooms = doc["rooms"].as_array().unwrap();
    // the ground truth has 27 rooms
    assert!((20..=35).contains(&rooms.len()), "{} rooms", rooms.len());
    assert!(rooms.iter().all(|r| r["area_m2"].as_f64().unwrap() >= 3.0));
    assert!(doc["edges"].as_array().unwrap().len() >= rooms.len() - 1, "the graph is connected");
    assert!(std::fs::metadata(dir.join("seg.png")).unwrap().len() > 1000);
}

/// The annotated Zenoh configs in deploy/ are valid Zenoh configs.
#[test]
fn deploy_zenoh_configs_parse() {
    for f in ["zenoh-router.json5", "zenoh-peer.json5", "zenoh-compose.json5"] {
        let path = repo().join("deploy").join(f);
        zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}

/// `p2x dataset` on a few dev scenes: NumPy files of the right shape, a
/// split by scene with no scene in two parts.
#[test]
fn dataset_writes_windows_split_by_scene() {
    let data = repo().join("../shared/data/p2explore_kth");
    // a small data set into `dir`, with `extra` arguments
    let dataset = |dir: &std::path::Path, extra: &[&str]| {
        let out = p2x()
            .args([
                "dataset",
                "--data",
                data.to_str().unwrap(),
                "--limit",
                "4",
                "--per-run",
                "3",
                "--clutter-draws",
                "1",
            ])
            .args(extra)
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    let dir = temp("dataset");
    dataset(&dir, &[]);
    let split: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("split.json")).unwrap()).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let mut total = 0;
    for part in ["train", "val", "test"] {
        for s in split[part].as_array().unwrap() {
            assert!(seen.insert(s.as_str().unwrap().to_string()), "{s} in two parts");
        }
        let x = std::fs::read(dir.join(format!("{part}_x.npy"))).unwrap();
        let y = std::fs::read(dir.join(format!("{part}_y.npy"))).unwrap();
        assert_eq!(x.len(), y.len());
        let header_len = u16::from_le_bytes([x[8], x[9]]) as usize;
        let n = (x.len() - 10 - header_len) / (128 * 128);
        assert_eq!((x.len() - 10 - header_len) % (128 * 128), 0);
        assert!(x[10 + header_len..].iter().all(|&b| b <= 2), "codes 0, 1, 2 only");
        total += n;
    }
    assert_eq!(seen.len(), 4);
    assert!(total >= 4 * 2, "every run gave windows, got {total}");

    // more windows for the same split: new starts and clutter, the old split
    let more = temp("dataset-more");
    dataset(&more, &["--seed", "2", "--split-seed", "1"]);
    let read = |d: &std::path::Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(&dir, "split.json"), read(&more, "split.json"));
    assert_ne!(read(&dir, "train_x.npy"), read(&more, "train_x.npy"), "other starts and clutter");
    let readme = String::from_utf8(read(&more, "README.md")).unwrap();
    assert!(readme.contains("--seed 2 --split-seed 1"), "{readme}");
}

/// `p2x dataset` over every source format (P² Explore PNGs, R2V text, IPA
/// PNGs, HouseExpo JSON, the generator) and two recording strategies: every
/// source and strategy gives windows, `test` holds only `p2explore_kth`
/// scenes and `test_extra` the others'.
#[test]
fn dataset_covers_every_source_and_strategy() {
    let dir = temp("dataset-all");
    let data = repo().join("../shared/data");
    let out = p2x()
        .args(["dataset", "--data", data.to_str().unwrap(), "--limit", "7", "--generated", "7", "--per-run", "2"])
        .args(["--clutter-draws", "0", "--strategies", "nbv,nearest", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let meta = |part: &str| std::fs::read_to_string(dir.join(format!("{part}_meta.tsv"))).unwrap();
    let column = |text: &str, k: usize| -> std::collections::BTreeSet<String> {
        text.lines().skip(1).map(|l| l.split('\t').nth(k).unwrap().to_string()).collect()
    };
    let train = meta("train");
    let sources: Vec<String> = column(&train, 0).into_iter().collect();
    assert_eq!(sources, ["generated", "houseexpo", "ipa", "kth", "r2v"], "{train}");
    assert_eq!(column(&train, 3).into_iter().collect::<Vec<_>>(), ["nbv", "nearest"]);
    assert_eq!(column(&meta("test"), 0).into_iter().collect::<Vec<_>>(), ["kth"]);
    let extra = column(&meta("test_extra"), 0);
    assert!(!extra.is_empty() && !extra.contains("kth"), "{extra:?}");
    // no scene in two parts
    let split: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("split.json")).unwrap()).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for part in ["train", "val", "test"] {
        for s in split[part].as_array().unwrap() {
            assert!(seen.insert(s.as_str().unwrap().to_string()), "{s} in two parts");
        }
    }
    assert_eq!(seen.len(), 7 * 4 + 5, "7 scenes of each source, HouseExpo has 5");
}

#[test]
fn bench_transport_writes_one_json_record_per_transport_and_size() {
    let dir = temp("transport");
    let json = dir.join("t.json");
    let out = p2x()
        .args(["bench-transport", "--transports", "iceoryx2,zenoh,shm-raw", "--sizes", "64,65536"])
        .args(["--round-trips", "20", "--burst", "10", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = r.as_array().unwrap();
    assert_eq!(rows.len(), 6);
    let names: Vec<_> = rows.iter().map(|r| r["transport"].as_str().unwrap()).collect();
    assert_eq!(names, ["iceoryx2", "iceoryx2", "zenoh", "zenoh", "shm-raw", "shm-raw"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("iceoryx2 ÷ shm-raw"), "the ratio to the floor: {stdout}");
    for row in rows {
        for field in ["rtt_p50_us", "rtt_p99_us", "mib_per_s"] {
            assert!(row[field].as_f64().unwrap() > 0.0, "{row}");
        }
        assert!(row["transport"].is_string() && row["size_bytes"].as_u64().is_some(), "{row}");
    }
}

#[test]
fn bench_cycle_times_the_coordinator_s_stages_and_every_stage_of_a_scripted_mission() {
    let dir = temp("cycle");
    let json = dir.join("c.json");
    let run = |extra: &[&str]| -> serde_json::Value {
        let out = p2x()
            .args(["bench-cycle", "--area-m2", "600", "--robots", "2", "--cycles", "400", "--json"])
            .arg(&json)
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let names = |r: &serde_json::Value| -> Vec<String> {
        r["stages"].as_array().unwrap().iter().map(|s| s["stage"].as_str().unwrap().to_string()).collect()
    };
    let sane = |r: &serde_json::Value| {
        for s in r["stages"].as_array().unwrap().iter().chain([&r["cycle"]]) {
            let (p50, p99, max) =
                (s["p50_ms"].as_f64().unwrap(), s["p99_ms"].as_f64().unwrap(), s["max_ms"].as_f64().unwrap());
            assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{s}");
        }
        assert!(r["cycle"]["max_ms"].as_f64().unwrap() > 0.0);
        assert_eq!(r["explored"], true, "a small floor is explored within 400 cycles: {r}");
        assert!(r["decisions"].as_u64().unwrap() >= 2 && r["tiles_merged"].as_u64().unwrap() > 0, "{r}");
        assert!(r["known_m2"].as_f64().unwrap() > 300.0, "{r}");
    };
    // the default: the daemon's coordinator, stepped on a fake clock
    let r = run(&[]);
    assert_eq!(r["engine"], "coordinator");
    assert_eq!(
        names(&r),
        ["merge", "frontiers", "segmentation", "goal-check", "assignment", "pass", "prediction", "decision"]
    );
    sane(&r);
    assert!(r["stages"][5]["max_ms"].as_f64().unwrap() > 0.0, "passes planned: {r}");
    assert!(r["stages"][0]["max_ms"].as_f64().unwrap() > 0.0, "tiles merged: {r}");
    // the scripted cycle, stage by stage
    let r = run(&["--engine", "scripted"]);
    assert_eq!(r["engine"], "scripted");
    assert_eq!(
        names(&r),
        [
            "merge",
            "frontiers",
            "segmentation",
            "room-graph",
            "room-order",
            "goal-check",
            "prediction",
            "allocation",
            "choices"
        ]
    );
    sane(&r);
    // with the rooms divided among the robots it is explored too, and the
    // allocation stage does work
    let r = run(&["--engine", "scripted", "--room-allocation"]);
    assert_eq!(r["explored"], true, "{r}");
    assert!(r["stages"][7]["max_ms"].as_f64().unwrap() > 0.0, "{r}");
    let r = run(&["--room-allocation"]);
    assert_eq!(r["explored"], true, "{r}");
    // a bad floor is refused with the argument named
    let bad = p2x().args(["bench-cycle", "--area-m2=10"]).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--area-m2"));
}
