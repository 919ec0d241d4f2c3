//! The benchmark behind `p2x bench`: a manifest of worlds and start cells,
//! every strategy run on every scene, per-size-class statistics.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use p2x_core::explore::registry::{PredictorSource, RegistryError, StrategyKind, StrategyOptions};
use p2x_core::nav::free_components;
use p2x_core::rng::{hash_str, mix_seed, SplitMix64};
use p2x_core::{Cell, CellPos};
use serde::Serialize;
use thiserror::Error;

use crate::clutter::{add_clutter, ClutterParams};
use crate::load::{load_world, LoadError};
use crate::mission::{run_mission, MissionConfig, MissionResult, Outcome};
use crate::oracle::{run_oracle, OracleConfig};
use crate::world::{World, WorldFormat};

/// Errors preparing a benchmark.
#[derive(Debug, Error)]
pub enum BenchError {
    /// The manifest cannot be read or has a bad line.
    #[error("{}:{line}: {reason}", path.display())]
    Manifest {
        /// Manifest file.
        path: PathBuf,
        /// 1-based line number (0 for the whole file).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A world file failed to load.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// A start cell is unusable.
    #[error("{}: start (row {row}, col {col}): {reason}", file.display())]
    Start {
        /// World file.
        file: PathBuf,
        /// Row in the file's pixels.
        row: f64,
        /// Column in the file's pixels.
        col: f64,
        /// What is wrong.
        reason: String,
    },
    /// A strategy cannot be named or built.
    #[error(transparent)]
    Strategy(#[from] RegistryError),
}

/// One manifest line.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestRow {
    /// World file (resolved against the manifest's folder).
    pub file: PathBuf,
    /// Start (row, col) in the file's own pixels; `None` for a seeded random start.
    pub start: Option<(f64, f64)>,
    /// Format override from an optional fourth column.
    pub format: Option<WorldFormat>,
    /// Line number in the manifest.
    pub line: usize,
}

/// Parse a manifest: a TSV with header `file<TAB>row<TAB>col` (an optional
/// fourth column `format`); `-1 -1` asks for a seeded random start.
pub fn parse_manifest(path: &Path) -> Result<Vec<ManifestRow>, BenchError> {
    let err = |line: usize, reason: String| BenchError::Manifest { path: path.to_path_buf(), line, reason };
    let text = std::fs::read_to_string(path).map_err(|e| err(0, e.to_string()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let (_, header) = lines.next().ok_or_else(|| err(0, "empty manifest".into()))?;
    let cols: Vec<&str> = header.split('\t').map(str::trim).collect();
    if cols.len() < 3 || cols[0] != "file" || cols[1] != "row" || cols[2] != "col" {
        return Err(err(1, format!("header must be `file<TAB>row<TAB>col`, got `{header}`")));
    }
    let mut rows = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split('\t').map(str::trim).collect();
        if f.len() < 3 {
            return Err(err(n + 1, format!("expected 3 tab-separated fields, got {}", f.len())));
        }
        let num = |s: &str| {
            s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| err(n + 1, format!("bad number `{s}`")))
        };
        let (row, col) = (num(f[1])?, num(f[2])?);
        let start = if row == -1.0 && col == -1.0 {
            None
        } else if row < 0.0 || col < 0.0 {
            return Err(err(n + 1, format!("start ({row}, {col}) is negative (use -1 -1 for a random start)")));
        } else {
            Some((row, col))
        };
        let format = match f.get(3).filter(|s| !s.is_empty()) {
            Some(s) => Some(WorldFormat::parse(s).ok_or_else(|| err(n + 1, format!("unknown format `{s}`")))?),
            None => None,
        };
        rows.push(ManifestRow { file: base.join(f[0]), start, format, line: n + 1 });
    }
    Ok(rows)
}

/// Scene size classes of the paper's Table II, by reachable free area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SizeClass {
    /// < 200 m².
    Small,
    /// 200–600 m².
    Medium,
    /// > 600 m².
    Large,
}

