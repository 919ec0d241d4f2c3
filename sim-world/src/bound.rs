//! A lower bound on any fleet's makespan (evaluation only): a reachable
//! free cell is seen only once some robot has driven to a cell whose scan
//! sees it, so no fleet released at `starts` can see it before the nearest
//! such cell's path cost from the nearest start. The bound on seeing a
//! share of the floor is that cost's quantile over the reachable cells;
//! on seeing all of it, the largest. It knows nothing of how the work is
//! divided, so it binds where the floor is long rather than large: past it
//! no number of robots helps.

use p2x_core::nav::{cost_to_m, reachable_mask, source_field, COST_DIAGONAL, COST_STRAIGHT};
use p2x_core::{Cell, CellPos, Grid};

use crate::lidar::Lidar;

/// When each reachable free cell can first be seen.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachBound {
    /// The least path (m) from the nearest start at which a scan sees it,
    /// one per reachable free cell, ascending.
    seen_at_m: Vec<f64>,
}

impl ReachBound {
    /// The bound for `truth`, robots released at `starts` (free cells; the
    /// reachable floor is what the first of them reaches, as the missions
    /// count it), scanning with `lidar`.
    pub fn new(truth: &Grid, starts: &[CellPos], lidar: &Lidar) -> Self {
        let Some(&first) = starts.first() else { return Self { seen_at_m: Vec::new() } };
        let reachable = reachable_mask(truth, first);
        let sources: Vec<usize> =
            starts.iter().filter(|&&s| truth.get(s) == Some(Cell::Free)).map(|&s| truth.index(s)).collect();
        let field = source_field(truth, &sources);
        // every cell a robot may stand on, nearest first
        let mut stands: Vec<(u32, usize)> =
            (0..truth.len()).filter_map(|i| field.nearest(i).map(|(_, cost)| (cost, i))).collect();
        stands.sort_unstable();
        // integer costs price a diagonal step a little above √2; dividing by
        // that excess keeps every bound at or below the metres driven
        let diagonal_excess = f64::from(COST_DIAGONAL) / (f64::from(COST_STRAIGHT) * std::f64::consts::SQRT_2);
        let mut left = reachable.iter().filter(|&&r| r).count();
        let mut seen_at = vec![f64::INFINITY; truth.len()];
        let mut stamp = vec![0u32; truth.len()];
        let mut visible = Vec::new();
        for (k, &(cost, i)) in stands.iter().enumerate() {
            if left == 0 {
                break;
            }
            visible.clear();
            lidar.visible(truth, truth.pos(i), &mut visible, &mut stamp, k as u32 + 1);
            let at_m = cost_to_m(cost, truth.resolution_m()) / diagonal_excess;
            for &c in &visible {
                let c = c as usize;
                if reachable[c] && seen_at[c].is_infinite() {
                    seen_at[c] = at_m;
                    left -= 1;
                }
            }
        }
        let mut seen_at_m: Vec<f64> = seen_at.into_iter().zip(&reachable).filter(|(_, &r)| r).map(|(s, _)| s).collect();
        seen_at_m.sort_unstable_by(f64::total_cmp);
        Self { seen_at_m }
    }

    /// The least makespan (m) at which a share (0–1] of the reachable free
    /// cells can have been seen; 0 for an empty floor, infinite for a share
    /// of cells no scan sees.
    pub fn to_see_m(&self, share: f64) -> f64 {
        let n = self.seen_at_m.len();
        if n == 0 {
            return 0.0;
        }
        let need = ((share.clamp(0.0, 1.0) * n as f64).ceil() as usize).clamp(1, n);
        self.seen_at_m[need - 1]
    }

