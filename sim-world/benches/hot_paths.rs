//! Hot-path benchmark (`cargo bench -p p2x-sim`): ray casting, the Dijkstra
//! distance field, frontier extraction and one `tsp` planning decision on the
//! largest dev scene, and the pair-cost cache after four robots' worth of
//! the map revealed, each reported in µs and as a ratio to baselines measured
//! in the same run (one linear pass over the grid; a binary-heap Dijkstra;
//! the pair costs searched from scratch).

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use p2x_core::explore::{FrontierTsp, Nearest};
use p2x_core::nav::paircost::PathCostCache;
use p2x_core::nav::{distance_field, distance_field_nearest, source_field, COST_DIAGONAL, COST_STRAIGHT};
use p2x_core::plan::{Candidates, FrontierParams, Strategy};
use p2x_core::rng::SplitMix64;
use p2x_core::{Cell, CellPos, Grid};
use p2x_sim::generate::{generate_building, BuildingParams};
use p2x_sim::lidar::{Lidar, LidarConfig};
use p2x_sim::mission::{run_mission, MissionConfig};

/// Median time (µs) of `reps` runs of `f`.
fn time_us(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The textbook Dijkstra with a binary heap, same moves as `p2x_core::nav`.
fn heap_dijkstra(grid: &Grid, source: CellPos) -> Vec<u32> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let cells = grid.cells();
    let free = |r: i64, c: i64| r >= 0 && c >= 0 && r < h && c < w && cells[(r * w + c) as usize] == Cell::Free;
    let mut cost = vec![u32::MAX; cells.len()];
    let mut heap = BinaryHeap::new();
    let s = grid.index(source);
    cost[s] = 0;
    heap.push(Reverse((0u32, s)));
    while let Some(Reverse((d, i))) = heap.pop() {
        if d > cost[i] {
            continue;
        }
        let (r, c) = ((i as i64) / w, (i as i64) % w);
        for (dr, dc) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
            let diagonal = dr != 0 && dc != 0;
            if !free(r + dr, c + dc) || (diagonal && !(free(r + dr, c) && free(r, c + dc))) {
                continue;
            }
            let j = ((r + dr) * w + c + dc) as usize;
            let nd = d + if diagonal { COST_DIAGONAL } else { COST_STRAIGHT };
            if nd < cost[j] {
                cost[j] = nd;
                heap.push(Reverse((nd, j)));
            }
        }
    }
    cost
}