impl SizeClass {
    /// Class of a free area (m²).
    pub fn of(area_m2: f64) -> Self {
        if area_m2 < 200.0 {
            Self::Small
        } else if area_m2 <= 600.0 {
            Self::Medium
        } else {
            Self::Large
        }
    }
    /// Label for tables.
    pub fn label(self) -> &'static str {
        match self {
            Self::Small => "small (<200 m²)",
            Self::Medium => "medium (200-600 m²)",
            Self::Large => "large (>600 m²)",
        }
    }
}

/// A world with its start cell.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The manifest line it came from.
    pub row: ManifestRow,
    /// The world.
    pub world: World,
    /// Start cell in the world grid.
    pub start: CellPos,
    /// Free area reachable from the start (m²).
    pub reachable_m2: f64,
}

/// A seeded random free cell from the largest connected free region.
pub fn random_start(world: &World, seed: u64) -> Option<CellPos> {
    let (labels, sizes) = free_components(&world.grid);
    let (best, _) = sizes.iter().enumerate().max_by_key(|&(i, s)| (*s, std::cmp::Reverse(i)))?;
    let cells: Vec<usize> = labels.iter().enumerate().filter(|(_, &l)| l == best as u32).map(|(i, _)| i).collect();
    let mut rng = SplitMix64::new(seed);
    Some(world.grid.pos(cells[rng.below(cells.len() as u64) as usize]))
}

/// Load a manifest row's world (adding seeded clutter when `clutter_seed` is
/// given, for floor plans that have none) and resolve its start.
pub fn prepare_scene(
    row: &ManifestRow,
    resolution_m: f64,
    seed: u64,
    clutter_seed: Option<u64>,
) -> Result<Scene, BenchError> {
    let mut world = load_world(&row.file, resolution_m, row.format)?;
    if let Some(cs) = clutter_seed {
        add_clutter(&mut world.grid, &ClutterParams::default(), mix_seed(&[cs, hash_str(&world.name)]));
    }
    let start_err = |r: f64, c: f64, reason: &str| BenchError::Start {
        file: row.file.clone(),
        row: r,
        col: c,
        reason: reason.into(),
    };
    let start = match row.start {
        None => {
            let name = row.file.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            random_start(&world, mix_seed(&[seed, hash_str(&name)]))
                .ok_or_else(|| start_err(-1.0, -1.0, "the map has no free cell"))?
        }
        Some((r, c)) => {
            let cell = world.native_to_cell(r, c).ok_or_else(|| start_err(r, c, "outside the map"))?;
            snap_to_free(&world, cell, 0.5)
                .ok_or_else(|| start_err(r, c, "not a free cell (nor within 0.5 m of one)"))?
        }
    };
    let reach = p2x_core::nav::reachable_mask(&world.grid, start).iter().filter(|&&b| b).count();
    let res = world.grid.resolution_m();
    Ok(Scene { row: row.clone(), world, start, reachable_m2: reach as f64 * res * res })
}

/// The nearest free cell within `radius_m` (the cell itself when free).
fn snap_to_free(world: &World, cell: CellPos, radius_m: f64) -> Option<CellPos> {
    let r = (radius_m / world.grid.resolution_m()).ceil() as i64;
    let mut best: Option<(i64, CellPos)> = None;
    for dr in -r..=r {
        for dc in -r..=r {
            let (rr, cc) = (cell.row as i64 + dr, cell.col as i64 + dc);
            if dr * dr + dc * dc <= r * r && world.grid.get_signed(rr, cc) == Cell::Free {
                let d = dr * dr + dc * dc;
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, CellPos::new(rr as u32, cc as u32)));
                }
            }
        }
    }
    best.map(|(_, p)| p)
}

