//! `--report DIR`: a self-contained HTML page of a benchmark, `DIR/index.html`,
//! with its figures as inline SVG (plotters) and the floors as inline PNG;
//! no script, nothing fetched when it opens.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use p2x_core::explore::registry::StrategyKind;
use p2x_sim::bench::{report_label, summary, RunRecord, SizeClass};
use p2x_sim::mission::Outcome;

pub mod charts;
pub mod fleet;
pub mod perf;

use charts::{Bar, Series};

/// Floor pictures (PNG bytes) by scene name and strategy label.
pub type Thumbnails = BTreeMap<(String, String), Vec<u8>>;

/// Make `dir` and check that a file can be written in it, before hours of
/// benchmark are spent on a report that cannot be saved.
pub fn prepare_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--report {}: cannot create the folder", dir.display()))?;
    let probe = dir.join(".p2x-report-probe");
    std::fs::write(&probe, b"").with_context(|| format!("--report {}: cannot write in the folder", dir.display()))?;
    std::fs::remove_file(&probe).ok();
    Ok(())
}

/// What a benchmark report shows.
pub struct BenchReport<'a> {
    /// The command that made it.
    pub command: String,
    /// Every run.
    pub records: &'a [RunRecord],
    /// The strategies asked for, in order.
    pub kinds: &'a [StrategyKind],
    /// Floor pictures of the runs.
    pub thumbnails: &'a Thumbnails,
}

/// Escape text for HTML.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A value's name as the bench JSON writes it (`p2_tour`, `small`).
fn json_name(value: impl serde::Serialize) -> String {
    serde_json::to_value(value).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}

/// Names in the order they first appear, each once.
pub(crate) fn first_seen<'a>(names: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for name in names {
        if !out.iter().any(|n| n == name) {
            out.push(name.to_string());
        }
    }
    out
}

pub(crate) const STYLE: &str = "body{font-family:sans-serif;margin:24px;color:#222;max-width:1400px}\
table{border-collapse:collapse;margin:8px 0 20px}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}\
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}.missing{background:#fde2e2}\
.grid{display:flex;flex-wrap:wrap;gap:10px}figure{margin:0;border:1px solid #ddd;padding:4px}\
figcaption{font-size:12px;text-align:center}img{image-rendering:pixelated}code{background:#f4f4f4;padding:1px 4px}";

