//! `p2x explore --record mission.mcap`, read back by an independent MCAP
//! reader (the Python `mcap` package, with `mcap-protobuf-support` to
//! decode the map from the schema embedded in the file): the channels,
//! their schemas and encodings, the message counts, and the final map.
//! The mission runs `p2`, so the predicted rooms and the predicted floor
//! are there too, and each robot's route on `/plan`.
//! Needs `$P2X_PYTHON` with those packages (`scripts/test.sh` makes it).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;

fn python() -> PathBuf {
    std::env::var_os("P2X_PYTHON").map(PathBuf::from).expect(
        "P2X_PYTHON is not set: run the tests with scripts/test.sh (a virtual environment with mcap and \
         mcap-protobuf-support)",
    )
}

#[test]
fn a_recorded_mission_reads_back_in_an_independent_mcap_reader() {
    let dir = p2x_tests::temp_dir("mcap");
    let mcap = dir.join("mission.mcap");
    let summary = dir.join("summary.json");
    let out = p2x_tests::p2x()
        .args(["explore", "--building", "small-office", "--robots", "2", "--step-hz", "25", "--strategy", "p2"])
        .arg("--record")
        .arg(&mcap)
        .arg("--summary-json")
        .arg(&summary)
        .arg("--out")
        .arg(dir.join("explore.png"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("py/read_mcap.py");
    let read = Command::new(python()).arg(&script).arg(&mcap).output().unwrap();
    assert!(read.status.success(), "the mcap reader failed: {}", String::from_utf8_lossy(&read.stderr));
    let r: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    assert!(r["library"].as_str().unwrap().contains("foxglove"), "{r}");
    let channels = r["channels"].as_object().unwrap();
    let expect = [
        ("/map", "foxglove.Grid"),
        ("/rooms/observed", "foxglove.SceneUpdate"),
        ("/rooms/predicted", "foxglove.SceneUpdate"),
        ("/goals", "foxglove.SceneUpdate"),
        ("/plan", "foxglove.SceneUpdate"),
        ("/map/predicted", "foxglove.Grid"),
        ("/robot1/pose", "foxglove.PoseInFrame"),
        ("/robot1/path", "foxglove.PosesInFrame"),
        ("/robot2/pose", "foxglove.PoseInFrame"),
        ("/robot2/path", "foxglove.PosesInFrame"),
    ];
    for (topic, schema) in expect {
        let c = &channels.get(topic).unwrap_or_else(|| panic!("no channel {topic}: {r}"));
        assert_eq!((c["schema"].as_str(), c["message_encoding"].as_str()), (Some(schema), Some("protobuf")), "{topic}");
        assert_eq!(c["schema_encoding"], "protobuf", "{topic}");
        assert_eq!(c["messages"], c["summary_count"], "{topic}: the summary disagrees with the messages");
    }
    let count = |topic: &str| channels[topic]["messages"].as_u64().unwrap();
    // the mission lasts seconds: poses and goals at 10 Hz, the map at ≤ 1 Hz and at the end
    assert!(count("/robot1/pose") >= 20 && count("/goals") >= 20, "{r}");
    assert!(count("/map") >= 3 && count("/map") <= count("/robot1/pose"), "{r}");
    assert!(count("/rooms/observed") >= 1 && count("/robot1/path") >= 2, "{r}");
    // p2 segments FPUNet's prediction once per pass: its rooms are recorded too
    assert!(count("/rooms/predicted") >= 1, "{r}");
    // and the predicted floor, a grid of the map's frame and size
    assert!(count("/map/predicted") >= 1 && count("/plan") >= 20, "{r}");
    let (m, p) = (&r["last_map"], &r["last_predicted"]);
    assert_eq!((&p["column_count"], &p["rows"], &p["origin"]), (&m["column_count"], &m["rows"], &m["origin"]), "{r}");
    let values: Vec<&String> = p["values"].as_object().unwrap().keys().collect();
    assert!(values.iter().all(|v| ["-1", "0", "100"].contains(&v.as_str())), "{p}");
    // every robot's route went out, more than its two ends
    assert!(r["plan"]["routes"].as_u64() == Some(2) && r["plan"]["route_points"].as_u64() > Some(2), "{r}");
    // the last map is the final merged map: its free area is the one the daemon reports
    let m = &r["last_map"];
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let res = m["cell_size"][0].as_f64().unwrap();
    assert_eq!(m["frame_id"], "map");
    assert_eq!(m["fields"][0], serde_json::json!(["occupancy", 0, 2]), "one int8 field: {m}");
    let free_m2 = m["values"]["0"].as_u64().unwrap() as f64 * res * res;
    let reported = s["explored_free_m2"].as_f64().unwrap();
    assert!((free_m2 - reported).abs() < 1e-6, "decoded {free_m2} m² free, the daemon says {reported}");
    let values: Vec<&String> = m["values"].as_object().unwrap().keys().collect();
    assert!(values.iter().all(|v| ["-1", "0", "100"].contains(&v.as_str())), "{m}");
}
