//! The coordinator's segmentation worker (`cargo bench -p p2x-daemon --bench
//! rooms`): one request after each revealed block, as a [`RoomSegmenter`]
//! serves it (the blocks merged since, its copy and segmentation kept up to
//! date) against the baseline of a copy of the whole map segmented from
//! scratch (what the worker did before), both with the room graph, on
//! generated buildings revealed a 64-cell block at a time within a square
//! of at most 1000 cells (200 m) around the centre, as a fleet that
//! starts together explores. Reports ms per request and the ratio.

use std::hint::black_box;
use std::time::Instant;

use p2x_core::rng::SplitMix64;
use p2x_core::rooms::segment::{segment_rooms, SegmentParams};
use p2x_core::{Cell, CellPos, Grid};
use p2x_daemon::coord::{BlockCells, MapUpdate, ObservedRooms, RoomSegmenter, SegmentRequest};
use p2x_sim::generate::{generate_building, BuildingParams};

/// Requests measured per building.
const REQUESTS: usize = 60;

fn main() {
    println!("{:<14} {:>11} {:>14} {:>16} {:>8}", "building", "cells", "full ms/req", "blocks ms/req", "ratio");
    for preset in ["office", "large-office", "campus"] {
        let Some(params) = BuildingParams::preset(preset) else { continue };
        let truth = generate_building(&params, 7);
        let (w, h) = (truth.width(), truth.height());
        let Ok(mut seen) = Grid::filled(w, h, truth.resolution_m(), Cell::Unknown) else { continue };
        let mut worker = RoomSegmenter::default();
        worker.segment(SegmentRequest { update: MapUpdate::Whole(seen.clone()), frontier: vec![] });
        let mut rng = SplitMix64::new(1);
        let (side_h, side_w) = (h.min(1000), w.min(1000));
        let (mut full_s, mut blocks_s) = (0.0, 0.0);
        for _ in 0..REQUESTS {
            let r0 = rng.below(u64::from(side_h)) as u32 + (h - side_h) / 2;
            let c0 = rng.below(u64::from(side_w)) as u32 + (w - side_w) / 2;
            let (bh, bw) = ((r0 + 64).min(h) - r0, (c0 + 64).min(w) - c0);
            for r in r0..r0 + bh {
                for c in c0..c0 + bw {
                    let p = CellPos::new(r, c);
                    seen.set(p, truth.get(p).unwrap_or(Cell::Unknown));
                }
            }
            let t = Instant::now();
            let copy = seen.clone();
            let seg = segment_rooms(&copy, &SegmentParams::default());
            let full = black_box(ObservedRooms::of(&copy, &seg, &[]));
            full_s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let update = MapUpdate::Blocks(vec![BlockCells::of(&seen, (r0, c0, bw, bh))]);
            let kept = black_box(worker.segment(SegmentRequest { update, frontier: vec![] }));
            blocks_s += t.elapsed().as_secs_f64();
            assert_eq!(full.room, kept.room, "{preset}: the kept rooms equal a full segmentation");
        }
        let (full_ms, blocks_ms) = (full_s * 1e3 / REQUESTS as f64, blocks_s * 1e3 / REQUESTS as f64);
        println!("{preset:<14} {:>11} {full_ms:>14.1} {blocks_ms:>16.1} {:>8.2}", w * h, blocks_ms / full_ms);
    }
}
