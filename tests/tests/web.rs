//! The live web view in a real browser: `p2x explore --http` on a built-in
//! world, the page loaded twice in headless Chromium (Debian's `chromium`,
//! which `.ci/run` installs; `$P2X_CHROMIUM` names another), and the
//! screenshots' pixels checked: the map is drawn, the robot marker is
//! there, and the known map grows between the two shots. Hostile clients
//! (raw garbage, WebSocket garbage, a client that never reads) are
//! connected for the whole mission, which must still finish. The latency
//! from a merged tile to the page comes from the server's `/stats.json`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// A screenshot of `url` after `budget_ms` of the page's (virtual) time.
fn screenshot(url: &str, out: &Path, profile: &Path, budget_ms: u32) {
    p2x_tests::screenshot(url, out, profile, (1000, 700), budget_ms);
}

/// Pixel counts of a screenshot's map area (left of the side panel, below the bar).
#[derive(Debug, Clone, Copy)]
struct Pixels {
    /// Light pixels: free cells (white, or tinted by a room).
    free: usize,
    /// Black pixels: walls.
    walls: usize,
    /// Pure red: the robot marker.
    robot: usize,
}

/// Call `f(r, g, b)` for each pixel of a screenshot's map area (left of
/// the side panel, below the bar).
fn for_map_pixels(path: &Path, mut f: impl FnMut(i32, i32, i32)) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    for y in 40..h {
        for x in 0..w.saturating_sub(270) {
            let i = (y * w + x) * channels;
            f(buf[i] as i32, buf[i + 1] as i32, buf[i + 2] as i32);
        }
    }
}

fn pixels(path: &Path) -> Pixels {
    let mut p = Pixels { free: 0, walls: 0, robot: 0 };
    for_map_pixels(path, |r, g, b| {
        if r > 200 && g < 60 && b < 60 {
            p.robot += 1;
        } else if r + g + b > 3 * 165 {
            p.free += 1;
        } else if r + g + b < 30 {
            p.walls += 1;
        }
    });
    p
}

/// `p2x explore --http` on a free loopback port with `args`, its picture in
/// `dir`: the child, the address, the page's URL once printed, and a
/// thread collecting the rest of what it prints.
fn explore_with_web_view(
    dir: &Path,
    args: &[&str],
) -> (std::process::Child, String, String, std::thread::JoinHandle<Vec<String>>) {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let addr = format!("127.0.0.1:{port}");
    let t0 = Instant::now();
    let mut explore = p2x_tests::p2x()
        .arg("explore")
        .args(args)
        .args(["--http", &addr])
        .arg("--out")
        .arg(dir.join("explore.png"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(explore.stdout.take().unwrap()).lines();
    let url = loop {
        assert!(t0.elapsed() < Duration::from_secs(60), "no web view URL printed");
        let line = lines.next().expect("explore ended before printing the web view's URL").unwrap();
        if let Some(url) = line.strip_prefix("web view on ") {
            break url.trim().to_string();
        }
    };
    let printed = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
    (explore, addr, url, printed)
}

fn http_get(addr: &str, path: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    text.split_once("\r\n\r\n").map(|(_, body)| body.to_string()).unwrap_or_default()
}

/// A masked client WebSocket frame (text) carrying `payload`.
fn ws_frame(payload: &[u8]) -> Vec<u8> {
    let mask = [0x12u8, 0x34, 0x56, 0x78];
    let mut f = vec![0x81, 0x80 | payload.len() as u8];
    f.extend(mask);
    f.extend(payload.iter().enumerate().map(|(k, b)| b ^ mask[k % 4]));
    f
}

/// Open a WebSocket by hand (the upgrade, nothing read after it).
fn ws_upgrade(addr: &str) -> TcpStream {
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET /ws HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    )
    .unwrap();
    s
}

#[test]
fn the_live_page_draws_the_growing_map_and_its_robot_in_chromium() {
    let dir = p2x_tests::temp_dir("web");
    let t0 = Instant::now();
    let (mut explore, addr, url, printed) =
        explore_with_web_view(&dir, &["--building", "small-office", "--step-hz", "8", "--linger", "2"]);
    assert_eq!(url, format!("http://{addr}/"));

    // hostile clients, there for the whole mission
    let mut raw = TcpStream::connect(&addr).unwrap();
    raw.write_all(b"\x00\xffGARBAGE / HTTP/9.9\r\n\r\n\x01\x02\x03").unwrap();
    let mut ws_garbage = ws_upgrade(&addr);
    for junk in [&b"not json"[..], b"{\"ack\":\"x\"}", b"{\"ack\":1,\"more\":2}", &[0xc3u8, 0x28][..]] {
        ws_garbage.write_all(&ws_frame(junk)).unwrap();
    }
    let never_reads = ws_upgrade(&addr);

    let profile = dir.join("chromium-profile");
    let (first, second) = (dir.join("web-1.png"), dir.join("web-2.png"));
    screenshot(&url, &first, &profile, 1500);
    std::thread::sleep(Duration::from_secs(4));
    screenshot(&url, &second, &profile, 1500);
    let (a, b) = (pixels(&first), pixels(&second));
    println!("screenshots {} and {}: {a:?} then {b:?}", first.display(), second.display());
    assert!(a.free > 2_000 && a.walls > 300, "no map drawn in the first shot: {a:?}");
    assert!(a.robot > 30 && b.robot > 30, "no robot marker: {a:?} {b:?}");
    assert!(b.free as f64 > 1.1 * a.free as f64, "the map did not grow between the shots: {a:?} then {b:?}");

    let stats: serde_json::Value = serde_json::from_str(&http_get(&addr, "/stats.json")).unwrap();
    println!("web view stats: {stats}");
    let latency = &stats["latency"];
    assert!(latency["samples"].as_u64().unwrap_or(0) > 0, "no tile reached a page: {stats}");
    println!(
        "merged tile to page: p50 {:.1} ms, p99 {:.1} ms over {} tiles",
        latency["p50_ms"].as_f64().unwrap(),
        latency["p99_ms"].as_f64().unwrap(),
        latency["samples"]
    );
    // three garbage texts counted once each; the invalid UTF-8 frame closes that socket
    assert_eq!(stats["garbage_messages"].as_u64(), Some(3), "{stats}");

    // the mission ends on its own, hostile clients and all
    let status = loop {
        if let Some(s) = explore.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(240), "explore did not finish");
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = printed.join().unwrap().join("\n");
    assert!(status.success(), "explore failed ({status}):\n{out}");
    assert!(out.contains("outcome          Complete"), "{out}");
    drop((raw, ws_garbage, never_reads));
    if let Some(keep) = std::env::var_os("P2X_WEB_SHOTS") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        for f in [&first, &second] {
            std::fs::copy(f, keep.join(f.file_name().unwrap())).unwrap();
        }
    }
}