/// Run one strategy on one scene.
pub fn run_scene(
    scene: &Scene,
    kind: StrategyKind,
    config: &MissionConfig,
    options: &StrategyOptions,
) -> Result<MissionResult, BenchError> {
    Ok(match kind.make(options, Some(&scene.world.grid))? {
        Some(mut s) => run_mission(&scene.world.grid, scene.start, s.as_mut(), config, &mut |_| {}),
        None => run_oracle(&scene.world.grid, scene.start, &OracleConfig { lidar: config.lidar, ..Default::default() }),
    })
}

/// One run as written to JSON.
#[derive(Debug, Clone, Serialize)]
pub struct RunRecord {
    /// Scene name.
    pub scene: String,
    /// World file.
    pub file: String,
    /// Strategy.
    pub strategy: StrategyKind,
    /// True for the ground-truth oracle: an evaluation reference, not a strategy.
    pub oracle: bool,
    /// True for a predictive strategy run on the ground-truth predictor:
    /// evaluation only, like the oracle.
    pub ground_truth: bool,
    /// Start cell (row, col) in the benchmark grid.
    pub start_cell: (u32, u32),
    /// Size class.
    pub size_class: SizeClass,
    /// Reachable free area (m²).
    pub reachable_free_m2: f64,
    /// How the run ended.
    pub outcome: Outcome,
    /// Path length (m).
    pub path_length_m: f64,
    /// Explored share of the reachable free area.
    pub coverage: f64,
    /// Decisions.
    pub decisions: usize,
    /// Median planning time per decision (ms).
    pub plan_median_ms: f64,
    /// Longest planning time (ms).
    pub plan_max_ms: f64,
    /// Wall time (s).
    pub wall_s: f64,
    /// Goals blacklisted.
    pub blacklisted: usize,
    /// Explored free area (m²) against path length (m) along the run:
    /// `[path_m, explored_m2]`, from 0 m to the path's end (at most
    /// [`crate::mission::CURVE_POINTS`] samples).
    pub explored_curve: Vec<[f64; 2]>,
    /// Why each decision's goal ended (plans: reached, seen, blocked,
    /// unknown; cluster goals: cleared).
    pub replans: crate::mission::Replans,
}

impl RunRecord {
    /// The record of a finished run.
    pub fn new(scene: &Scene, kind: StrategyKind, options: &StrategyOptions, r: &MissionResult) -> Self {
        Self {
            scene: scene.world.name.clone(),
            file: scene.row.file.display().to_string(),
            strategy: kind,
            oracle: kind == StrategyKind::Oracle,
            ground_truth: kind.needs_model()
                && options.predictor.as_ref().is_some_and(PredictorSource::is_ground_truth),
            start_cell: (scene.start.row, scene.start.col),
            size_class: SizeClass::of(scene.reachable_m2),
            reachable_free_m2: scene.reachable_m2,
            outcome: r.outcome,
            path_length_m: r.path_length_m,
            coverage: r.coverage,
            decisions: r.decisions,
            plan_median_ms: r.plan_median_s() * 1e3,
            plan_max_ms: r.plan_max_s() * 1e3,
            wall_s: r.wall_s,
            blacklisted: r.blacklisted,
            explored_curve: r.explored_curve.clone(),
            replans: r.replans,
        }
    }
}

