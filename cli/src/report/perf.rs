//! `p2x bench-cycle --report DIR` (stage times) and `p2x loadtest --report
//! DIR` (latency distributions; the runs kept in the folder give p50 / p99
//! against the number of agents).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::charts::{self, Bar, Series};
use super::{escape, STYLE};
use crate::explore_cmd::percentile;

/// One stage of the planning cycle: its name and its time in every cycle (ms).
pub struct StageTimes<'a> {
    /// Stage name.
    pub stage: &'a str,
    /// Its time in each cycle (ms).
    pub samples_ms: &'a [f64],
}

fn page(title: &str, command: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\
         <style>{STYLE}</style></head><body>\n<h1>{t}</h1>\n<p><code>{}</code></p>\n",
        escape(command),
        t = escape(title)
    )
}

fn save(dir: &Path, mut html: String) -> Result<PathBuf> {
    html.push_str("</body></html>\n");
    let path = dir.join("index.html");
    std::fs::write(&path, html).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// The share (%) of samples at or below each value, at most 300 points.
pub fn cdf(samples: &[f64]) -> Vec<(f64, f64)> {
    let mut s: Vec<f64> = samples.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let step = n.div_ceil(300).max(1);
    let mut out: Vec<(f64, f64)> = (0..n).step_by(step).map(|i| (s[i], 100.0 * (i + 1) as f64 / n as f64)).collect();
    if let Some(&last) = s.last() {
        out.push((last, 100.0));
    }
    out
}

/// The stage times of a `bench-cycle` run: p50 and p99 per stage, and the
/// cycle with its three costliest stages cycle by cycle.
pub fn write_cycle(
    dir: &Path,
    command: &str,
    about: &str,
    stages: &[StageTimes],
    totals_ms: &[f64],
) -> Result<PathBuf> {
    if totals_ms.is_empty() {
        bail!("no planning cycle ran: nothing to report");
    }
    let mut html = page("p2x bench-cycle", command);
    let _ = writeln!(html, "<p>{}</p>", escape(about));
    html.push_str("<table id=\"stages\"><tr><th>stage</th><th>p50 ms</th><th>p99 ms</th><th>max ms</th></tr>\n");
    let all = stages.iter().map(|s| (s.stage, s.samples_ms)).chain([("cycle", totals_ms)]);
    for (stage, v) in all.clone() {
        let max = v.iter().copied().fold(0.0, f64::max);
        let (p50, p99) = (percentile(v, 0.5), percentile(v, 0.99));
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td data-stage=\"{0}\" data-p50-ms=\"{p50:.2}\">{p50:.2}</td><td>{p99:.2}</td><td>{max:.2}</td></tr>",
            escape(stage)
        );
    }
    html.push_str("</table>\n");
    let groups: Vec<String> = all.clone().map(|(s, _)| s.to_string()).collect();
    let values: Vec<Vec<Bar>> = all
        .map(|(_, v)| {
            [0.5, 0.99].iter().map(|&q| Bar { value: Some(percentile(v, q)), failed: false }).collect::<Vec<_>>()
        })
        .collect();
    let names = ["p50".to_string(), "p99".to_string()];
    let width = (80 * groups.len()).clamp(600, 1400) as u32;
    html.push_str(&charts::grouped_bars("stage times", ("stage", "ms"), &groups, &names, &values, (width, 340))?);
    let mut costly: Vec<&StageTimes> = stages.iter().collect();
    costly.sort_by(|a, b| b.samples_ms.iter().sum::<f64>().total_cmp(&a.samples_ms.iter().sum::<f64>()));
    let by_cycle = |name: &str, v: &[f64]| Series {
        name: name.to_string(),
        points: v.iter().enumerate().map(|(k, &t)| ((k + 1) as f64, t)).collect(),
    };
    let mut series = vec![by_cycle("cycle", totals_ms)];
    series.extend(costly.iter().take(3).map(|s| by_cycle(s.stage, s.samples_ms)));
    html.push('\n');
    html.push_str(&charts::lines("cycle by cycle", "cycle", "ms", &series, (760, 340))?);
    save(dir, html)
}

/// What `loadtest --report` keeps of a run in `DIR/loadtest-runs.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LoadPoint {
    /// Agents.
    pub agents: usize,
    /// Transport.
    pub transport: String,
    /// Goal latency p50 / p99 (ms).
    pub goal_latency_p50_ms: f64,
    /// Goal latency p99 (ms).
    pub goal_latency_p99_ms: f64,
    /// Planning cycle p50 (ms).
    pub cycle_p50_ms: f64,
    /// Planning cycle p99 (ms).
    pub cycle_p99_ms: f64,
    /// The daemon's peak memory (MiB).
    pub daemon_peak_rss_mib: f64,
}

