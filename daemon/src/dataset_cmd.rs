//! `p2x dataset`: the FPUNet training set from `p2explore_kth` (see
//! `p2x_sim::dataset`): NBV explores every cluttered scene (and seeded new
//! clutter draws on its floor plan); at each decision the 128×128 windows
//! of the partial map and of the floor plan around the chosen frontier are
//! kept. Scenes are split 70 / 15 / 15 by a seeded shuffle (saved).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use p2x_core::rng::{mix_seed, SplitMix64};
use p2x_sim::clutter::{add_clutter, ClutterParams};
use p2x_sim::dataset::{spread_indices, write_npy, WindowRecorder};
use p2x_sim::mission::run_mission;

use crate::progress::ProgressBar;

/// Arguments of `p2x dataset`.
#[derive(Debug, clap::Args)]
pub struct DatasetArgs {
    /// The `p2explore_kth` folder (with `cluttered/` and `floor_plans/`).
    #[arg(long, default_value = "../shared/data/p2explore_kth")]
    pub data: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the split, the starts and the new clutter.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Window side (cells at 0.2 m).
    #[arg(long, default_value_t = 128)]
    pub window: u32,
    /// New seeded clutter draws on each floor plan, besides the scene's own clutter.
    #[arg(long, default_value_t = 2)]
    pub clutter_draws: u32,
    /// Keep at most this many decisions per run (evenly spread).
    #[arg(long, default_value_t = 32)]
    pub per_run: usize,
    /// Use only the first N scenes (by name), for quick runs.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

type Sample = (Vec<u8>, Vec<u8>, String);

/// Build the data set.
pub fn run(args: &DatasetArgs) -> Result<()> {
    if args.window == 0 || args.window % 2 == 1 {
        bail!("--window must be a positive even number of cells, got {}", args.window);
    }
    let cluttered = args.data.join("cluttered");
    let plans = args.data.join("floor_plans");
    let mut names: Vec<String> = std::fs::read_dir(&cluttered)
        .with_context(|| format!("reading {}", cluttered.display()))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.ends_with(".png") && plans.join(n).exists())
        .collect();
    names.sort();
    if let Some(n) = args.limit {
        names.truncate(n);
    }
    if names.len() < 3 {
        bail!("{}: need at least 3 scenes with floor plans, found {}", args.data.display(), names.len());
    }
    // split by scene with a fixed seed
    let mut order = names.clone();
    let mut rng = SplitMix64::new(args.seed);
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let n_train = (order.len() as f64 * 0.70).round() as usize;
    let n_val = ((order.len() as f64 * 0.15).round() as usize).max(1);
    let split =
        [("train", &order[..n_train]), ("val", &order[n_train..n_train + n_val]), ("test", &order[n_train + n_val..])];
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let split_json: serde_json::Value = split.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect();
    std::fs::write(args.out.join("split.json"), serde_json::to_string_pretty(&split_json)?)?;
    let jobs: Vec<(String, u32)> =
        names.iter().flat_map(|n| (0..=args.clutter_draws).map(move |k| (n.clone(), k))).collect();
    let bar = ProgressBar::new("dataset", jobs.len());
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<(String, u32, Vec<Sample>)>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                while let Some((name, k)) = jobs.get(next.fetch_add(1, Ordering::Relaxed)) {
                    match run_one(&cluttered, &plans, name, *k, args) {
                        Ok(samples) => {
                            bar.inc(&format!("{name} #{k}: {} windows", samples.len()));
                            if let Ok(mut o) = out.lock() {
                                o.push((name.clone(), *k, samples));
                            }
                        }
                        Err(e) => {
                            if let Ok(mut v) = errors.lock() {
                                v.push(format!("{name} #{k}: {e:#}"));
                            }
                        }
                    }
                }
            });
        }
    });
    let errors = errors.into_inner().unwrap_or_default();
    if let Some(first) = errors.first() {
        bail!("{} runs failed, first: {first}", errors.len());
    }
    let mut runs = out.into_inner().unwrap_or_else(|e| e.into_inner());
    runs.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    for (part, scenes) in split {
        let (mut x, mut y, mut meta) = (Vec::new(), Vec::new(), String::from("scene\trun\tdecision\trow\tcol\n"));
        for (name, k, samples) in runs.iter().filter(|r| scenes.contains(&r.0)) {
            for (input, label, m) in samples {
                x.push(input.clone());
                y.push(label.clone());
                meta.push_str(&format!("{name}\t{k}\t{m}\n"));
            }
        }
        write_npy(&args.out.join(format!("{part}_x.npy")), &x, args.window)?;
        write_npy(&args.out.join(format!("{part}_y.npy")), &y, args.window)?;
        std::fs::write(args.out.join(format!("{part}_meta.tsv")), meta)?;
        println!("{part:<6} {:>4} scenes {:>7} windows", scenes.len(), x.len());
    }
    std::fs::write(args.out.join("README.md"), readme(args))?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// One NBV run: the scene's own clutter (`k = 0`) or a new draw on its floor plan.
fn run_one(cluttered: &Path, plans: &Path, name: &str, k: u32, args: &DatasetArgs) -> Result<Vec<Sample>> {
    let plan = p2x_sim::load_world(&plans.join(name), 0.2, None)?;
    let mut scene = p2x_sim::load_world(&cluttered.join(name), 0.2, None)?;
    if (scene.grid.width(), scene.grid.height()) != (plan.grid.width(), plan.grid.height()) {
        bail!("scene and floor plan differ in size");
    }
    let name_seed = p2x_core::rng::hash_str(name);
    if k > 0 {
        scene.grid = plan.grid.clone();
        add_clutter(&mut scene.grid, &ClutterParams::default(), mix_seed(&[args.seed, name_seed, u64::from(k)]));
    }
    let start_seed = mix_seed(&[args.seed, name_seed, u64::from(k), 7]);
    let start = p2x_sim::bench::random_start(&scene, start_seed).context("no free cell")?;
    let mut recorder = WindowRecorder::new(&plan.grid, args.window);
    let config = p2x_sim::mission::MissionConfig { seed: start_seed, ..Default::default() };
    run_mission(&scene.grid, start, &mut recorder, &config, &mut |_| {});
    let keep = spread_indices(recorder.samples.len(), args.per_run);
    Ok(keep
        .into_iter()
        .enumerate()
        .map(|(i, j)| {
            let (x, y, c) = &recorder.samples[j];
            (x.clone(), y.clone(), format!("{i}\t{}\t{}", c.row, c.col))
        })
        .collect())
}

fn readme(args: &DatasetArgs) -> String {
    format!(
        "# FPUNet data set (p2x dataset)\n\n\
         Made by `p2x dataset --data {} --seed {} --window {} --clutter-draws {} --per-run {}`.\n\n\
         - `split.json`: scene names per split (70 / 15 / 15 by scene, seeded shuffle).\n\
         - `<split>_x.npy`: uint8 N×{w}×{w}, the robot's partial map around the chosen frontier.\n\
         - `<split>_y.npy`: uint8 N×{w}×{w}, the clean floor plan in the same window.\n\
         - codes: 0 unknown (also outside the map: padding is unknown), 1 free, 2 occupied.\n\
         - `<split>_meta.tsv`: scene, run (0 = the scene's clutter, k > 0 = k-th new seeded draw), decision, window centre.\n\n\
         ```python\nimport numpy as np\nx = np.load('train_x.npy'); y = np.load('train_y.npy')\n```\n",
        args.data.display(),
        args.seed,
        args.window,
        args.clutter_draws,
        args.per_run,
        w = args.window
    )
}