/// Run every (scene, strategy) pair on `threads` threads, largest scenes
/// first. `on_done` sees each finished run (for progress, rendering); results
/// come back in (scene, strategy) order. Every strategy is built once before
/// anything runs, so a missing model fails at once.
pub fn run_all(
    scenes: &[Scene],
    kinds: &[StrategyKind],
    config: &MissionConfig,
    options: &StrategyOptions,
    threads: usize,
    on_done: &(dyn Fn(&Scene, StrategyKind, &MissionResult) + Sync),
) -> Result<Vec<RunRecord>, BenchError> {
    for &k in kinds {
        k.make(options, scenes.first().map(|s| &s.world.grid))?;
    }
    let mut jobs: Vec<(usize, usize)> = (0..scenes.len()).flat_map(|s| (0..kinds.len()).map(move |k| (s, k))).collect();
    jobs.sort_by(|a, b| scenes[b.0].reachable_m2.total_cmp(&scenes[a.0].reachable_m2).then(a.cmp(b)));
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<(usize, usize, RunRecord)>> = Mutex::new(Vec::with_capacity(jobs.len()));
    let failure: Mutex<Option<BenchError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(si, ki)) = jobs.get(j) else { break };
                match run_scene(&scenes[si], kinds[ki], config, options) {
                    Ok(r) => {
                        on_done(&scenes[si], kinds[ki], &r);
                        let rec = RunRecord::new(&scenes[si], kinds[ki], options, &r);
                        if let Ok(mut o) = out.lock() {
                            o.push((si, ki, rec));
                        }
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure.lock() {
                            f.get_or_insert(e);
                        }
                        next.store(jobs.len(), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let mut v = out.into_inner().unwrap_or_else(|e| e.into_inner());
    v.sort_by_key(|(s, k, _)| (*s, *k));
    Ok(v.into_iter().map(|(_, _, r)| r).collect())
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = if v.len() > 1 { v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64 } else { 0.0 };
    (m, var.sqrt())
}

/// A strategy's name in reports: predictive strategies run on the ground
/// truth are marked as evaluation only, like the oracle.
pub fn report_label(kind: StrategyKind, records: &[RunRecord]) -> String {
    match records.iter().find(|r| r.strategy == kind) {
        Some(r) if r.ground_truth => format!("{} [ground truth, eval only]", kind.label()),
        _ => kind.label().to_string(),
    }
}

/// One strategy's line of one size class in the summary.
#[derive(Debug, Clone)]
pub struct SummaryRow {
    /// The strategy.
    pub strategy: StrategyKind,
    /// Its label (with `[ground truth, eval only]` where so).
    pub label: String,
    /// Runs in the class.
    pub runs: usize,
    /// Mean path length (m; NaN without runs).
    pub mean_path_m: f64,
    /// Its standard deviation (m).
    pub sd_path_m: f64,
    /// Mean coverage.
    pub coverage_mean: f64,
    /// Lowest coverage.
    pub coverage_min: f64,
    /// Runs that did not complete.
    pub failures: usize,
    /// Mean path over the oracle's, when it ran.
    pub x_oracle: Option<f64>,
    /// Mean path over `tsp`'s, when it ran.
    pub x_tsp: Option<f64>,
    /// Median over runs of each run's median planning time (ms).
    pub plan_median_ms: f64,
}

/// The summary of one size class (`None`: every scene).
#[derive(Debug, Clone)]
pub struct SummaryClass {
    /// The class, `None` for all scenes.
    pub class: Option<SizeClass>,
    /// Its label ("small", …, "all scenes").
    pub label: &'static str,
    /// Scenes in it.
    pub scenes: usize,
    /// One row per strategy, in the order asked for.
    pub rows: Vec<SummaryRow>,
}

/// The per-size-class summary behind [`summary_table`] and the HTML report;
/// classes without scenes are left out.
pub fn summary(records: &[RunRecord], kinds: &[StrategyKind]) -> Vec<SummaryClass> {
    let mut out = Vec::new();
    for class in [Some(SizeClass::Small), Some(SizeClass::Medium), Some(SizeClass::Large), None] {
        let in_class: Vec<&RunRecord> = records.iter().filter(|r| class.is_none_or(|c| r.size_class == c)).collect();
        let scenes = in_class.iter().map(|r| &r.file).collect::<std::collections::BTreeSet<_>>().len();
        if scenes == 0 {
            continue;
        }
        let mean_of = |pick: &dyn Fn(&RunRecord) -> bool| {
            mean_sd(&in_class.iter().filter(|r| pick(r)).map(|r| r.path_length_m).collect::<Vec<_>>()).0
        };
        let oracle_mean = mean_of(&|r| r.oracle);
        let tsp_mean = mean_of(&|r| r.strategy == StrategyKind::Tsp);
        let rows = kinds
            .iter()
            .map(|&k| {
                let runs: Vec<&&RunRecord> = in_class.iter().filter(|r| r.strategy == k).collect();
                let paths: Vec<f64> = runs.iter().map(|r| r.path_length_m).collect();
                let covs: Vec<f64> = runs.iter().map(|r| r.coverage).collect();
                let plan: Vec<f64> = runs.iter().map(|r| r.plan_median_ms).collect();
                let (m, sd) = mean_sd(&paths);
                let ratio = |base: f64| (base.is_finite() && base > 0.0).then_some(m / base);
                SummaryRow {
                    strategy: k,
                    label: report_label(k, records),
                    runs: runs.len(),
                    mean_path_m: m,
                    sd_path_m: sd,
                    coverage_mean: mean_sd(&covs).0,
                    coverage_min: covs.iter().copied().fold(f64::INFINITY, f64::min),
                    failures: runs.iter().filter(|r| r.outcome != Outcome::Complete).count(),
                    x_oracle: ratio(oracle_mean),
                    x_tsp: ratio(tsp_mean),
                    plan_median_ms: crate::mission::median(&plan),
                }
            })
            .collect();
        out.push(SummaryClass { class, label: class.map_or("all scenes", SizeClass::label), scenes, rows });
    }
    out
}

/// The per-size-class table: mean ± sd path length, mean and minimum
/// coverage, failures, and the ratios of mean path to the oracle's and to
/// `tsp`'s (when they ran).
pub fn summary_table(records: &[RunRecord], kinds: &[StrategyKind]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let classes = summary(records, kinds);
    let width = classes.iter().flat_map(|c| c.rows.iter().map(|r| r.label.chars().count())).max().unwrap_or(0).max(20);
    for c in &classes {
        let _ = writeln!(out, "\n{}: {} scenes", c.label, c.scenes);
        let _ = writeln!(
            out,
            "  {:<width$} {:>10} {:>9} {:>9} {:>9} {:>6} {:>9} {:>9} {:>10}",
            "strategy", "path m", "sd", "cov mean", "cov min", "fail", "x oracle", "x tsp", "plan ms"
        );
        let ratio = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.3}"));
        for r in &c.rows {
            let _ = writeln!(
                out,
                "  {:<width$} {:>10.1} {:>9.1} {:>9.4} {:>9.4} {:>6} {:>9} {:>9} {:>10.2}",
                r.label,
                r.mean_path_m,
                r.sd_path_m,
                r.coverage_mean,
                r.coverage_min,
                r.failures,
                ratio(r.x_oracle),
                ratio(r.x_tsp),
                r.plan_median_ms
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifest_errors_name_the_line() {
        let dir = std::env::temp_dir().join(format!("p2x-manifest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = dir.join("m.tsv");
        std::fs::write(&m, "file\trow\tcol\na.png\t3\t4\nb.png\t-1\t-1\tp2explore\n").unwrap();
        let rows = parse_manifest(&m).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].start, Some((3.0, 4.0)));
        assert_eq!(rows[1].start, None);
        assert_eq!(rows[1].format, Some(WorldFormat::P2Explore));
        std::fs::write(&m, "file\trow\tcol\na.png\tx\t4\n").unwrap();
        let e = parse_manifest(&m).unwrap_err().to_string();
        assert!(e.contains("m.tsv:2") && e.contains("bad number"), "{e}");
        std::fs::write(&m, "name\trow\tcol\n").unwrap();
        assert!(parse_manifest(&m).unwrap_err().to_string().contains("header"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn size_classes_follow_the_paper() {
        assert_eq!(SizeClass::of(199.9), SizeClass::Small);
        assert_eq!(SizeClass::of(200.0), SizeClass::Medium);
        assert_eq!(SizeClass::of(600.0), SizeClass::Medium);
        assert_eq!(SizeClass::of(600.1), SizeClass::Large);
        assert!(StrategyKind::parse_list("nearest, tsp,oracle,p2-observed").is_ok());
        assert!(StrategyKind::parse_list("nearest,bogus").is_err());
    }
}
