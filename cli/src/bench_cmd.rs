//! `p2x bench`: every strategy on every scene of a manifest.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_sim::bench::{parse_manifest, prepare_scene, run_all, summary_table};
use p2x_sim::render::{render_run, run_thumbnail};

use crate::progress::{fmt_duration, ProgressBar};

/// Arguments of `p2x bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// TSV manifest with header `file<TAB>row<TAB>col` (`-1 -1` = seeded random start).
    #[arg(long)]
    pub manifest: PathBuf,
    /// Comma-separated strategies: nearest, nbv, tsp, p2-observed, p2, prebased, p2-tour, oracle (evaluation only).
    #[arg(long, default_value = "nearest,nbv,tsp,oracle")]
    pub strategy: String,
    /// Room-order weight λ of p2-observed and p2 (paper: 0.08).
    #[arg(long, value_parser = crate::bounds::weight, default_value_t = 0.08)]
    pub lambda: f64,
    #[command(flatten)]
    pub model: crate::model_args::ModelArgs,
    /// Grid resolution (m/cell) every world is resampled to.
    #[arg(long, value_parser = crate::bounds::resolution_m, default_value_t = 0.2)]
    pub resolution: f64,
    /// Write every run with all metrics to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a PNG per run (ground truth, explored map, path) into this folder.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Write an HTML report into this folder (`DIR/index.html`: Table II,
    /// explored area against path length, path per scene, every floor with
    /// every path; self-contained, no script).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Path-cost searches run at once within a run of the tour strategies
    /// (default: the cores left to each worker, at most 4; the costs and so
    /// the results are the same for any number).
    #[arg(long, value_parser = crate::bounds::threads)]
    pub search_threads: Option<usize>,
    /// Seed for random starts and strategies.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Add seeded clutter (1–3 boxes of 0.4–1.6 m per 100 m²) to every world,
    /// for floor plans that have none.
    #[arg(long)]
    pub clutter: Option<u64>,
    /// Robot radius (m) by which obstacles are grown for planning (0 as in the paper).
    #[arg(long, value_parser = crate::bounds::metres, default_value_t = 0.0)]
    pub robot_radius: f64,
}

/// Run the benchmark.
pub fn run(args: &BenchArgs) -> Result<()> {
    crate::shell_args::init_logging();
    if !(args.resolution.is_finite() && args.resolution > 0.0) {
        bail!("--resolution must be a positive number of metres per cell, got {}", args.resolution);
    }
    let kinds = StrategyKind::parse_list(&args.strategy)?;
    if kinds.is_empty() {
        bail!("--strategy names no strategy");
    }
    let threads = args.threads.unwrap_or_else(crate::cores);
    let options = StrategyOptions {
        lambda: args.lambda,
        predictor: if kinds.iter().any(|k| k.needs_model()) { Some(args.model.source(threads)?) } else { None },
        search_threads: crate::shared_cores(args.search_threads, threads),
        ..Default::default()
    };
    let rows = parse_manifest(&args.manifest)?;
    if rows.is_empty() {
        bail!("{}: the manifest lists no scenes", args.manifest.display());
    }
    let loading = ProgressBar::new("loading", rows.len());
    let mut scenes = Vec::with_capacity(rows.len());
    for row in &rows {
        let scene = prepare_scene(row, args.resolution, args.seed, args.clutter)
            .with_context(|| format!("{}:{}", args.manifest.display(), row.line))?;
        loading.inc(&scene.world.name);
        scenes.push(scene);
    }
    if let Some(dir) = &args.render {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    if let Some(dir) = &args.report {
        crate::report::prepare_dir(dir)?;
    }
    let thumbnails = std::sync::Mutex::new(crate::report::Thumbnails::new());
    let config = crate::mission_config(args.seed, args.robot_radius)?;
    let bar = ProgressBar::new("bench", scenes.len() * kinds.len());
    let render_errors = std::sync::Mutex::new(Vec::new());
    let started = std::time::Instant::now();
    let records = run_all(&scenes, &kinds, &config, &options, threads, &|scene, kind, result| {
        if let Some(dir) = &args.render {
            let name = format!("{}__{}.png", scene.world.name, kind.label().split(' ').next().unwrap_or("run"));
            if let Err(e) = render_run(&scene.world.grid, &result.observed, &result.path, &dir.join(name)) {
                if let Ok(mut v) = render_errors.lock() {
                    v.push(e.to_string());
                }
            }
        }
        if args.report.is_some() {
            let pic = run_thumbnail(&scene.world.grid, &result.observed, &result.path, 360);
            match pic.png() {
                Ok(png) => {
                    if let Ok(mut t) = thumbnails.lock() {
                        t.insert((scene.world.name.clone(), kind.label().to_string()), png);
                    }
                }
                Err(e) => {
                    if let Ok(mut v) = render_errors.lock() {
                        v.push(e);
                    }
                }
            }
        }
        bar.inc(&format!("{} {} {:.1} m", scene.world.name, kind.label(), result.path_length_m));
    })?;
    let wall = started.elapsed().as_secs_f64();
    println!("{}", summary_table(&records, &kinds));
    println!(
        "\n{} runs on {} scenes, {} threads ({} search threads each), wall time {}",
        records.len(),
        scenes.len(),
        threads,
        options.search_threads,
        fmt_duration(wall)
    );
    if let Some(path) = &args.json {
        let doc = serde_json::json!({
            "manifest": args.manifest.display().to_string(),
            "resolution_m": args.resolution,
            "seed": args.seed,
            "lambda": args.lambda,
            "threads": threads,
            "search_threads": options.search_threads,
            "wall_s": wall,
            "runs": records,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(dir) = &args.report {
        let thumbnails = thumbnails.into_inner().unwrap_or_default();
        let command = std::env::args().collect::<Vec<_>>().join(" ");
        let report = crate::report::BenchReport { command, records: &records, kinds: &kinds, thumbnails: &thumbnails };
        let path = crate::report::write_bench(dir, &report)?;
        println!("wrote {}", path.display());
    }
    let errors = render_errors.into_inner().unwrap_or_default();
    if !errors.is_empty() {
        bail!("{} renders failed, first: {}", errors.len(), errors[0]);
    }
    Ok(())
}
