//! ROS 2 over Zenoh against implementations nobody here wrote: a Python
//! peer (`eclipse-zenoh`, the Zenoh version p2x links; `rosbags` for CDR
//! and the RIHS01 type hashes) plays a ROS 2 robot. Its `LaserScan` and
//! `PoseStamped` go into `p2x agent --sensor ros2`; the agent's goal comes
//! back as a `PoseStamped`; `p2x daemon --ros2` publishes the merged map
//! as an `OccupancyGrid`, which `rosbags` decodes: size, resolution,
//! origin and values are checked against the world and the scan.
//! Needs `$P2X_PYTHON` with both packages (`scripts/test.sh` makes it).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::{Command, Stdio};

use p2x_core::Cell;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

#[test]
fn a_laser_scan_in_over_zenoh_gives_an_occupancy_grid_and_a_goal_out() {
    let python = std::env::var_os("P2X_PYTHON").map(PathBuf::from).expect(
        "P2X_PYTHON is not set: run the tests with scripts/test.sh (a virtual environment with rosbags and eclipse-zenoh)",
    );
    let (fleet_port, daemon_port, agent_port) = (free_port(), free_port(), free_port());
    let fleet = format!("ros2test{}", std::process::id());
    let ep = |p: u16| format!("tcp/127.0.0.1:{p}");
    let domain = "7";
    let daemon = p2x_tests::p2x()
        .args(["daemon", "--transport", "zenoh", "--fleet", &fleet, "--zenoh-listen", &ep(fleet_port)])
        .args(["--ros2", domain, "--ros2-listen", &ep(daemon_port), "--max-runtime", "60", "--progress-every", "0"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let agent = p2x_tests::p2x()
        .args(["agent", "--transport", "zenoh", "--fleet", &fleet, "--zenoh-connect", &ep(fleet_port), "--id", "1"])
        .args(["--sensor", "ros2", "--ros2", domain, "--ros2-listen", &ep(agent_port), "--building", "small-office"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut procs = p2x_tests::Procs(vec![daemon, agent]);
    // the agent's map frame: the small-office world (seed 7, 0.2 m), the robot on a free cell
    let mut params = p2x_sim::generate::BuildingParams::preset("small-office").unwrap();
    params.resolution_m = 0.2;
    let world = p2x_sim::World::from_grid("small-office", p2x_sim::generate::generate_building(&params, 7)).grid;
    let start = (0..world.len()).find(|&i| {
        world.cells()[i] == Cell::Free && {
            let p = world.pos(i);
            p.row > 20 && p.col > 20
        }
    });
    let (x, y) = world.cell_to_world(world.pos(start.unwrap()));
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("py/ros2_peer.py");
    let out = Command::new(python)
        .arg(&script)
        .args([domain, &ep(agent_port), &ep(daemon_port), &x.to_string(), &y.to_string(), "0.3", "40"])
        .output()
        .unwrap();
    let still_running: Vec<bool> = procs.0.iter_mut().map(|c| matches!(c.try_wait(), Ok(None))).collect();
    assert!(out.status.success(), "the ROS 2 peer failed: {}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    assert_eq!(
        still_running,
        [true, true],
        "the daemon or the agent died (a garbage scan and one out of bounds were sent)"
    );
    // our type hashes are rosbags' own RIHS01 computation, and the keys are rmw_zenoh's
    let hashes = &r["hashes"];
    for (name, ours) in [
        ("nav_msgs/msg/OccupancyGrid", p2x_protocol::ros2::OCCUPANCY_GRID.hash),
        ("sensor_msgs/msg/LaserScan", p2x_protocol::ros2::LASER_SCAN.hash),
        ("geometry_msgs/msg/PoseStamped", p2x_protocol::ros2::POSE_STAMPED.hash),
    ] {
        assert_eq!(hashes[name], ours, "{name}");
    }
    let m = &r["map"];
    assert_eq!(
        m["key"],
        format!(
            "{domain}/map/nav_msgs::msg::dds_::OccupancyGrid_/{}",
            hashes["nav_msgs/msg/OccupancyGrid"].as_str().unwrap()
        )
    );
    assert_eq!(
        (m["width"].as_u64(), m["height"].as_u64()),
        (Some(world.width() as u64), Some(world.height() as u64)),
        "{m}"
    );
    assert!((m["resolution"].as_f64().unwrap() - 0.2).abs() < 1e-6, "{m}");
    let (ox, oy) = world.origin_m();
    assert!(
        (m["origin"][0].as_f64().unwrap() - ox).abs() < 1e-9 && (m["origin"][1].as_f64().unwrap() - oy).abs() < 1e-9,
        "{m}"
    );
    assert_eq!(m["frame_id"], "map");
    assert_eq!(m["orientation_w"], 1.0);
    assert_eq!(m["attachment_len"], 32, "rmw_zenoh's attachment: {m}");
    let values = m["values"].as_object().unwrap();
    assert!(values.keys().all(|k| ["-1", "0", "100"].contains(&k.as_str())), "{m}");
    // the scan: free out to 3 m over three quarters of the turn, a wall there
    let count = |k: &str| values.get(k).and_then(|v| v.as_u64()).unwrap_or(0);
    assert!(count("0") > 300 && count("100") > 40, "{m}");
    assert_eq!(m["at_robot"], 0, "the robot's cell is free: {m}");
    let g = &r["goal"];
    assert_eq!(g["frame_id"], "map", "{r}");
    assert!(
        g["key"]
            .as_str()
            .unwrap()
            .starts_with(&format!("{domain}/goal_pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_")),
        "{g}"
    );
    // the goal is a frontier of what the scan saw: within its 12 m reach
    let (gx, gy) = (g["x"].as_f64().unwrap(), g["y"].as_f64().unwrap());
    assert!(((gx - x).powi(2) + (gy - y).powi(2)).sqrt() < 12.5, "{g}");
}
