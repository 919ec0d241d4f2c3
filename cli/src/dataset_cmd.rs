//! `p2x dataset`: the FPUNet training set (see `p2x_sim::dataset`). Every
//! scene of every source is explored by each of the recording strategies;
//! at each decision the 128×128 windows of the partial map and of the floor
//! plan around the chosen frontier are kept. Scenes are split 70 / 15 / 15
//! per source by a seeded shuffle (saved); `test` holds `p2explore_kth`'s
//! test scenes only (the comparable score), `test_extra` the other sources'.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use p2x_core::explore::registry::{StrategyKind, StrategyOptions};
use p2x_core::rng::{mix_seed, SplitMix64};
use p2x_core::Grid;
use p2x_sim::clutter::{add_clutter, ClutterParams};
use p2x_sim::dataset::{spread_indices, write_npy, WindowRecorder};
use p2x_sim::generate::{generate_building, BuildingParams};
use p2x_sim::mission::run_mission;
use p2x_sim::world::exterior_to_unknown;

use crate::progress::ProgressBar;

/// Where the floor plans of a data set come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
pub enum Source {
    /// `p2explore_kth/`: cluttered scenes and their floor plans (P² Explore's own data).
    Kth,
    /// `r2v/plans/`: R2V vector apartment plans.
    R2v,
    /// `ipa_maps/test_maps/`: IPA building maps (the empty variants).
    Ipa,
    /// `houseexpo/json/`: HouseExpo layouts.
    Houseexpo,
    /// The procedural building generator (`--generated` seeded floors).
    Generated,
}

impl Source {
    fn label(self) -> &'static str {
        match self {
            Self::Kth => "kth",
            Self::R2v => "r2v",
            Self::Ipa => "ipa",
            Self::Houseexpo => "houseexpo",
            Self::Generated => "generated",
        }
    }
}

/// Arguments of `p2x dataset`.
#[derive(Debug, clap::Args)]
pub struct DatasetArgs {
    /// The shared data folder (holding `p2explore_kth/`, `r2v/`, `ipa_maps/`,
    /// `houseexpo/`), or a `p2explore_kth` folder itself (then only its scenes).
    #[arg(long, default_value = "../shared/data")]
    pub data: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Sources of floor plans.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "kth,r2v,ipa,houseexpo,generated")]
    pub sources: Vec<Source>,
    /// Strategies whose routes are recorded (each explores every run).
    #[arg(long, default_value = "nbv,tsp,nearest")]
    pub strategies: String,
    /// Procedural floors for `generated` (20–90 m × 15–60 m, seeded).
    #[arg(long, default_value_t = 60)]
    pub generated: usize,
    /// Seed of the split, the starts and the new clutter.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the split alone (default: `--seed`): more windows for the
    /// same split, e.g. `--seed 2 --split-seed 1` adds to `--seed 1`'s set.
    #[arg(long)]
    pub split_seed: Option<u64>,
    /// Window side (cells at 0.2 m).
    #[arg(long, default_value_t = 128)]
    pub window: u32,
    /// New seeded clutter draws on each floor plan, besides the scene's own
    /// clutter (sources without their own clutter get one draw more).
    #[arg(long, default_value_t = 2)]
    pub clutter_draws: u32,
    /// Keep at most this many decisions per run (evenly spread); a small
    /// floor keeps fewer: one per 100 m² of free floor, at least 2.
    #[arg(long, default_value_t = 32)]
    pub per_run: usize,
    /// Also write each input's coarse surroundings (`<split>_c.npy`): this
    /// many context cells a side, each 4 × 4 map cells (0.8 m), the window
    /// in their middle; 0 = none. 96 reaches 76.8 m, three windows.
    #[arg(long, default_value_t = 0)]
    pub context: u32,
    /// Use only the first N scenes (by name) of each source, for quick runs.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// One floor plan and, for `p2explore_kth`, its own cluttered scene.