    /// The least makespan (m) at which the whole reachable floor can have
    /// been seen.
    pub fn to_see_all_m(&self) -> f64 {
        self.to_see_m(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::LidarConfig;

    fn lidar(range_m: f64) -> Lidar {
        Lidar::new(LidarConfig { range_m, rays: 360 }, 1.0)
    }

    #[test]
    fn a_corridor_is_seen_to_its_end_a_range_before_it() {
        // 1 m cells, a 3 m LiDAR: the far end (col 20) is seen from col 17
        let truth = Grid::from_ascii(
            "
            ######################
            #....................#
            ######################",
            1.0,
        )
        .unwrap();
        let bound = ReachBound::new(&truth, &[CellPos::new(1, 1)], &lidar(3.0));
        assert!((bound.to_see_all_m() - 16.0).abs() < 1e-3, "{bound:?}");
        // two robots released side by side see it no sooner
        let two = ReachBound::new(&truth, &[CellPos::new(1, 1), CellPos::new(1, 2)], &lidar(3.0));
        assert!((two.to_see_all_m() - 15.0).abs() < 1e-3, "{two:?}");
        // half of it (cols 1–10) once col 7 is reached, 6 m on
        assert!((bound.to_see_m(0.5) - 6.0).abs() < 1e-3, "{bound:?}");
        // and a robot that drives down it meets the bound, within a cell
        let cfg =
            crate::mission::MissionConfig { lidar: LidarConfig { range_m: 3.0, rays: 360 }, ..Default::default() };
        let r =
            crate::mission::run_mission(&truth, CellPos::new(1, 1), &mut p2x_core::explore::Nearest, &cfg, &mut |_| {});
        assert!(r.coverage > 0.999);
        assert!((16.0..=17.0).contains(&r.path_length_m), "{} m", r.path_length_m);
    }

    #[test]
    fn a_wall_makes_a_robot_drive_round_it() {
        // the room behind the wall is seen only through its door at the
        // bottom: the robot drives down, not through
        let truth = Grid::from_ascii(
            "
            #########
            #...#...#
            #...#...#
            #...#...#
            #.......#
            #########",
            1.0,
        )
        .unwrap();
        let bound = ReachBound::new(&truth, &[CellPos::new(1, 1)], &lidar(20.0));
        // (1,5), behind the wall's top, is first seen straight up from
        // (4,5): two diagonal steps and three straight ones, no corner cut
        // past the wall's foot at (3,4)
        let expected_m = 2.0 * std::f64::consts::SQRT_2 + 3.0;
        assert!((bound.to_see_all_m() - expected_m).abs() < 1e-3, "{bound:?}");
        assert!(bound.to_see_all_m() <= expected_m, "{bound:?}");
        // without the wall the start's scan sees it all
        let open = Grid::from_ascii(&truth.to_ascii().replace('#', "."), 1.0).unwrap();
        assert_eq!(ReachBound::new(&open, &[CellPos::new(1, 1)], &lidar(20.0)).to_see_all_m(), 0.0);
        // a share is seen no later than all of it
        assert!(bound.to_see_m(0.5) <= bound.to_see_all_m());
    }

    #[test]
    fn no_robot_or_fleet_sees_a_floor_on_less_than_its_bound() {
        use crate::fleet::{run_fleet, spread_starts, FleetRules};
        use crate::generate::{generate_building, BuildingParams};
        use crate::mission::{run_mission, MissionConfig, Outcome};
        use p2x_core::explore::{FrontierTsp, Nearest};
        use p2x_core::plan::Strategy;
        let config = LidarConfig { range_m: 4.0, rays: 360 };
        let cfg = MissionConfig { lidar: config, ..Default::default() };
        for seed in 1..=3 {
            let truth = generate_building(&BuildingParams::sized(24.0, 16.0), seed);
            let lidar = Lidar::new(config, truth.resolution_m());
            let free = (0..truth.len()).map(|i| truth.pos(i)).filter(|&p| truth.get(p) == Some(Cell::Free));
            let start = free.clone().nth(truth.count(Cell::Free) / 2).unwrap();
            let bound = ReachBound::new(&truth, &[start], &lidar);
            assert!(
                bound.to_see_all_m() > 4.0,
                "seed {seed}: a floor longer than the LiDAR's range: {}",
                bound.to_see_all_m()
            );
            let strategies: [Box<dyn Strategy>; 2] = [Box::new(FrontierTsp::default()), Box::new(Nearest)];
            for mut s in strategies {
                let r = run_mission(&truth, start, s.as_mut(), &cfg, &mut |_| {});
                assert_eq!(r.outcome, Outcome::Complete);
                assert!(r.coverage > 0.999, "seed {seed}: {}", r.coverage);
                let at_m = bound.to_see_all_m();
                assert!(
                    r.path_length_m >= at_m,
                    "seed {seed} {}: {} m driven, bound {at_m} m",
                    s.name(),
                    r.path_length_m
                );
            }
            let starts = spread_starts(&truth, start, 3);
            let fleet_bound = ReachBound::new(&truth, &starts, &lidar).to_see_all_m();
            let mut fleet: Vec<Box<dyn Strategy>> = (0..3).map(|_| Box::new(FrontierTsp::default()) as _).collect();
            let r = run_fleet(&truth, &starts, &mut fleet, &cfg, &FleetRules::claims(2.0), None);
            assert!(r.coverage > 0.999, "seed {seed}: {}", r.coverage);
            assert!(r.makespan_m >= fleet_bound, "seed {seed}: makespan {} m, bound {fleet_bound} m", r.makespan_m);
        }
    }

    #[test]
    fn an_empty_fleet_or_floor_has_a_zero_bound() {
        let truth = Grid::from_ascii("...", 1.0).unwrap();
        assert_eq!(ReachBound::new(&truth, &[], &lidar(3.0)).to_see_all_m(), 0.0);
    }
}
