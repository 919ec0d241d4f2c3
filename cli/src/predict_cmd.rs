//! FPUNet from the command line: `predict-eval` (Table I on a data set
//! split), `predict` (observed map, predicted floor plan, predicted rooms),
//! `bench-predict` (windows per second at batch 1 and 16).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use p2x_core::frontier::{cluster_frontiers, frontier_cells_with};
use p2x_core::predict::calibration::Reliability;
use p2x_core::predict::{predict_map, select_centres, Predicted, Predictor};
use p2x_core::rooms::segment::{segment_rooms, SegmentParams, NO_ROOM};
use p2x_core::{Cell, CellPos, Grid};
use p2x_sim::dataset::read_npy;
use p2x_sim::render::{auto_scale, fill_cell, render_map, Picture};
use serde::Serialize;

use crate::model_args::ModelArgs;
use crate::progress::ProgressBar;

/// Arguments of `p2x predict-eval`.
#[derive(Debug, clap::Args)]
pub struct PredictEvalArgs {
    /// A `p2x dataset` folder.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Split to score: train, val, test (`p2explore_kth`) or test_extra (the other sources).
    #[arg(long, default_value = "test")]
    pub split: String,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Windows per inference call.
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    /// Score only the first N windows (0 = all).
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
    /// Write the scores (and a checksum of every predicted code) as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// True/false positives and false negatives of the occupied (wall) class.
#[derive(Debug, Default, Clone, Copy, Serialize)]
pub struct WallCounts {
    tp: u64,
    fp: u64,
    fn_: u64,
}

impl WallCounts {
    fn add(&mut self, truth_wall: bool, pred_wall: bool) {
        match (truth_wall, pred_wall) {
            (true, true) => self.tp += 1,
            (false, true) => self.fp += 1,
            (true, false) => self.fn_ += 1,
            (false, false) => {}
        }
    }