#[derive(Debug, Clone)]
struct Scene {
    source: Source,
    /// The name in `split.json`: the file name for `kth` (as before), `source/name` otherwise.
    name: String,
    plan: PlanSource,
    cluttered: Option<PathBuf>,
}

#[derive(Debug, Clone)]
enum PlanSource {
    File(PathBuf),
    Generated(u64),
}

/// Input, label, meta line and coarse context (empty without `--context`).
type Sample = (Vec<u8>, Vec<u8>, String, Vec<u8>);

/// One recorded run's windows, or why it failed.
struct RunOut {
    scene: usize,
    run: u32,
    strategy: StrategyKind,
    samples: Vec<Sample>,
}

/// Build the data set.
pub fn run(args: &DatasetArgs) -> Result<()> {
    if args.window == 0 || args.window % 2 == 1 {
        bail!("--window must be a positive even number of cells, got {}", args.window);
    }
    let window_context = args.window / p2x_sim::dataset::CONTEXT_FACTOR;
    if args.context > 0
        && (!args.window.is_multiple_of(p2x_sim::dataset::CONTEXT_FACTOR)
            || args.context < window_context
            || !(args.context - window_context).is_multiple_of(2))
    {
        bail!(
            "--context {} cannot hold the {}-cell window in its middle: it needs a multiple of 4 for --window and \
             --context ≥ {window_context} with an even difference",
            args.context,
            args.window
        );
    }
    let strategies = StrategyKind::parse_list(&args.strategies).context("--strategies")?;
    if let Some(k) = strategies.iter().find(|k| k.needs_model() || **k == StrategyKind::Oracle) {
        bail!("--strategies: {} cannot record (use nearest, nbv, tsp or p2-observed)", k.label());
    }
    let mut sources = args.sources.clone();
    sources.sort();
    sources.dedup();
    let kth_only = args.data.join("cluttered").is_dir();
    let mut scenes = Vec::new();
    let mut split_names: [Vec<String>; 3] = Default::default();
    let mut split_of = Vec::new(); // per scene: 0 train, 1 val, 2 test
    for &source in &sources {
        if kth_only && source != Source::Kth {
            continue;
        }
        let mut found = list_scenes(source, &args.data, kth_only, args.generated)?;
        found.sort_by(|a, b| a.name.cmp(&b.name));
        if let Some(n) = args.limit {
            found.truncate(n);
        }
        if found.len() < 3 {
            bail!("{}: need at least 3 scenes for {}, found {}", args.data.display(), source.label(), found.len());
        }
        let parts = split_by_scene(found.len(), args.split_seed.unwrap_or(args.seed));
        for (scene, part) in found.into_iter().zip(parts) {
            split_names[part].push(scene.name.clone());
            split_of.push(part);
            scenes.push(scene);
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let split_json = serde_json::json!({"train": split_names[0], "val": split_names[1], "test": split_names[2]});
    std::fs::write(args.out.join("split.json"), serde_json::to_string_pretty(&split_json)?)?;

    let mut jobs: Vec<(usize, u32, StrategyKind)> = Vec::new();
    for (i, s) in scenes.iter().enumerate() {
        // runs 0..=draws: 0 is the scene's own clutter where it has one
        let first = u32::from(s.cluttered.is_none());
        for k in first..=args.clutter_draws + first {
            jobs.extend(strategies.iter().map(|&st| (i, k, st)));
        }
    }
    let bar = ProgressBar::new("dataset", jobs.len());
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<RunOut>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let threads = args.threads.unwrap_or_else(crate::cores);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                while let Some(&(i, k, strategy)) = jobs.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let scene = &scenes[i];
                    match run_one(scene, k, strategy, args) {
                        Ok(samples) => {
                            bar.inc(&format!("{} #{k} {}: {} windows", scene.name, strategy.label(), samples.len()));
                            if let Ok(mut o) = out.lock() {
                                o.push(RunOut { scene: i, run: k, strategy, samples });
                            }
                        }
                        Err(e) => {
                            bar.inc(&format!("{} #{k}: skipped", scene.name));
                            if let Ok(mut v) = errors.lock() {
                                v.push(format!("{} #{k} {}: {e:#}", scene.name, strategy.label()));
                            }
                        }
                    }
                }
            });
        }
    });
    let errors = errors.into_inner().unwrap_or_default();
    for e in errors.iter().take(5) {
        eprintln!("skipped {e}");
    }
    if errors.len() == jobs.len() {
        bail!("every run failed ({}), first: {}", errors.len(), errors.first().map_or("", |e| e.as_str()));
    }
    let mut runs = out.into_inner().unwrap_or_else(|e| e.into_inner());
    runs.sort_by_key(|r| (r.scene, r.run, r.strategy.label()));
    for part in ["train", "val", "test", "test_extra"] {
        let keep = |scene: &Scene, p: usize| match part {
            "train" => p == 0,
            "val" => p == 1,
            "test" => p == 2 && scene.source == Source::Kth,
            _ => p == 2 && scene.source != Source::Kth,
        };
        let (mut x, mut y, mut contexts) = (Vec::new(), Vec::new(), Vec::new());
        let mut meta = String::from("source\tscene\trun\tstrategy\tdecision\trow\tcol\n");
        let mut count = 0;
        for r in runs.iter().filter(|r| keep(&scenes[r.scene], split_of[r.scene])) {
            let scene = &scenes[r.scene];
            for (input, label, m, context) in &r.samples {
                x.push(input.clone());
                y.push(label.clone());
                contexts.push(context.clone());
                meta.push_str(&format!(
                    "{}\t{}\t{}\t{}\t{m}\n",
                    scene.source.label(),
                    scene.name,
                    r.run,
                    r.strategy.label()
                ));
            }
            count += 1;
        }
        write_npy(&args.out.join(format!("{part}_x.npy")), &x, args.window)?;
        write_npy(&args.out.join(format!("{part}_y.npy")), &y, args.window)?;
        if args.context > 0 {
            write_npy(&args.out.join(format!("{part}_c.npy")), &contexts, args.context)?;
        }
        std::fs::write(args.out.join(format!("{part}_meta.tsv")), meta)?;
        println!("{part:<10} {count:>5} runs {:>7} windows", x.len());
    }
    if !errors.is_empty() {
        println!("{} of {} runs skipped (first: {})", errors.len(), jobs.len(), errors[0]);
    }
    std::fs::write(args.out.join("README.md"), readme(args, &sources))?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// The scenes of one source, unsorted.