/// Write `dir/index.html`; returns its path.
pub fn write_bench(dir: &Path, report: &BenchReport) -> Result<PathBuf> {
    if report.records.is_empty() {
        bail!("no run finished: nothing to report");
    }
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>p2x bench report</title>\
         <style>{STYLE}</style></head><body>\n<h1>p2x bench</h1>\n<p><code>{}</code></p>\n",
        escape(&report.command)
    );
    let scenes = first_seen(report.records.iter().map(|r| r.scene.as_str()));
    let _ = writeln!(html, "<p>{} runs on {} scenes.</p>", report.records.len(), scenes.len());
    table(&mut html, report, &scenes);
    let names: Vec<String> = report.kinds.iter().map(|&k| report_label(k, report.records)).collect();
    html.push_str("<h2>Explored area against path length</h2>\n<p>Mean over the scenes of each size class of the share of the reachable free area explored; a finished run keeps its final share.</p>\n<div class=\"grid\">\n");
    for class in [SizeClass::Small, SizeClass::Medium, SizeClass::Large] {
        let runs: Vec<&RunRecord> = report.records.iter().filter(|r| r.size_class == class).collect();
        if runs.is_empty() {
            continue;
        }
        let series = per_strategy(report.kinds, &names, |k| {
            mean_share_curve(&runs.iter().copied().filter(|r| r.strategy == k).collect::<Vec<_>>())
        });
        let scenes_in = runs.iter().map(|r| &r.scene).collect::<std::collections::BTreeSet<_>>().len();
        let title = format!("{} ({scenes_in} scenes)", class.label());
        html.push_str(&charts::lines(&title, "path length (m)", "explored (%)", &series, (460, 320))?);
    }
    html.push_str("</div>\n<h2>Per scene</h2>\n");
    let bars: Vec<Vec<Bar>> = scenes
        .iter()
        .map(|scene| {
            report
                .kinds
                .iter()
                .map(|&k| match find(report.records, scene, k) {
                    Some(r) => Bar { value: Some(r.path_length_m), failed: r.outcome != Outcome::Complete },
                    None => Bar { value: None, failed: true },
                })
                .collect()
        })
        .collect();
    let width = (120 + 26 * scenes.len() * names.len().max(1)).clamp(600, 2400) as u32;
    let numbers: Vec<String> = (1..=scenes.len()).map(|n| n.to_string()).collect();
    let axes = ("scene (numbered as in the table above)", "path (m)");
    html.push_str(&charts::grouped_bars("path length per scene", axes, &numbers, &names, &bars, (width, 340))?);
    html.push_str("\n<div class=\"grid\">\n");
    for scene in &scenes {
        let series = per_strategy(report.kinds, &names, |k| {
            find(report.records, scene, k)
                .map(|r| r.explored_curve.iter().map(|p| (p[0], p[1])).collect())
                .unwrap_or_default()
        });
        html.push_str(&charts::lines(scene, "path length (m)", "explored (m²)", &series, (340, 240))?);
    }
    html.push_str("</div>\n<h2>Floors and paths</h2>\n<p>Explored free white, unexplored free grey, walls black (grey where unseen), the path red from green to blue.</p>\n");
    floors(&mut html, report, &scenes, &names);
    html.push_str("</body></html>\n");
    let path = dir.join("index.html");
    std::fs::write(&path, html).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// One series a strategy, named by `names`, its points from `points`.
fn per_strategy(
    kinds: &[StrategyKind],
    names: &[String],
    points: impl Fn(StrategyKind) -> Vec<(f64, f64)>,
) -> Vec<Series> {
    kinds.iter().zip(names).map(|(&k, name)| Series { name: name.clone(), points: points(k) }).collect()
}

fn find<'a>(records: &'a [RunRecord], scene: &str, kind: StrategyKind) -> Option<&'a RunRecord> {
    records.iter().find(|r| r.scene == scene && r.strategy == kind)
}