    fn scores(&self) -> serde_json::Value {
        let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let p = ratio(self.tp, self.tp + self.fp);
        let r = ratio(self.tp, self.tp + self.fn_);
        let f1 = if p + r > 0.0 { 2.0 * p * r / (p + r) } else { 0.0 };
        serde_json::json!({"precision": p, "recall": r, "f1": f1, "tp": self.tp, "fp": self.fp, "fn": self.fn_})
    }
}

/// Count the cells unknown in `input` into the reliability tables: their
/// P(occupied) against the label being a wall, and the probability of the
/// predicted code against its being the label. `probs` holds three planes
/// of `cells` per window.
fn calibrate(
    input: &[u8],
    label: &[u8],
    pred: &[u8],
    probs: &[f32],
    cells: usize,
    wall: &mut Reliability,
    top: &mut Reliability,
) {
    for (w, window) in input.chunks(cells).enumerate() {
        let planes = &probs[w * 3 * cells..(w + 1) * 3 * cells];
        for (i, _) in window.iter().enumerate().filter(|(_, &code)| code == 0) {
            let j = w * cells + i;
            wall.add(planes[2 * cells + i], label[j] == 2);
            let code = usize::from(pred[j].min(2));
            top.add(planes[code * cells + i], pred[j] == label[j]);
        }
    }
}

/// FNV-1a over bytes, to compare predictions across backends.
fn fnv1a(hash: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(hash, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Run `p2x predict-eval`.
pub fn eval(args: &PredictEvalArgs) -> Result<()> {
    crate::shell_args::init_logging();
    if !matches!(args.split.as_str(), "train" | "val" | "test" | "test_extra") {
        bail!("--split must be train, val, test or test_extra, got `{}`", args.split);
    }
    let x = read_npy(&args.dataset.join(format!("{}_x.npy", args.split))).map_err(anyhow::Error::msg)?;
    let y = read_npy(&args.dataset.join(format!("{}_y.npy", args.split))).map_err(anyhow::Error::msg)?;
    if (x.n, x.size) != (y.n, y.size) {
        bail!("inputs ({} × {}²) and labels ({} × {}²) do not match", x.n, x.size, y.n, y.size);
    }
    let mut predictor = args.model.load()?;
    if predictor.window_cells() != x.size {
        bail!("the data set's windows are {}², the model takes {}²", x.size, predictor.window_cells());
    }
    let n = if args.limit > 0 { args.limit.min(x.n) } else { x.n };
    let cells = (x.size * x.size) as usize;
    // a model with a context input reads each window's surroundings too
    let context_side = predictor.context_cells();
    let contexts = match context_side {
        0 => None,
        side => {
            let path = args.dataset.join(format!("{}_c.npy", args.split));
            let c = read_npy(&path).map_err(|e| {
                anyhow::anyhow!(
                    "{e} (the model takes the windows' surroundings: make the set with `p2x dataset --context {side}`)"
                )
            })?;
            if (c.n, c.size) != (x.n, side) {
                bail!(
                    "{}: {} contexts of {}², the model takes {side}² for each of {} windows",
                    path.display(),
                    c.n,
                    c.size,
                    x.n
                );
            }
            Some(c.data)
        }
    };
    let context_cells = (context_side * context_side) as usize;
    let (mut unknown, mut whole) = (WallCounts::default(), WallCounts::default());
    // calibration on the cells unknown in the input: P(occupied) against
    // walls, and the argmax's probability against its being right
    let (mut wall_cal, mut top_cal) = (Reliability::default(), Reliability::default());
    let mut has_probabilities = true;
    let mut checksum = 0xcbf2_9ce4_8422_2325u64;
    let bar = ProgressBar::new("predict-eval batches", n.div_ceil(args.batch.max(1)));
    let t0 = Instant::now();
    for start in (0..n).step_by(args.batch.max(1)) {
        let k = args.batch.max(1).min(n - start);
        let input = &x.data[start * cells..(start + k) * cells];
        let Predicted { codes: pred, probabilities } = match &contexts {
            None => predictor.predict_probabilities(input, k)?,
            Some(c) => predictor.predict_with_context(
                input,
                &c[start * context_cells..(start + k) * context_cells],
                &vec![CellPos::new(0, 0); k],
            )?,
        };
        checksum = fnv1a(checksum, &pred);
        let label = &y.data[start * cells..(start + k) * cells];
        match probabilities.filter(|p| p.len() == 3 * k * cells) {
            Some(probs) => calibrate(input, label, &pred, &probs, cells, &mut wall_cal, &mut top_cal),
            None => has_probabilities = false,
        }
        for ((&i, &l), &p) in input.iter().zip(label).zip(&pred) {
            let (t, w) = (l == 2, p == 2);
            whole.add(t, w);
            if i == 0 {
                unknown.add(t, w);
            }
        }
        bar.inc("");
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let backend = p2x_onnx::backend().map(ToString::to_string).unwrap_or_default();
    let table = |r: &Reliability| serde_json::json!({"ece": r.ece(), "cells": r.count(), "bins": r.table()});
    let calibration = has_probabilities.then(|| {
        serde_json::json!({
            "wall_unknown_cells": table(&wall_cal),
            "top_class_unknown_cells": table(&top_cal),
        })
    });
    let doc = serde_json::json!({
        "dataset": args.dataset.display().to_string(),
        "split": args.split,
        "model": args.model.model,
        "backend": backend,
        "windows": n,
        "unknown_cells": unknown.scores(),
        "whole_window": whole.scores(),
        "calibration": calibration,
        "prediction_checksum": format!("{checksum:016x}"),
        "wall_s": wall_s,
    });
    println!("wall (occupied) prediction on {} {} windows, {backend}:", n, args.split);
    for (name, key) in [("cells unknown in the input", "unknown_cells"), ("whole window", "whole_window")] {
        let s = &doc[key];
        println!(
            "  {name:<28} precision {:.3}  recall {:.3}  F1 {:.3}",
            s["precision"].as_f64().unwrap_or(0.0),
            s["recall"].as_f64().unwrap_or(0.0),
            s["f1"].as_f64().unwrap_or(0.0)
        );
    }
    match has_probabilities {
        true => {
            println!(
                "calibration on cells unknown in the input: ECE of P(wall) {:.4}, of the argmax's probability {:.4}",
                wall_cal.ece(),
                top_cal.ece()
            );
            println!("  P(wall)      cells   mean P(wall)  walls");
            for b in wall_cal.table() {
                println!(
                    "  {:.1}–{:.1} {:>10} {:>14.3} {:>6.3}",
                    b.from, b.to, b.count, b.mean_probability, b.observed
                );
            }
        }
        false => println!("calibration: not available (the model gives no `probabilities` output)"),
    }
    println!("  {:.1} windows/s, checksum {checksum:016x}", n as f64 / wall_s.max(1e-9));
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Arguments of `p2x predict`.
#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// A partial map: an ASCII map (`--map-out` of agent or daemon: `#` `.` `?`) or any world image.
    pub map: PathBuf,
    /// The picture: observed | predicted floor plan | predicted rooms.
    #[arg(long)]
    pub out: PathBuf,
    /// Resolution (m/cell) of the map.
    #[arg(long, value_parser = crate::bounds::resolution_m, default_value_t = 0.2)]
    pub resolution: f64,
    #[command(flatten)]
    pub model: ModelArgs,
}

/// Run `p2x predict`.
pub fn predict(args: &PredictArgs) -> Result<()> {
    crate::shell_args::init_logging();
    let text = std::fs::read(&args.map).with_context(|| format!("reading {}", args.map.display()))?;
    let observed = match std::str::from_utf8(&text).ok().filter(|t| t.chars().all(|c| "#.? \n\r".contains(c))) {
        Some(t) => Grid::from_ascii(t, args.resolution).with_context(|| format!("{}", args.map.display()))?,
        None => p2x_sim::load_world(&args.map, args.resolution, None)?.grid,
    };
    let mut predictor = args.model.load()?;
    let frontier = frontier_cells_with(&observed, true);
    let fp = p2x_core::plan::FrontierParams::default();
    let clusters = cluster_frontiers(&observed, &frontier, fp.link_cells, fp.max_extent_cells);
    let reps: Vec<CellPos> = clusters.iter().map(|c| c.representative).collect();
    let centres = select_centres(&reps, predictor.window_cells() / 4);
    let t0 = Instant::now();
    let predicted = predict_map(&observed, &centres, &mut predictor, 16)?;
    let predict_ms = t0.elapsed().as_secs_f64() * 1e3;
    let seg = segment_rooms(&predicted, &SegmentParams::default());
    let scale = auto_scale(&observed, 600);
    let left = render_map(&observed, None, scale);
    let mut middle = render_map(&predicted, None, scale);
    let mut right = render_map(&predicted, None, scale);
    for (i, (&o, &p)) in observed.cells().iter().zip(predicted.cells()).enumerate() {
        let pos = predicted.pos(i);
        if o == Cell::Unknown && p != Cell::Unknown {
            // predicted cells: free pale orange, walls dark orange
            let colour = if p == Cell::Free { [255, 226, 190] } else { [200, 90, 20] };
            fill_cell(&mut middle, pos, scale, colour);
        }
        let room = seg.room[i];
        if room != NO_ROOM && p == Cell::Free {
            let h = u64::from(room).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
            fill_cell(
                &mut right,
                pos,
                scale,
                [120 + (h % 136) as u8, 120 + ((h >> 8) % 136) as u8, 120 + ((h >> 16) % 136) as u8],
            );
        }
    }
    side_by_side(&[left, middle, right]).save(&args.out)?;
    println!(
        "{} frontier clusters, {} windows predicted in {predict_ms:.0} ms ({}), {} rooms; wrote {}",
        clusters.len(),
        centres.len(),
        predictor.describe(),
        seg.rooms,
        args.out.display()
    );
    Ok(())
}

/// Pictures of one height next to each other with an 8-pixel gap.
fn side_by_side(pics: &[Picture]) -> Picture {
    let gap = 8;
    let height = pics.iter().map(|p| p.height).max().unwrap_or(0);
    let width = pics.iter().map(|p| p.width).sum::<u32>() + gap * pics.len().saturating_sub(1) as u32;
    let mut out = Picture { width, height, rgb: vec![255; (width * height * 3) as usize] };
    let mut x0 = 0i64;
    for p in pics {
        for r in 0..p.height {
            for c in 0..p.width {
                let i = ((r * p.width + c) * 3) as usize;
                out.put(i64::from(r), x0 + i64::from(c), [p.rgb[i], p.rgb[i + 1], p.rgb[i + 2]]);
            }
        }
        x0 += i64::from(p.width + gap);
    }
    out
}

/// Arguments of `p2x bench-predict`.
#[derive(Debug, clap::Args)]
pub struct BenchPredictArgs {
    /// Windows from this `p2x dataset` split file (default: seeded random partial windows).
    #[arg(long)]
    pub windows: Option<PathBuf>,
    /// Batch sizes to time.
    #[arg(long, default_value = "1,16")]
    pub batches: String,
    /// Timed windows per batch size.
    #[arg(long, default_value_t = 64)]
    pub count: usize,
    #[command(flatten)]
    pub model: ModelArgs,
}

/// Run `p2x bench-predict`.
pub fn bench(args: &BenchPredictArgs) -> Result<()> {
    crate::shell_args::init_logging();
    let batches: Vec<usize> = args
        .batches
        .split(',')
        .map(|s| s.trim().parse::<usize>().ok().filter(|&b| b > 0))
        .collect::<Option<_>>()
        .with_context(|| format!("--batches {:?}: expected positive sizes like 1,16", args.batches))?;
    let mut predictor = args.model.predictor()?;
    let size = predictor.window_cells();
    let cells = (size * size) as usize;
    let pool: Vec<u8> = match &args.windows {
        Some(p) => read_npy(p).map_err(anyhow::Error::msg)?.data,
        None => {
            let mut rng = p2x_core::rng::SplitMix64::new(7);
            (0..16 * cells).map(|i| if (i % cells) < cells / 2 { (rng.next_u64() % 3) as u8 } else { 0 }).collect()
        }
    };
    if pool.len() < cells {
        bail!("no windows to time");
    }
    let backend = p2x_onnx::backend().map(ToString::to_string).unwrap_or_default();
    println!(
        "inference on {backend}, {} session(s) of {} intra-op threads, {size}×{size} windows",
        args.model.sessions(1),
        args.model.inference_threads
    );
    for &b in &batches {
        let input: Vec<u8> = pool.chunks(cells).cycle().take(b).flatten().copied().collect();
        predictor.predict(&input, b)?; // warm-up
        let calls = args.count.div_ceil(b).max(1);
        let t0 = Instant::now();
        for _ in 0..calls {
            predictor.predict(&input, b)?;
        }
        let s = t0.elapsed().as_secs_f64();
        println!(
            "  batch {b:>3}: {:.1} windows/s ({:.2} ms per call, {calls} calls)",
            (calls * b) as f64 / s,
            s * 1e3 / calls as f64
        );
    }
    Ok(())
}