fn list_scenes(source: Source, data: &Path, kth_only: bool, generated: usize) -> Result<Vec<Scene>> {
    let files = |dir: PathBuf, keep: &dyn Fn(&str) -> bool| -> Result<Vec<(String, PathBuf)>> {
        let entries = std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))?;
        Ok(entries
            .filter_map(|e| e.ok())
            .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
            .filter(|(n, _)| keep(n))
            .collect())
    };
    let named = |source: Source, list: Vec<(String, PathBuf)>| -> Vec<Scene> {
        list.into_iter()
            .map(|(n, p)| Scene {
                source,
                name: format!("{}/{n}", source.label()),
                plan: PlanSource::File(p),
                cluttered: None,
            })
            .collect()
    };
    Ok(match source {
        Source::Kth => {
            let root = if kth_only { data.to_path_buf() } else { data.join("p2explore_kth") };
            let (cluttered, plans) = (root.join("cluttered"), root.join("floor_plans"));
            files(cluttered.clone(), &|n| n.ends_with(".png") && plans.join(n).exists())?
                .into_iter()
                .map(|(n, p)| Scene { source, plan: PlanSource::File(plans.join(&n)), name: n, cluttered: Some(p) })
                .collect()
        }
        Source::R2v => named(source, files(data.join("r2v/plans"), &|n| n.ends_with(".txt"))?),
        Source::Houseexpo => named(source, files(data.join("houseexpo/json"), &|n| n.ends_with(".json"))?),
        Source::Ipa => {
            let variant = ["_furnitures", "_trashbins", "_gt_segmentation", "_funitures"];
            let keep = |n: &str| (n.ends_with(".png") || n.ends_with(".pgm")) && !variant.iter().any(|v| n.contains(v));
            named(source, files(data.join("ipa_maps/test_maps"), &keep)?)
        }
        Source::Generated => (0..generated)
            .map(|i| Scene {
                source,
                name: format!("generated/{i:04}"),
                plan: PlanSource::Generated(i as u64),
                cluttered: None,
            })
            .collect(),
    })
}