/// A `loadtest` run's distributions (goal latency, planning cycle,
/// decision), and p50 / p99 against agents over every run reported into
/// `dir` (kept in `dir/loadtest-runs.json`, this one added).
pub fn write_load(dir: &Path, command: &str, point: LoadPoint, samples: &[(&str, &[f64])]) -> Result<PathBuf> {
    let runs_path = dir.join("loadtest-runs.json");
    let mut runs: Vec<LoadPoint> = match std::fs::read_to_string(&runs_path) {
        Ok(text) => serde_json::from_str(&text).with_context(|| {
            format!("{}: not a list of load-test runs (remove it to start afresh)", runs_path.display())
        })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", runs_path.display())),
    };
    runs.push(point);
    std::fs::write(&runs_path, serde_json::to_string_pretty(&runs)?)
        .with_context(|| format!("writing {}", runs_path.display()))?;
    let mut html = page("p2x loadtest", command);
    html.push_str("<h2>This run</h2>\n<div class=\"grid\">\n");
    for (name, v) in samples {
        let title =
            format!("{name}: {} samples, p50 {:.1} ms, p99 {:.1} ms", v.len(), percentile(v, 0.5), percentile(v, 0.99));
        html.push_str(&charts::lines(
            &title,
            "ms",
            "share at or below (%)",
            &[Series { name: name.to_string(), points: cdf(v) }],
            (460, 320),
        )?);
    }
    html.push_str("</div>\n<h2>Against the number of agents</h2>\n");
    let _ =
        writeln!(html, "<p>Every run reported into this folder ({}).</p>", escape(&runs_path.display().to_string()));
    html.push_str("<table id=\"runs\"><tr><th>agents</th><th>transport</th><th>goal latency p50 / p99 ms</th><th>cycle p50 / p99 ms</th><th>daemon peak RSS MiB</th></tr>\n");
    let mut sorted = runs.clone();
    sorted.sort_by_key(|r| r.agents);
    for r in &sorted {
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{:.1} / {:.1}</td><td>{:.1} / {:.1}</td><td>{:.0}</td></tr>",
            r.agents,
            escape(&r.transport),
            r.goal_latency_p50_ms,
            r.goal_latency_p99_ms,
            r.cycle_p50_ms,
            r.cycle_p99_ms,
            r.daemon_peak_rss_mib
        );
    }
    html.push_str("</table>\n<div class=\"grid\">\n");
    let line = |name: &str, pick: fn(&LoadPoint) -> f64| Series {
        name: name.to_string(),
        points: sorted.iter().map(|r| (r.agents as f64, pick(r))).collect(),
    };
    let latency = [line("goal p50", |r| r.goal_latency_p50_ms), line("goal p99", |r| r.goal_latency_p99_ms)];
    html.push_str(&charts::lines("goal latency", "agents", "ms", &latency, (460, 320))?);
    let cycle = [line("cycle p50", |r| r.cycle_p50_ms), line("cycle p99", |r| r.cycle_p99_ms)];
    html.push_str(&charts::lines("planning cycle", "agents", "ms", &cycle, (460, 320))?);
    html.push_str("</div>\n");
    save(dir, html)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cdf_ends_at_all_samples_and_rises() {
        let c = cdf(&[3.0, 1.0, 2.0, f64::NAN]);
        assert_eq!(c.first(), Some(&(1.0, 100.0 / 3.0)));
        assert_eq!(c.last(), Some(&(3.0, 100.0)));
        assert!(c.windows(2).all(|w| w[1].0 >= w[0].0 && w[1].1 >= w[0].1));
        assert!(cdf(&(0..10_000).map(f64::from).collect::<Vec<_>>()).len() <= 302);
        assert!(cdf(&[]).is_empty());
    }

    #[test]
    fn load_reports_accumulate_runs_and_refuse_a_foreign_file() {
        let dir = std::env::temp_dir().join(format!("p2x-load-report-{}", std::process::id()));
        super::super::prepare_dir(&dir).unwrap();
        let point = |agents| LoadPoint {
            agents,
            transport: "zenoh".into(),
            goal_latency_p50_ms: agents as f64,
            goal_latency_p99_ms: 2.0 * agents as f64,
            cycle_p50_ms: 1.0,
            cycle_p99_ms: 2.0,
            daemon_peak_rss_mib: 50.0,
        };
        let v = [1.0, 2.0, 3.0];
        write_load(&dir, "p2x loadtest", point(20), &[("goal latency", &v)]).unwrap();
        let html =
            std::fs::read_to_string(write_load(&dir, "p2x loadtest", point(10), &[("goal latency", &v)]).unwrap())
                .unwrap();
        let rows = html.find("<td>10</td>").zip(html.find("<td>20</td>"));
        assert!(rows.is_some_and(|(a, b)| a < b), "both runs, by agents: {html}");
        std::fs::write(dir.join("loadtest-runs.json"), "{}").unwrap();
        let e = write_load(&dir, "x", point(5), &[]).unwrap_err();
        assert!(format!("{e:#}").contains("not a list of load-test runs"), "{e:#}");
        let e = write_cycle(&dir, "x", "", &[], &[]).unwrap_err();
        assert!(e.to_string().contains("no planning cycle"));
        let html = std::fs::read_to_string(
            write_cycle(&dir, "x", "a floor", &[StageTimes { stage: "merge", samples_ms: &[1.0, 3.0] }], &[2.0, 4.0])
                .unwrap(),
        )
        .unwrap();
        assert!(
            html.contains("data-stage=\"merge\" data-p50-ms=\"3.00\"")
                || html.contains("data-stage=\"merge\" data-p50-ms=\"1.00\"")
        );
        assert_eq!(html.matches("<svg").count(), 2);
        std::fs::remove_dir_all(&dir).ok();
    }
}
