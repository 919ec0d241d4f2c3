//! `p2x fleet-bench --report DIR`: makespan and gain against the number of
//! robots, per strategy (means over the scenes) and per scene.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use p2x_core::explore::registry::StrategyKind;

use super::charts::{self, Series};
use super::{escape, STYLE};
use crate::fleet_cmd::FleetRun;

/// What a fleet report shows.
pub struct FleetReport<'a> {
    /// The command that made it.
    pub command: String,
    /// Every finished run.
    pub runs: &'a [FleetRun],
    /// The strategies asked for, in order.
    pub kinds: &'a [StrategyKind],
    /// Their labels.
    pub names: &'a [String],
    /// The fleet sizes, the first the baseline.
    pub sizes: &'a [usize],
}

impl FleetReport<'_> {
    fn scenes(&self) -> Vec<String> {
        super::first_seen(self.runs.iter().map(|r| r.scene.as_str()))
    }

    fn makespan(&self, scene: &str, kind: StrategyKind, robots: usize) -> Option<&FleetRun> {
        self.runs.iter().find(|r| r.scene == scene && r.strategy == kind && r.robots == robots)
    }

    /// Mean makespan and mean per-scene gain over the first size, over the
    /// scenes where both runs finished; with how many scenes that is.
    fn means(&self, kind: StrategyKind, robots: usize) -> (f64, f64, usize) {
        let mut spans = Vec::new();
        let mut gains = Vec::new();
        for scene in self.scenes() {
            let Some(r) = self.makespan(&scene, kind, robots) else { continue };
            spans.push(r.makespan_m);
            if let Some(base) = self.sizes.first().and_then(|&n| self.makespan(&scene, kind, n)) {
                if r.makespan_m > 0.0 {
                    gains.push(base.makespan_m / r.makespan_m);
                }
            }
        }
        let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        (mean(&spans), mean(&gains), spans.len())
    }
}

/// Write `dir/index.html`; returns its path.
pub fn write(dir: &Path, report: &FleetReport) -> Result<PathBuf> {
    if report.runs.is_empty() {
        bail!("no fleet run finished: nothing to report");
    }
    let scenes = report.scenes();
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>p2x fleet-bench report</title>\
         <style>{STYLE}</style></head><body>\n<h1>p2x fleet-bench</h1>\n<p><code>{}</code></p>\n\
         <p>{} runs on {} scenes. Makespan: the longest robot path; gain: one robot's makespan over the fleet's, per scene, then the mean.</p>\n",
        escape(&report.command),
        report.runs.len(),
        scenes.len()
    );
    html.push_str("<table id=\"fleet\"><tr><th>strategy</th>");
    for n in report.sizes {
        let _ = write!(html, "<th>×{n} makespan m</th>");
    }
    for n in report.sizes.iter().skip(1) {
        let _ = write!(html, "<th>gain ×{n}</th>");
    }
    html.push_str("</tr>\n");
    for (&kind, name) in report.kinds.iter().zip(report.names) {
        let _ = write!(html, "<tr><td>{}</td>", escape(name));
        for &n in report.sizes {
            let (span, _, count) = report.means(kind, n);
            let missing = count < scenes.len();
            let _ = write!(
                html,
                "<td{} data-robots=\"{n}\" data-makespan-m=\"{span:.1}\">{span:.1}{}</td>",
                if missing { " class=\"missing\"" } else { "" },
                if missing { format!(" ({} of {} scenes)", count, scenes.len()) } else { String::new() }
            );
        }
        for &n in report.sizes.iter().skip(1) {
            let _ = write!(
                html,
                "<td data-robots=\"{n}\" data-gain=\"{:.2}\">{:.2}</td>",
                report.means(kind, n).1,
                report.means(kind, n).1
            );
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n<div class=\"grid\">\n");
    let per_kind = |value: &dyn Fn(StrategyKind, usize) -> f64| -> Vec<Series> {
        report
            .kinds
            .iter()
            .zip(report.names)
            .map(|(&k, name)| Series {
                name: name.clone(),
                points: report.sizes.iter().map(|&n| (n as f64, value(k, n))).filter(|p| p.1.is_finite()).collect(),
            })
            .collect()
    };
    let spans = per_kind(&|k, n| report.means(k, n).0);
    html.push_str(&charts::lines("mean makespan", "robots", "makespan (m)", &spans, (460, 320))?);
    let mut gains = per_kind(&|k, n| report.means(k, n).1);
    let base = report.sizes.first().copied().unwrap_or(1) as f64;
    gains.push(Series {
        name: "ideal".into(),
        points: report.sizes.iter().map(|&n| (n as f64, n as f64 / base)).collect(),
    });
    html.push_str(&charts::lines("mean gain over one robot", "robots", "gain (×)", &gains, (460, 320))?);
    html.push_str("</div>\n<h2>Per scene</h2>\n<div class=\"grid\">\n");
    for scene in &scenes {
        let series: Vec<Series> = report
            .kinds
            .iter()
            .zip(report.names)
            .map(|(&k, name)| Series {
                name: name.clone(),
                points: report
                    .sizes
                    .iter()
                    .filter_map(|&n| report.makespan(scene, k, n).map(|r| (n as f64, r.makespan_m)))
                    .collect(),
            })
            .collect();
        html.push_str(&charts::lines(scene, "robots", "makespan (m)", &series, (340, 240))?);
    }
    html.push_str("</div>\n");
    let incomplete: Vec<&FleetRun> = report.runs.iter().filter(|r| !r.complete).collect();
    if !incomplete.is_empty() {
        html.push_str("<h2>Runs that hit the step cap</h2>\n<ul>\n");
        for r in incomplete {
            let _ = writeln!(
                html,
                "<li class=\"missing\">{} ×{}: {:.1} m, coverage {:.1} %</li>",
                escape(&r.scene),
                r.robots,
                r.makespan_m,
                100.0 * r.coverage
            );
        }
        html.push_str("</ul>\n");
    }
    html.push_str("</body></html>\n");
    let path = dir.join("index.html");
    std::fs::write(&path, html).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(scene: &str, robots: usize, makespan_m: f64) -> FleetRun {
        FleetRun {
            scene: scene.into(),
            strategy: StrategyKind::Tsp,
            robots,
            makespan_m,
            total_m: makespan_m * robots as f64,
            coverage: 1.0,
            complete: true,
            replans: None,
            coverage_at_m: None,
            bound_m: makespan_m / 4.0,
            bound_at_m: crate::fleet_cmd::CoverageAt { p50: None, p90: None, p99: None },
        }
    }

    #[test]
    fn a_fleet_report_has_the_mean_gains_and_marks_missing_runs() {
        let dir = std::env::temp_dir().join(format!("p2x-fleet-report-{}", std::process::id()));
        super::super::prepare_dir(&dir).unwrap();
        let runs = vec![run("a", 1, 100.0), run("a", 2, 50.0), run("b", 1, 60.0), run("b", 2, 40.0), run("c", 1, 10.0)];
        let report = FleetReport {
            command: "p2x fleet-bench".into(),
            runs: &runs,
            kinds: &[StrategyKind::Tsp],
            names: &["tsp".into()],
            sizes: &[1, 2],
        };
        let html = std::fs::read_to_string(write(&dir, &report).unwrap()).unwrap();
        assert!(html.contains("data-robots=\"2\" data-gain=\"1.75\""), "(2 + 1.5) / 2: {html}");
        assert!(html.contains("45.0 (2 of 3 scenes)"), "{html}");
        assert_eq!(html.matches("<svg").count(), 2 + 3);
        std::fs::remove_dir_all(&dir).ok();
    }
}