/// Part (0 train, 1 val, 2 test) of each of `n` scenes (sorted by name):
/// 70 / 15 / 15 by a seeded shuffle — for `p2explore_kth` exactly the split
/// of the earlier single-source data set.
fn split_by_scene(n: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = SplitMix64::new(seed);
    for i in (1..n).rev() {
        order.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let n_train = (n as f64 * 0.70).round() as usize;
    let n_val = ((n as f64 * 0.15).round() as usize).max(1);
    let mut part = vec![2; n];
    for (rank, &i) in order.iter().enumerate() {
        part[i] = if rank < n_train {
            0
        } else if rank < n_train + n_val {
            1
        } else {
            2
        };
    }
    part
}

/// The clean floor plan of a scene at 0.2 m, outside unknown.
fn load_plan(scene: &Scene, seed: u64) -> Result<Grid> {
    match &scene.plan {
        PlanSource::File(path) => {
            let mut grid = p2x_sim::load_world(path, 0.2, None)?.grid;
            if scene.source == Source::Ipa {
                exterior_to_unknown(&mut grid);
            }
            Ok(grid)
        }
        PlanSource::Generated(i) => {
            let mut rng = SplitMix64::new(mix_seed(&[seed, *i, 11]));
            let mut params = BuildingParams::sized(rng.range_f64(20.0, 90.0), rng.range_f64(15.0, 60.0));
            params.clutter = None;
            Ok(generate_building(&params, mix_seed(&[seed, *i, 13])))
        }
    }
}

/// One recorded run: the scene's own clutter (`k = 0`) or the k-th new draw
/// on its floor plan, explored by `strategy`.
fn run_one(scene: &Scene, k: u32, strategy: StrategyKind, args: &DatasetArgs) -> Result<Vec<Sample>> {
    let plan = load_plan(scene, args.seed)?;
    let truth = match (&scene.cluttered, k) {
        (Some(path), 0) => {
            let scene_grid = p2x_sim::load_world(path, 0.2, None)?.grid;
            if (scene_grid.width(), scene_grid.height()) != (plan.width(), plan.height()) {
                bail!("scene and floor plan differ in size");
            }
            scene_grid
        }
        _ => {
            let mut grid = plan.clone();
            let draw = mix_seed(&[args.seed, p2x_core::rng::hash_str(&scene.name), u64::from(k)]);
            add_clutter(&mut grid, &ClutterParams::default(), draw);
            grid
        }
    };
    // the kth seeds are those of the earlier single-source data set
    let name_seed = p2x_core::rng::hash_str(scene.name.trim_start_matches("kth/"));
    let start_seed = mix_seed(&[args.seed, name_seed, u64::from(k), 7]);
    let world = p2x_sim::World::from_grid(scene.name.clone(), truth);
    let start = p2x_sim::bench::random_start(&world, start_seed).context("no free cell")?;
    let inner = strategy.make(&StrategyOptions::default(), None)?.context("strategy cannot record")?;
    let plan = p2x_sim::world::pad_unknown(&plan, 1);
    let mut recorder = WindowRecorder::with_strategy(&plan, args.window, inner);
    if args.context > 0 {
        recorder = recorder.with_context(args.context).context("--context does not hold the window in its middle")?;
    }
    let config = p2x_sim::mission::MissionConfig { seed: start_seed, ..Default::default() };
    run_mission(&world.grid, start, &mut recorder, &config, &mut |_| {});
    let keep = spread_indices(recorder.samples.len(), per_run_cap(&world.grid, args.per_run));
    Ok(keep
        .into_iter()
        .enumerate()
        .map(|(i, j)| {
            let (x, y, c) = &recorder.samples[j];
            let context = recorder.contexts.get(j).cloned().unwrap_or_default();
            (x.clone(), y.clone(), format!("{i}\t{}\t{}", c.row, c.col), context)
        })
        .collect())
}

/// Windows kept per run on `truth`: `per_run`, or one per 100 m² of free
/// floor (at least 2) when that is fewer, so apartments do not outweigh
/// buildings with near-duplicate windows.
fn per_run_cap(truth: &Grid, per_run: usize) -> usize {
    let free_m2 = truth.count(p2x_core::Cell::Free) as f64 * truth.resolution_m().powi(2);
    per_run.min(((free_m2 / 100.0).ceil() as usize).max(2))
}

fn readme(args: &DatasetArgs, sources: &[Source]) -> String {
    let sources: Vec<&str> = sources.iter().map(|s| s.label()).collect();
    format!(
        "# FPUNet data set (p2x dataset)\n\n\
         Made by `p2x dataset --data {} --sources {} --strategies {} --generated {} --seed {}{} --window {} \
         --clutter-draws {} --per-run {}{}`.\n\n\
         At most `--per-run` decisions per run, evenly spread, and one per 100 m² of free floor (at least 2).\n\
         - `split.json`: scene names per split (70 / 15 / 15 by scene and source, seeded shuffle).\n\
         - `<split>_x.npy`: uint8 N×{w}×{w}, the robot's partial map around the chosen frontier.\n\
         - `<split>_y.npy`: uint8 N×{w}×{w}, the clean floor plan in the same window.\n\
         {context}\
         - splits: `train`, `val`, `test` (the `p2explore_kth` test scenes only: the comparable score), \
         `test_extra` (the other sources' test scenes).\n\
         - codes: 0 unknown (also outside the map: padding is unknown), 1 free, 2 occupied.\n\
         - `<split>_meta.tsv`: source, scene, run (0 = the scene's own clutter, k > 0 = k-th new seeded draw), \
         strategy, decision, window centre.\n\n\
         ```python\nimport numpy as np\nx = np.load('train_x.npy'); y = np.load('train_y.npy')\n```\n",
        args.data.display(),
        sources.join(","),
        args.strategies,
        args.generated,
        args.seed,
        args.split_seed.map(|s| format!(" --split-seed {s}")).unwrap_or_default(),
        args.window,
        args.clutter_draws,
        args.per_run,
        if args.context > 0 { format!(" --context {}", args.context) } else { String::new() },
        w = args.window,
        context = if args.context > 0 {
            format!(
                "- `<split>_c.npy`: uint8 N×{c}×{c} (`--context {c}`), the partial map's surroundings in cells of 4 × 4 \
                 map cells, each the highest code of its cells, the window in the middle {m}×{m}.\n",
                c = args.context,
                m = args.window / 4
            )
        } else {
            String::new()
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_split_is_seeded_by_scene_and_covers_every_scene_once() {
        let parts = split_by_scene(20, 1);
        assert_eq!(parts, split_by_scene(20, 1));
        assert_eq!(parts.iter().filter(|&&p| p == 0).count(), 14);
        assert_eq!(parts.iter().filter(|&&p| p == 1).count(), 3);
        assert_eq!(parts.iter().filter(|&&p| p == 2).count(), 3);
        assert_ne!(parts, split_by_scene(20, 2));
    }
}