/// Pixels of a screenshot's map area in the plan's colours: the tour's
/// magenta, and the predicted floor's free cells over the unknown grey.
fn plan_pixels(path: &Path) -> (usize, usize) {
    let (mut tour, mut predicted) = (0, 0);
    for_map_pixels(path, |r, g, b| {
        if r > 200 && g < 60 && b > 200 {
            tour += 1;
        } else if (r - 110).abs() < 12 && (g - 135).abs() < 12 && (b - 176).abs() < 12 {
            predicted += 1;
        }
    });
    (tour, predicted)
}

#[test]
fn the_live_page_draws_the_predicted_floor_and_the_tour_as_toggled() {
    let dir = p2x_tests::temp_dir("web-plan");
    let args =
        ["--building", "small-office", "--robots", "2", "--strategy", "p2-tour", "--step-hz", "6", "--linger", "1"];
    let (mut explore, _, url, printed) = explore_with_web_view(&dir, &args);
    // the robots under way, with a prediction and a tour
    std::thread::sleep(Duration::from_secs(6));
    let profile = dir.join("chromium-profile");
    let (on, off) = (dir.join("web-plan.png"), dir.join("web-plan-off.png"));
    p2x_tests::screenshot(&format!("{url}?showRooms=0"), &on, &profile, (1400, 900), 1500);
    p2x_tests::screenshot(&format!("{url}?showRooms=0&showFloor=0&showPlan=0"), &off, &profile, (1400, 900), 1500);
    let (a, b) = (plan_pixels(&on), plan_pixels(&off));
    println!("tour and predicted-floor pixels: shown {a:?}, hidden {b:?}");
    assert!(a.0 > 100, "no tour drawn: {a:?}");
    assert!(a.1 > 1_000, "no predicted floor drawn: {a:?}");
    assert!(b.0 == 0 && b.1 < a.1 / 20, "hidden layers drawn: {b:?} (shown {a:?})");
    let status = p2x_tests::wait(&mut explore, Duration::from_secs(300));
    let out = printed.join().unwrap().join("\n");
    assert!(status.success() && out.contains("outcome          Complete"), "explore failed ({status}):\n{out}");
    if let Some(keep) = std::env::var_os("P2X_WEB_SHOTS") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        std::fs::copy(&on, keep.join("web-plan.png")).unwrap();
    }
}