/// Table II: mean path · × `tsp` · × oracle per size class. Each cell
/// carries its numbers as `data-` attributes (for scripts and the tests;
/// `data-strategy` and `data-class` as the bench JSON names them, `all` for
/// every scene).
fn table(html: &mut String, report: &BenchReport, scenes: &[String]) {
    let classes = summary(report.records, report.kinds);
    html.push_str("<h2>Table II</h2>\n<p>Mean path (m) · ratio to <code>tsp</code> · ratio to the oracle, per size class of reachable free area; coverage is the lowest of the class.</p>\n<table id=\"table-ii\"><tr><th>strategy</th>");
    for c in &classes {
        let _ = write!(html, "<th>{} ({})</th>", c.label, c.scenes);
    }
    html.push_str("</tr>\n");
    for (k, &kind) in report.kinds.iter().enumerate() {
        let _ = write!(html, "<tr><td>{}</td>", escape(&report_label(kind, report.records)));
        for c in &classes {
            let Some(row) = c.rows.get(k) else { continue };
            let ratio = |v: Option<f64>| v.map_or_else(|| "–".to_string(), |v| format!("{v:.3}"));
            let missing = row.runs < c.scenes || row.failures > 0;
            let _ = write!(
                html,
                "<td{} data-strategy=\"{}\" data-class=\"{}\" data-runs=\"{}\" data-failures=\"{}\" data-mean-path-m=\"{:.1}\" data-coverage-min=\"{:.4}\">",
                if missing { " class=\"missing\"" } else { "" },
                json_name(kind),
                c.class.map_or_else(|| "all".to_string(), json_name),
                row.runs,
                row.failures,
                row.mean_path_m,
                row.coverage_min,
            );
            if row.runs == 0 {
                html.push_str("no run</td>");
                continue;
            }
            let _ = write!(
                html,
                "{:.1} · {} · {}<br><small>coverage {:.1} %",
                row.mean_path_m,
                ratio(row.x_tsp),
                ratio(row.x_oracle),
                100.0 * row.coverage_min
            );
            if row.runs < c.scenes {
                let _ = write!(html, ", {} of {} scenes missing", c.scenes - row.runs, c.scenes);
            }
            if row.failures > 0 {
                let _ = write!(html, ", {} failed", row.failures);
            }
            html.push_str("</small></td>");
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n<table id=\"scenes\"><tr><th>#</th><th>scene</th><th>class</th><th>reachable m²</th>");
    for &kind in report.kinds {
        let _ = write!(html, "<th>{} path m</th>", escape(&report_label(kind, report.records)));
    }
    html.push_str("</tr>\n");
    for (n, scene) in scenes.iter().enumerate() {
        let Some(first) = report.records.iter().find(|r| &r.scene == scene) else { continue };
        let _ = write!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.0}</td>",
            n + 1,
            escape(scene),
            first.size_class.label(),
            first.reachable_free_m2
        );
        for &kind in report.kinds {
            match find(report.records, scene, kind) {
                Some(r) if r.outcome == Outcome::Complete => {
                    let _ = write!(html, "<td data-path-m=\"{:.1}\">{:.1}</td>", r.path_length_m, r.path_length_m);
                }
                Some(r) => {
                    let _ = write!(html, "<td class=\"missing\">{:.1} ({:?})</td>", r.path_length_m, r.outcome);
                }
                None => html.push_str("<td class=\"missing\">missing</td>"),
            }
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
}

/// The floors with each strategy's path, one row of small multiples a scene.
fn floors(html: &mut String, report: &BenchReport, scenes: &[String], names: &[String]) {
    use base64::Engine as _;
    for scene in scenes {
        let _ = writeln!(html, "<h3>{}</h3>\n<div class=\"grid\">", escape(scene));
        for (&kind, name) in report.kinds.iter().zip(names) {
            let caption = match find(report.records, scene, kind) {
                Some(r) if r.outcome == Outcome::Complete => format!("{name}: {:.1} m", r.path_length_m),
                Some(r) => format!("{name}: {:.1} m, {:?}", r.path_length_m, r.outcome),
                None => format!("{name}: missing"),
            };
            match report.thumbnails.get(&(scene.clone(), kind.label().to_string())) {
                Some(png) => {
                    let data = base64::engine::general_purpose::STANDARD.encode(png);
                    let _ = writeln!(
                        html,
                        "<figure><img alt=\"{}\" src=\"data:image/png;base64,{data}\"><figcaption>{}</figcaption></figure>",
                        escape(&caption),
                        escape(&caption)
                    );
                }
                None => {
                    let _ = writeln!(
                        html,
                        "<figure class=\"missing\"><figcaption>{}</figcaption></figure>",
                        escape(&caption)
                    );
                }
            }
        }
        html.push_str("</div>\n");
    }
}

/// The mean over `runs` of the explored share (%) of the reachable free
/// area against path length, on 100 evenly spaced lengths.
fn mean_share_curve(runs: &[&RunRecord]) -> Vec<(f64, f64)> {
    let longest = runs.iter().filter_map(|r| r.explored_curve.last()).map(|p| p[0]).fold(0.0, f64::max);
    if runs.is_empty() || longest <= 0.0 {
        return Vec::new();
    }
    (0..=100)
        .map(|i| {
            let x = longest * i as f64 / 100.0;
            let mean = runs.iter().map(|r| 100.0 * share_at(r, x)).sum::<f64>() / runs.len() as f64;
            (x, mean)
        })
        .collect()
}

/// A run's explored share of the reachable free area at path length `x_m`
/// (linear between samples, the final share after its end).
fn share_at(r: &RunRecord, x_m: f64) -> f64 {
    let c = &r.explored_curve;
    let area = if r.reachable_free_m2 > 0.0 { r.reachable_free_m2 } else { return 0.0 };
    let k = c.partition_point(|p| p[0] <= x_m);
    let v = match (k.checked_sub(1).and_then(|i| c.get(i)), c.get(k)) {
        (Some(a), Some(b)) if b[0] > a[0] => a[1] + (b[1] - a[1]) * (x_m - a[0]) / (b[0] - a[0]),
        (Some(a), _) => a[1],
        (None, Some(b)) => b[1],
        (None, None) => 0.0,
    };
    (v / area).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(scene: &str, kind: StrategyKind, path_m: f64, outcome: Outcome) -> RunRecord {
        RunRecord {
            scene: scene.into(),
            file: format!("{scene}.png"),
            strategy: kind,
            oracle: kind == StrategyKind::Oracle,
            ground_truth: false,
            start_cell: (1, 1),
            size_class: SizeClass::Small,
            reachable_free_m2: 100.0,
            outcome,
            path_length_m: path_m,
            coverage: 1.0,
            decisions: 3,
            plan_median_ms: 1.0,
            plan_max_ms: 2.0,
            wall_s: 0.1,
            blacklisted: 0,
            explored_curve: vec![[0.0, 10.0], [path_m / 2.0, 60.0], [path_m, 100.0]],
            replans: Default::default(),
        }
    }

    #[test]
    fn a_report_marks_what_is_missing_or_failed_and_never_panics() {
        let dir = std::env::temp_dir().join(format!("p2x-report-{}", std::process::id()));
        prepare_dir(&dir).unwrap();
        let kinds = [StrategyKind::Tsp, StrategyKind::Nearest];
        let records = vec![
            record("a", StrategyKind::Tsp, 20.0, Outcome::Complete),
            record("a", StrategyKind::Nearest, 30.0, Outcome::StepCap),
            record("b", StrategyKind::Tsp, 10.0, Outcome::Complete),
        ];
        let thumbnails = Thumbnails::new();
        let report =
            BenchReport { command: "p2x bench <x>".into(), records: &records, kinds: &kinds, thumbnails: &thumbnails };
        let html = std::fs::read_to_string(write_bench(&dir, &report).unwrap()).unwrap();
        assert!(html.contains("p2x bench &lt;x&gt;"), "the command, escaped");
        assert!(html.contains("1 of 2 scenes missing, 1 failed"), "{html}");
        assert!(html.contains(
            "data-strategy=\"tsp\" data-class=\"small\" data-runs=\"2\" data-failures=\"0\" data-mean-path-m=\"15.0\""
        ));
        assert!(html.contains("nearest: missing") && html.contains("StepCap"));
        assert_eq!(html.matches("<svg").count(), 1 + 1 + 2, "a class curve, the bars, one curve a scene");
        let empty = BenchReport { records: &[], ..report };
        assert!(write_bench(&dir, &empty).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_folder_that_cannot_be_written_is_a_clear_error() {
        let e = prepare_dir(Path::new("/proc/p2x-report")).unwrap_err();
        assert!(format!("{e:#}").contains("--report /proc/p2x-report"), "{e:#}");
    }

    #[test]
    fn the_share_is_interpolated_and_held_after_the_end() {
        let r = record("a", StrategyKind::Tsp, 20.0, Outcome::Complete);
        assert!((share_at(&r, 5.0) - 0.35).abs() < 1e-9);
        assert_eq!(share_at(&r, 50.0), 1.0);
        assert_eq!(share_at(&r, 0.0), 0.1);
        let curve = mean_share_curve(&[&r]);
        assert_eq!((curve.len(), curve[100]), (101, (20.0, 100.0)));
    }
}
