//! `p2x chaos` end to end: a seeded mission over Zenoh with kills,
//! restarts, a pause past the silence timeout and a hostile peer, in the
//! open and with `--secure` (mutual TLS and access control, every spoof
//! tried; Zenoh's TLS link patched in `third_party/` for
//! eclipse-zenoh/zenoh#2557). The run must finish at ≥ 99 % coverage with
//! nothing lost, no crash and no spoof accepted; the command itself exits
//! non-zero otherwise.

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
    // `--duration 1`: the soak's report with one mission in it
    for (mode, extra) in [("open", &[][..]), ("secure", &["--secure", "--duration", "1"][..])] {
        let r = chaos(extra);
        assert_eq!(r["outcome"], "Complete", "{mode}: {r}");
        assert!(r["coverage"].as_f64().unwrap() >= 0.99, "{mode}: {r}");
        assert_eq!((r["tiles_lost"].as_u64(), r["crashes"].as_u64()), (Some(0), Some(0)), "{mode}: {r}");
        let faults = &r["faults_injected"];
        for kind in ["daemon_kill9", "agent_kill9", "agent_pause", "hostile_garbage", "hostile_header_not_key"] {
            assert!(faults[kind].as_u64().unwrap_or(0) >= 1, "{mode}: no {kind} injected: {r}");
        }
        let missions = r["missions"].as_array().unwrap();
        assert_eq!(missions.len(), 1, "{mode}: {r}");
        assert_eq!(missions[0]["outcome"], "Complete", "{mode}: {r}");
        let rss = r["daemon_rss_last_mib"].as_f64().unwrap();
        assert!(rss > 1.0 && rss == r["daemon_rss_first_mib"].as_f64().unwrap(), "{mode}: {r}");
        assert!(!r["daemon_rss_curve_mib"].as_array().unwrap().is_empty(), "{mode}: {r}");
        if mode == "secure" {
            assert!(r["spoof_attempts"].as_u64().unwrap() > 10, "{r}");
            assert_eq!(r["spoofs_accepted"], 0, "{r}");
            assert!(faults["hostile_spoof_no_certificate"].as_u64().unwrap_or(0) >= 1, "{r}");
        }
    }
}
