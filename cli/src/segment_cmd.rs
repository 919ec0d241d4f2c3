//! `p2x segment-eval`: room segmentation against the IPA ground truth.

use std::path::PathBuf;

use anyhow::{bail, Result};
use p2x_core::rooms::segment::SegmentParams;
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

/// Arguments of `p2x segment`.
#[derive(Debug, clap::Args)]
pub struct SegmentArgs {
    /// World file (any format `p2x bench` reads).
    pub map: PathBuf,
    /// Grid resolution (m/cell); default: the file's own (0.2 m for vector formats).
    #[arg(long, value_parser = crate::bounds::resolution_m)]
    pub resolution: Option<f64>,
    /// Output picture: rooms coloured, doors, centres and the room graph.
    #[arg(long)]
    pub out: PathBuf,
    /// Write rooms, doors and edges to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// A stable, bright colour per room id.
fn room_colour(id: u32) -> [u8; 3] {
    let h = p2x_core::rng::mix_seed(&[id as u64 + 1]);
    [100 + (h & 0x7f) as u8, 100 + ((h >> 8) & 0x7f) as u8, 100 + ((h >> 16) & 0x7f) as u8]
}

/// Segment one map and draw it.
pub fn run_segment(args: &SegmentArgs) -> Result<()> {
    use p2x_core::rooms::graph::RoomGraph;
    use p2x_core::rooms::segment::{segment_rooms, NO_ROOM};
    use p2x_core::Cell;
    use p2x_sim::render::{auto_scale, Picture};

    let world = match args.resolution {
        Some(r) => p2x_sim::load_world(&args.map, r, None)?,
        None => {
            // the file's own resolution: raster formats are reloaded at theirs
            let probe = p2x_sim::load_world(&args.map, 0.2, None)?;
            match probe.format {
                Some(p2x_sim::WorldFormat::Ipa | p2x_sim::WorldFormat::Pgm) => {
                    p2x_sim::load_world(&args.map, 0.05, None)?
                }
                Some(p2x_sim::WorldFormat::RosYaml) if probe.native_m_per_px != 0.2 => {
                    p2x_sim::load_world(&args.map, probe.native_m_per_px, None)?
                }
                _ => probe,
            }
        }
    };
    let res = world.grid.resolution_m();
    let g = &world.grid;
    let t0 = std::time::Instant::now();
    let seg = segment_rooms(g, &SegmentParams::default());
    let graph = RoomGraph::build(g, &seg, &p2x_core::frontier::frontier_cells(g));
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let scale = auto_scale(g, 1200);
    let (w, h) = (g.width() * scale, g.height() * scale);
    let mut pic = Picture { width: w, height: h, rgb: vec![0; (w * h * 3) as usize] };
    let is_door: std::collections::HashSet<usize> = seg.door_cells.iter().map(|&(i, _, _)| i).collect();
    for (i, &c) in g.cells().iter().enumerate() {
        let colour = match (c, seg.room[i]) {
            (Cell::Occupied, _) => [0, 0, 0],
            (Cell::Unknown, _) => [170, 175, 195],
            (Cell::Free, NO_ROOM) => [255, 255, 255],
            (Cell::Free, _) if is_door.contains(&i) => [40, 40, 200],
            (Cell::Free, l) => room_colour(l),
        };
        let p = g.pos(i);
        for dr in 0..scale {
            for dc in 0..scale {
                pic.put((p.row * scale + dr) as i64, (p.col * scale + dc) as i64, colour);
            }
        }
    }
    let px = |c: (f64, f64)| ((c.0 + 0.5) * scale as f64, (c.1 + 0.5) * scale as f64);
    for (a, b, _) in graph.edges() {
        let (p, q) = (px(graph.graph[petgraph_index(a)].centre), px(graph.graph[petgraph_index(b)].centre));
        let steps = ((q.0 - p.0).abs().max((q.1 - p.1).abs()).ceil() as usize).max(1);
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            pic.put((p.0 + (q.0 - p.0) * t) as i64, (p.1 + (q.1 - p.1) * t) as i64, [20, 20, 20]);
        }
    }
    for node in graph.graph.node_weights() {
        let (r, c) = px(node.centre);
        let rad = (scale as i64 * 2).max(3);
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                if dr * dr + dc * dc <= rad * rad {
                    pic.put(r as i64 + dr, c as i64 + dc, [220, 30, 30]);
                }
            }
        }
    }
    pic.save(&args.out)?;
    println!(
        "{}: {} rooms, {} doors, {} edges ({} joined), segmented in {ms:.1} ms at {res} m",
        world.name,
        seg.rooms,
        door_count(&seg),
        graph.edges().len(),
        graph.joined.len()
    );
    println!("picture {}", args.out.display());
    if let Some(path) = &args.json {
        let world_xy = |c: (f64, f64)| {
            let (ox, oy) = g.origin_m();
            (ox + (c.1 + 0.5) * res, oy + (c.0 + 0.5) * res)
        };
        let rooms: Vec<_> = graph
            .graph
            .node_weights()
            .map(|n| serde_json::json!({"id": n.id, "centre_m": world_xy(n.centre), "area_m2": n.area_m2, "cells": n.cells, "closed": n.closed, "has_frontier": n.has_frontier}))
            .collect();
        let mut doors: std::collections::BTreeMap<(u32, u32), (usize, f64, f64)> = Default::default();
        for &(i, a, b) in &seg.door_cells {
            let p = g.pos(i);
            let e = doors.entry((a, b)).or_default();
            e.0 += 1;
            e.1 += p.row as f64;
            e.2 += p.col as f64;
        }
        let doors: Vec<_> = doors
            .iter()
            .map(|(&(a, b), &(n, r, c))| serde_json::json!({"rooms": [a, b], "cells": n, "centre_m": world_xy((r / n as f64, c / n as f64))}))
            .collect();
        let edges: Vec<_> = graph.edges().iter().map(|&(a, b, w)| serde_json::json!({"a": a, "b": b, "weight_m": w, "door": !graph.joined.contains(&(a.min(b), a.max(b)))})).collect();
        let doc = serde_json::json!({"map": args.map.display().to_string(), "resolution_m": res, "rooms": rooms, "doors": doors, "edges": edges});
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn petgraph_index(i: u32) -> petgraph::graph::NodeIndex {
    petgraph::graph::NodeIndex::new(i as usize)
}

fn door_count(seg: &p2x_core::rooms::segment::Segmentation) -> usize {
    seg.door_cells.iter().map(|&(_, a, b)| (a, b)).collect::<std::collections::BTreeSet<_>>().len()
}