fn main() {
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/p2explore_kth/cluttered/0510045925_40_tmp_Sun_Feb_19_22-35-26_2012.png");
    let world = match p2x_sim::load_world(&scene, 0.2, None) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("{e}; using the generated office building instead");
            let params = BuildingParams::preset("office").unwrap_or_else(|| BuildingParams::sized(60.0, 40.0));
            p2x_sim::World::from_grid("office-seed7", generate_building(&params, 7))
        }
    };
    let Some(start) = p2x_sim::bench::random_start(&world, 1) else {
        eprintln!("no free start cell");
        return;
    };
    let (name, truth) = (world.name, world.grid);
    println!("scene {name}: {}x{} cells, {} free", truth.width(), truth.height(), truth.count(Cell::Free));

    // a half-explored map: replay the first half of a nearest-frontier mission
    let lidar = Lidar::new(LidarConfig::default(), truth.resolution_m());
    let full = run_mission(&truth, start, &mut Nearest, &MissionConfig::default(), &mut |_| {});
    let mut half = p2x_sim::mission::blank_like(&truth);
    let midway = &full.path[..full.path.len() / 2];
    for &p in midway {
        lidar.scan(&truth, &mut half, p);
    }
    let robot = midway[midway.len() - 1];

    let baseline_pass = time_us(50, || {
        black_box(black_box(&truth).cells().iter().filter(|&&c| c == Cell::Free).count());
    });
    let free: Vec<usize> = truth.cells().iter().enumerate().filter(|(_, &c)| c == Cell::Free).map(|(i, _)| i).collect();
    let mut rng = SplitMix64::new(3);
    let probes: Vec<CellPos> = (0..200).map(|_| truth.pos(free[rng.below(free.len() as u64) as usize])).collect();
    let mut scratch = half.clone();
    let mut k = 0;
    let scan = time_us(2000, || {
        k = (k + 1) % probes.len();
        black_box(lidar.scan(&truth, &mut scratch, probes[k]));
    });
    let bucket = time_us(20, || {
        black_box(distance_field(&truth, start, &[]));
    });
    // a fleet's decision: its nearest of many frontier representatives, here
    // all of them (so it settles the whole map, as the full field does)
    let targets: Vec<usize> = (0..400).map(|_| free[rng.below(free.len() as u64) as usize]).collect();
    let nearest = time_us(20, || {
        black_box(distance_field_nearest(&truth, start, &targets, targets.len()));
    });
    // a crowd's round: one field from all 400, each cell's nearest of them
    let crowd = time_us(20, || {
        black_box(source_field(&truth, &targets));
    });
    let heap = time_us(20, || {
        black_box(heap_dijkstra(&truth, start));
    });
    let params = FrontierParams::default();
    let prepare = time_us(20, || {
        black_box(Candidates::prepare(&half, robot, &[], &params, 1));
    });
    let cand = Candidates::prepare(&half, robot, &[], &params, 1);
    let tsp = time_us(5, || {
        black_box(FrontierTsp::default().choose(&cand));
    });
    // pair costs between 100 known cells once four places of the map (as
    // four robots apart reveal it) turn from unknown to what they are: a
    // kept cache refreshed (the pairs a new place may have shortened
    // searched again), against the same costs searched from scratch
    let known: Vec<usize> = half.cells().iter().enumerate().filter(|(_, &c)| c == Cell::Free).map(|(i, _)| i).collect();
    let cells: Vec<CellPos> = (0..100).map(|_| half.pos(known[rng.below(known.len() as u64) as usize])).collect();
    let mut before = half.clone();
    for _ in 0..4 {
        let centre = half.pos(known[rng.below(known.len() as u64) as usize]);
        for r in centre.row.saturating_sub(15)..(centre.row + 15).min(half.height()) {
            for c in centre.col.saturating_sub(15)..(centre.col + 15).min(half.width()) {
                let p = CellPos::new(r, c);
                if !cells.contains(&p) {
                    before.set(p, Cell::Unknown);
                }
            }
        }
    }
    let mut warm = PathCostCache::default();
    warm.refresh(&before, None);
    black_box(warm.pairwise(&before, &cells));
    let scratch_pairs = time_us(5, || {
        black_box(PathCostCache::default().pairwise(&half, &cells));
    });
    let kept_pairs = time_us(5, || {
        let mut cache = warm.clone();
        cache.refresh(&half, None);
        black_box(cache.pairwise(&half, &cells));
    });
    println!("{} frontier clusters on the half-explored map", cand.clusters.len());
    println!("{:<44} {:>12} {:>14}", "operation", "median µs", "x baseline");
    let row = |what: &str, us: f64, base: f64, base_name: &str| {
        println!("{what:<44} {us:>12.1} {:>10.2} ({base_name})", us / base)
    };
    row("baseline: one pass over the grid", baseline_pass, baseline_pass, "pass");
    row("lidar scan (360 rays, 12 m)", scan, baseline_pass, "pass");
    row("baseline: binary-heap Dijkstra, full map", heap, baseline_pass, "pass");
    row("bucket-queue Dijkstra field, full map", bucket, heap, "heap Dijkstra");
    row("field to the nearest 400 of 400 targets", nearest, bucket, "bucket field");
    row("field from 400 sources, each cell's nearest", crowd, bucket, "bucket field");
    row("frontiers + clusters + robot field", prepare, baseline_pass, "pass");
    row("tsp decision (costs + open tour)", tsp, baseline_pass, "pass");
    row("baseline: 100 cells' pair costs from scratch", scratch_pairs, baseline_pass, "pass");
    row("the same kept, four places revealed", kept_pairs, scratch_pairs, "from scratch");
}
