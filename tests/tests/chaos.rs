//! `p2x chaos` end to end: a seeded mission over Zenoh with kills,
//! restarts, a pause past the silence timeout and a hostile peer. The run
//! must finish at ≥ 99 % coverage with nothing lost, no crash and no spoof
//! accepted; the command itself exits non-zero otherwise. The `--secure`
//! mode is measured by hand (README): Zenoh 1.10.2's TLS link shares one
//! rustls stream between its reader and writer without a lock
//! (eclipse-zenoh/zenoh#2557), and under chaos load that crashed the daemon
//! once in CI, so it is not a CI gate until Zenoh fixes it. Every spoof is
//! still refused in CI by `tests/secure.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

fn chaos(extra: &[&str]) -> serde_json::Value {
    let json = std::env::temp_dir().join(format!("p2x-chaos-{}-{}.json", std::process::id(), extra.len()));
    let out = p2x_tests::p2x()
        .args(["chaos", "--robots", "3", "--seed", "2", "--json"])
        .arg(&json)
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

#[test]
fn a_mission_survives_kills_pauses_and_a_hostile_peer() {
    for (mode, extra) in [("open", &[][..])] {
        let r = chaos(extra);
        assert_eq!(r["outcome"], "Complete", "{mode}: {r}");
        assert!(r["coverage"].as_f64().unwrap() >= 0.99, "{mode}: {r}");
        assert_eq!((r["tiles_lost"].as_u64(), r["crashes"].as_u64()), (Some(0), Some(0)), "{mode}: {r}");
        let faults = &r["faults_injected"];
        for kind in ["daemon_kill9", "agent_kill9", "agent_pause", "hostile_garbage", "hostile_header_not_key"] {
            assert!(faults[kind].as_u64().unwrap_or(0) >= 1, "{mode}: no {kind} injected: {r}");
        }
        if mode == "secure" {
            assert!(r["spoof_attempts"].as_u64().unwrap() > 10, "{r}");
            assert_eq!(r["spoofs_accepted"], 0, "{r}");
        }
    }
}
