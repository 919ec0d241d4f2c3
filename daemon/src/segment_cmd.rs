//! `p2x segment-eval`: room segmentation against the IPA ground truth.

use std::path::PathBuf;

use anyhow::{bail, Result};
use p2x_core::segment::SegmentParams;
use p2x_sim::segeval::evaluate_map;

/// Arguments of `p2x segment-eval`.
#[derive(Debug, clap::Args)]
pub struct SegEvalArgs {
    /// Folder with the IPA test maps (`<name>.png`, `<name>_furnitures.png`, `<name>_gt_segmentation.png`).
    #[arg(long)]
    pub ipa: PathBuf,
    /// Write the scores to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// The 20 benchmark maps of Bormann et al. 2016.
const MAPS: [&str; 20] = [
    "Freiburg101_scan",
    "Freiburg52_scan",
    "Freiburg79_scan",
    "NLB",
    "lab_a_scan",
    "lab_b_scan",
    "lab_c_scan",
    "lab_d_scan",
    "lab_f_scan",
    "lab_intel",
    "lab_ipa",
    "office_a",
    "office_b",
    "office_c",
    "office_d",
    "office_e",
    "office_f",
    "office_g",
    "office_h",
    "office_i",
];

/// Run the evaluation.
pub fn run(args: &SegEvalArgs) -> Result<()> {
    let params = SegmentParams::default();
    let mut all = Vec::new();
    for variant in ["", "_furnitures"] {
        let mut rows = Vec::new();
        for name in MAPS {
            let map = args.ipa.join(format!("{name}{variant}.png"));
            let gt = args.ipa.join(format!("{name}_gt_segmentation.png"));
            rows.push(evaluate_map(&map, &gt, &params)?);
        }
        let label = if variant.is_empty() { "plain" } else { "furnished" };
        println!("\n{label} maps");
        println!("  {:<28} {:>7} {:>9} {:>5} {:>5} {:>8}", "map", "recall", "precision", "gt", "seg", "ms");
        for r in &rows {
            println!(
                "  {:<28} {:>7.3} {:>9.3} {:>5} {:>5} {:>8.1}",
                r.map, r.recall, r.precision, r.gt_rooms, r.segments, r.runtime_ms
            );
        }
        let n = rows.len() as f64;
        let mean = |f: &dyn Fn(&p2x_sim::segeval::SegScore) -> f64| rows.iter().map(f).sum::<f64>() / n;
        println!(
            "  {:<28} {:>7.3} {:>9.3} {:>5} {:>5} {:>8.1}",
            "mean",
            mean(&|r| r.recall),
            mean(&|r| r.precision),
            "",
            "",
            mean(&|r| r.runtime_ms)
        );
        all.push(serde_json::json!({"variant": label, "maps": rows}));
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&all)?)?;
    }
    if all.is_empty() {
        bail!("no maps evaluated");
    }
    Ok(())
}
