//! The oracle (evaluation only): it knows the ground truth, picks LiDAR
//! viewpoints whose footprints cover all reachable free space (greedy set
//! cover on a lattice of candidate cells), orders them by the shortest open
//! tour from the start, and drives that tour, skipping viewpoints whose
//! footprint has already been seen on the way. Its path length is a near
//! lower bound that every real strategy is measured against.

use std::collections::BinaryHeap;
use std::time::Instant;

use p2x_core::nav::{astar, pairwise_costs, path_length_m, reachable_mask, UNREACHABLE};
use p2x_core::tsp::{solve_open_path, CostMatrix, SolverOptions};
use p2x_core::{CellPos, Grid};

use crate::lidar::{Lidar, LidarConfig};
use crate::mission::{blank_like, coverage, targets_seen, MissionResult, Outcome};

/// Oracle settings.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleConfig {
    /// The sensor, as in the missions it is compared with.
    pub lidar: LidarConfig,
    /// Spacing (m) of the lattice of candidate viewpoints.
    pub viewpoint_spacing_m: f64,
    /// Tour solver.
    pub solver: SolverOptions,
}

impl Default for OracleConfig {
    fn default() -> Self {
        Self {
            lidar: LidarConfig::default(),
            viewpoint_spacing_m: 1.0,
            solver: SolverOptions { kicks: 300, kicks_per_node: 0, ..Default::default() },
        }
    }
}

/// Choose viewpoints that together see every reachable free cell; the start
/// is always the first.
pub fn choose_viewpoints(
    truth: &Grid,
    start: CellPos,
    lidar: &Lidar,
    spacing_m: f64,
    reachable: &[bool],
) -> Vec<CellPos> {
    let k = ((spacing_m / truth.resolution_m()).round() as usize).max(1);
    let mut stamp = vec![0u32; truth.len()];
    let mut mark = 0u32;
    let mut footprint = |pos: CellPos, stamp: &mut Vec<u32>| {
        mark += 1;
        let mut v = Vec::new();
        lidar.visible(truth, pos, &mut v, stamp, mark);
        v.retain(|&i| reachable[i as usize]);
        v
    };
    let mut covered = vec![false; truth.len()];
    let mut uncovered = reachable.iter().filter(|&&r| r).count();
    let mut chosen = vec![start];
    for i in footprint(start, &mut stamp) {
        if !covered[i as usize] {
            covered[i as usize] = true;
            uncovered -= 1;
        }
    }
    let lattice: Vec<usize> = (0..truth.len())
        .filter(|&i| {
            reachable[i] && {
                let p = truth.pos(i);
                (p.row as usize).is_multiple_of(k) && (p.col as usize).is_multiple_of(k)
            }
        })
        .collect();
    let mut sets: Vec<(CellPos, Vec<u32>)> =
        lattice.iter().map(|&i| (truth.pos(i), footprint(truth.pos(i), &mut stamp))).collect();
    // Two rounds: the lattice, then any still-uncovered cell as its own candidate.
    for round in 0..2 {
        if uncovered == 0 {
            break;
        }
        if round == 1 {
            sets = (0..truth.len())
                .filter(|&i| reachable[i] && !covered[i])
                .map(|i| (truth.pos(i), footprint(truth.pos(i), &mut stamp)))
                .collect();
        }
        let gain = |s: &[u32], covered: &[bool]| s.iter().filter(|&&i| !covered[i as usize]).count();
        let mut heap: BinaryHeap<(usize, std::cmp::Reverse<usize>)> =
            sets.iter().enumerate().map(|(j, s)| (gain(&s.1, &covered), std::cmp::Reverse(j))).collect();
        while let Some((g, std::cmp::Reverse(j))) = heap.pop() {
            if g == 0 || uncovered == 0 {
                break;
            }
            let fresh = gain(&sets[j].1, &covered);
            if fresh < g {
                heap.push((fresh, std::cmp::Reverse(j)));
                continue;
            }
            chosen.push(sets[j].0);
            for &i in &sets[j].1 {
                if !covered[i as usize] {
                    covered[i as usize] = true;
                    uncovered -= 1;
                }
            }
        }
    }
    chosen
}

