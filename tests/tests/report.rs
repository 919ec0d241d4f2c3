//! `p2x bench --report`: the HTML report of a real benchmark (three dev
//! scenes, `tsp` and `p2-tour` with the built-in FPUNet) opened in headless
//! Chromium. The screenshot must not be blank, every SVG figure must parse
//! as XML, the numbers of its tables must equal the bench JSON's, and bad
//! input (an empty manifest, a folder that cannot be written) must give a
//! clear error before anything runs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

fn manifest() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/ci-3.tsv")
}

/// The value of `name="…"` in an HTML tag's text.
fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let start = tag.find(&format!("{name}=\""))? + name.len() + 2;
    tag[start..].split('"').next()
}

/// Run `cmd`; panics with its stderr when it fails.
fn succeeds(cmd: &mut std::process::Command) {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_bench_report_opens_in_chromium_with_the_json_numbers() {
    let dir = p2x_tests::temp_dir("report");
    let (report, json) = (dir.join("out"), dir.join("bench.json"));
    succeeds(
        p2x_tests::p2x()
            .args(["bench", "--strategy", "tsp,p2-tour", "--threads", "2", "--manifest"])
            .arg(manifest())
            .arg("--report")
            .arg(&report)
            .arg("--json")
            .arg(&json),
    );
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let runs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = runs["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 6);
    for r in runs {
        let curve = r["explored_curve"].as_array().unwrap();
        assert!(curve.len() >= 2, "the JSON carries the explored-area curve: {r}");
        let end = curve.last().unwrap();
        assert!((end[0].as_f64().unwrap() - r["path_length_m"].as_f64().unwrap()).abs() < 1e-6);
    }
    // nothing is fetched: no script, no link, no external source
    for fetches in ["<script", "<link", "src=\"http", "href=\"http", "url(", "@import"] {
        assert!(!html.contains(fetches), "the page holds {fetches}");
    }
    // every figure is well-formed SVG
    let svgs = parsed_svgs(&html);
    assert!(svgs >= 3 + 1 + 3, "a curve per class, the bars, a curve per scene: {svgs}");
    // Table II: each cell's mean path is the JSON's mean of that class
    let mut cells = 0;
    for tag in html.split("<td").skip(1).map(|t| t.split('>').next().unwrap()) {
        let (Some(strategy), Some(class), Some(mean)) =
            (attr(tag, "data-strategy"), attr(tag, "data-class"), attr(tag, "data-mean-path-m"))
        else {
            continue;
        };
        let paths: Vec<f64> = runs
            .iter()
            .filter(|r| r["strategy"] == strategy)
            .filter(|r| class == "all" || r["size_class"] == class)
            .map(|r| r["path_length_m"].as_f64().unwrap())
            .collect();
        let expected = paths.iter().sum::<f64>() / paths.len() as f64;
        assert_eq!(mean, format!("{expected:.1}"), "{strategy} {class}");
        cells += 1;
    }
    assert_eq!(cells, 2 * 4, "two strategies, three classes and all scenes");
    // the scene table: every run's path
    let per_scene: Vec<String> =
        html.split("data-path-m=\"").skip(1).map(|s| s.split('"').next().unwrap().to_string()).collect();
    let mut expected: Vec<String> =
        runs.iter().map(|r| format!("{:.1}", r["path_length_m"].as_f64().unwrap())).collect();
    let mut got = per_scene.clone();
    expected.sort();
    got.sort();
    assert_eq!(got, expected);
    // a real browser draws it: not blank
    let shot = dir.join("report.png");
    p2x_tests::screenshot(
        &format!("file://{}", report.join("index.html").display()),
        &shot,
        &dir.join("profile"),
        (1400, 2400),
        1000,
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let pixels = buf.len() / channels;
    let coloured = buf
        .chunks(channels)
        .filter(|p| {
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            (r - g).abs() > 60 || (g - b).abs() > 60 || (r - b).abs() > 60
        })
        .count();
    let dark = buf.chunks(channels).filter(|p| (p[0] as u32 + p[1] as u32 + p[2] as u32) < 200).count();
    assert!(coloured * 100 > pixels, "the curves, bars and paths are drawn: {coloured} of {pixels} pixels coloured");
    assert!(dark * 200 > pixels, "the text and axes are drawn: {dark} of {pixels} dark");
}

#[test]
fn bad_report_input_is_a_clear_error_before_anything_runs() {
    let dir = p2x_tests::temp_dir("report-bad");
    let empty = dir.join("empty.tsv");
    std::fs::write(&empty, "file\trow\tcol\n").unwrap();
    let out = p2x_tests::p2x()
        .args(["bench", "--strategy", "tsp", "--manifest"])
        .arg(&empty)
        .args(["--report"])
        .arg(dir.join("r"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("lists no scenes"), "{err}");
    let started = std::time::Instant::now();
    let out = p2x_tests::p2x()
        .args(["bench", "--strategy", "tsp", "--manifest"])
        .arg(manifest())
        .args(["--report", "/proc/p2x-report"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--report /proc/p2x-report"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(started.elapsed().as_secs() < 20, "refused before the scenes ran");
}

#[test]
fn the_fleet_report_shows_the_json_gains() {
    let dir = p2x_tests::temp_dir("fleet-report");
    let (report, json) = (dir.join("out"), dir.join("fleet.json"));
    succeeds(
        p2x_tests::p2x()
            .args(["fleet-bench", "--largest", "2", "--robots", "1,2", "--strategy", "tsp,nearest"])
            .args(["--engine", "coordinator", "--threads", "2", "--manifest"])
            .arg(manifest())
            .arg("--report")
            .arg(&report)
            .arg("--json")
            .arg(&json),
    );
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let runs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 2 * 2 * 2, "two scenes, two strategies, two fleet sizes");
    assert_eq!(parsed_svgs(&html), 2 + 2, "makespan and gain, one chart a scene");
    // the mean per-scene gain of each strategy, as the table gives it
    let gains: Vec<String> =
        html.split("data-gain=\"").skip(1).map(|s| s.split('"').next().unwrap().to_string()).collect();
    let expected: Vec<String> = ["tsp", "nearest"]
        .iter()
        .map(|strategy| {
            let span = |scene: &str, n: u64| {
                runs.iter().find(|r| r["strategy"] == *strategy && r["scene"] == scene && r["robots"] == n).unwrap()
                    ["makespan_m"]
                    .as_f64()
                    .unwrap()
            };
            let scenes: std::collections::BTreeSet<&str> = runs.iter().map(|r| r["scene"].as_str().unwrap()).collect();
            let g = scenes.iter().map(|s| span(s, 1) / span(s, 2)).sum::<f64>() / scenes.len() as f64;
            format!("{g:.2}")
        })
        .collect();
    assert_eq!(gains, expected);
    // how fast each fleet covered its floor: 50, 90 and 99 % in order, within the makespan
    for r in runs {
        let at = &r["coverage_at_m"];
        let m: Vec<f64> = ["p50", "p90", "p99"].iter().map(|k| at[k].as_f64().unwrap()).collect();
        assert!(m[0] > 0.0 && m.windows(2).all(|w| w[0] <= w[1]), "{r}");
        assert!(m[2] <= r["makespan_m"].as_f64().unwrap() + 1e-9, "{r}");
    }
}

/// Every `<svg>` of `html` parses as XML; how many there are.
fn parsed_svgs(html: &str) -> usize {
    let svgs: Vec<&str> = html.split("<svg").skip(1).map(|s| s.split("</svg>").next().unwrap()).collect();
    for body in &svgs {
        let doc = format!("<svg{body}</svg>");
        roxmltree::Document::parse(&doc).unwrap_or_else(|e| panic!("an SVG does not parse: {e}"));
    }
    svgs.len()
}

#[test]
fn the_cycle_and_load_reports_draw_their_runs() {
    let dir = p2x_tests::temp_dir("perf-report");
    let (cycle, json) = (dir.join("cycle"), dir.join("cycle.json"));
    succeeds(
        p2x_tests::p2x()
            .args(["bench-cycle", "--robots", "2", "--cycles", "6", "--report"])
            .arg(&cycle)
            .arg("--json")
            .arg(&json),
    );
    let html = std::fs::read_to_string(cycle.join("index.html")).unwrap();
    assert_eq!(parsed_svgs(&html), 2, "the stage bars and the cycle by cycle");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let p50 = report["cycle"]["p50_ms"].as_f64().unwrap();
    assert!(html.contains(&format!("data-stage=\"cycle\" data-p50-ms=\"{p50:.2}\"")), "{p50}: {html}");
    // two load tests into one folder: both in its table, by agents
    let load = dir.join("load");
    for agents in ["4", "2"] {
        succeeds(p2x_tests::p2x().args(["loadtest", "--agents", agents, "--duration", "3", "--report"]).arg(&load));
    }
    let html = std::fs::read_to_string(load.join("index.html")).unwrap();
    assert_eq!(parsed_svgs(&html), 3 + 2, "three distributions, two curves against agents");
    let runs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(load.join("loadtest-runs.json")).unwrap()).unwrap();
    assert_eq!(runs.as_array().map(Vec::len), Some(2));
    let (two, four) = (html.find("<tr><td>2</td>").unwrap(), html.find("<tr><td>4</td>").unwrap());
    assert!(two < four, "sorted by agents");
}