/// Run the oracle from `start`.
pub fn run_oracle(truth: &Grid, start: CellPos, config: &OracleConfig) -> MissionResult {
    let t0 = Instant::now();
    let res = truth.resolution_m();
    let lidar = Lidar::new(config.lidar, res);
    let reachable = reachable_mask(truth, start);
    let viewpoints = choose_viewpoints(truth, start, &lidar, config.viewpoint_spacing_m, &reachable);
    let n = viewpoints.len();
    let pair = pairwise_costs(truth, &viewpoints);
    let costs =
        CostMatrix::from_fn(n, |a, b| if pair[a * n + b] == UNREACHABLE { 1e12 } else { pair[a * n + b] as f64 });
    let order = solve_open_path(&costs, 0, &config.solver).order;
    let plan_s = t0.elapsed().as_secs_f64();

    let mut observed = blank_like(truth);
    let mut path = vec![start];
    let mut known = lidar.scan(truth, &mut observed, start);
    let mut curve = crate::mission::ExploredCurve::new(res, start, known);
    let mut stamp = vec![0u32; truth.len()];
    let mut footprint = Vec::new();
    for (mark, &v) in order.iter().skip(1).enumerate() {
        footprint.clear();
        lidar.visible(truth, viewpoints[v], &mut footprint, &mut stamp, mark as u32 + 1);
        footprint.retain(|&i| reachable[i as usize]);
        if targets_seen(&observed, &footprint) {
            continue;
        }
        let here = path[path.len() - 1];
        let Some((leg, _)) = astar(truth, here, viewpoints[v]) else { continue };
        // drive towards the viewpoint until what it would show has been seen
        for &cell in &leg[1..] {
            path.push(cell);
            let seen = lidar.scan(truth, &mut observed, cell);
            known += seen;
            curve.step(cell, known);
            if seen > 0 && targets_seen(&observed, &footprint) {
                break;
            }
        }
    }
    let reachable_cells = reachable.iter().filter(|&&r| r).count();
    MissionResult {
        outcome: Outcome::Complete,
        path_length_m: path_length_m(&path, res),
        coverage: coverage(truth, &observed, &reachable),
        reachable_free_m2: reachable_cells as f64 * res * res,
        decisions: 1,
        plan_times_s: vec![plan_s],
        wall_s: t0.elapsed().as_secs_f64(),
        blacklisted: 0,
        path,
        observed,
        explored_curve: curve.finish(known),
        replans: Default::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{run_mission, MissionConfig};
    use p2x_core::explore::Nearest;

    #[test]
    fn oracle_covers_everything_and_beats_nearest() {
        let truth = Grid::from_ascii(
            "
            ???????????????????????
            ?#####################?
            ?#.........#.........#?
            ?#.........#.........#?
            ?#...................#?
            ?#.........#.........#?
            ?####..######..#######?
            ?#.........#.........#?
            ?#...................#?
            ?#.........#.........#?
            ?#####################?
            ???????????????????????",
            0.2,
        )
        .unwrap();
        let lidar = LidarConfig { range_m: 1.6, rays: 360 };
        let oracle = run_oracle(
            &truth,
            CellPos::new(2, 2),
            &OracleConfig { lidar, viewpoint_spacing_m: 0.4, ..Default::default() },
        );
        assert!(oracle.coverage > 0.999, "{}", oracle.coverage);
        let cfg = MissionConfig { lidar, ..Default::default() };
        let nearest = run_mission(&truth, CellPos::new(2, 2), &mut Nearest, &cfg, &mut |_| {});
        assert!(nearest.coverage > 0.999, "{}", nearest.coverage);
        assert!(oracle.path_length_m <= nearest.path_length_m, "{} vs {}", oracle.path_length_m, nearest.path_length_m);
    }
}
