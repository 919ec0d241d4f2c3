//! Nearest-cluster decisions for a crowd of robots at once.
//!
//! A pass that plans many `nearest` robots one at a time settles a field
//! from each robot until its nearest unclaimed cluster; with hundreds of
//! robots whose goals claim most of the frontier those fields cover much
//! of the map, and robots wait in line for them. [`NearestCrowd`] instead
//! finds every robot's nearest open cluster from one multi-source field
//! over the open clusters' representatives ([`source_field`]) and hands
//! goals out nearest robot first, each goal's claim taken out of the open
//! clusters as it goes. A robot whose answer another goal of the same
//! round may have changed (its cluster was claimed, or a claim cut a
//! cluster into pieces with a new representative that might lie nearer) is
//! left for the next round, on a fresh field; the first robot of a round
//! is always decided, so rounds make progress.
//!
//! Each goal is what [`super::plan_robot_in`] gives `nearest` in the same
//! order of robots: a nearest open cluster by path cost (equally near ones
//! may be chosen otherwise) and a shortest route to it; when no open
//! cluster is reachable, the nearest cluster ignoring claims
//! (`shares_claim`). Goals carry no alternatives.

use std::collections::HashSet;

use super::GoalChoice;
use crate::frontier::clusters::{FrontierCluster, FrontierClusters};
use crate::grid::{CellPos, Grid};
use crate::nav::{cost_to_m, octile, source_field_until, SourceField};
use crate::plan::{in_discs, BlacklistDisc};

/// What a round decided for one robot.
#[derive(Debug, Clone, PartialEq)]
pub enum CrowdDecision {
    /// Go there.
    Goal(GoalChoice),
    /// No cluster is reachable from the robot, claimed or not.
    Done,
    /// Decide it in the next round.
    Later,
}

/// The targets of `clusters` as [`crate::plan::Candidates::nearest_of`]
/// sees them from each free component: a cluster's representative, or
/// for a cluster that straddles components, that of its part in each.
fn targets_of(map: &Grid, components: &[u32], clusters: &[FrontierCluster]) -> Vec<usize> {
    let mut targets = Vec::with_capacity(clusters.len());
    for c in clusters {
        let first = c.cells.first().and_then(|&i| components.get(i));
        if c.cells.iter().all(|&i| components.get(i) == first) {
            targets.push(map.index(c.representative));
            continue;
        }
        let mut seen: Vec<Option<&u32>> = Vec::new();
        for &i in &c.cells {
            let k = components.get(i);
            if !seen.contains(&k) {
                seen.push(k);
                let part: Vec<usize> = c.cells.iter().copied().filter(|&j| components.get(j) == k).collect();
                targets.push(map.index(FrontierCluster::from_cells(map, part).representative));
            }
        }
    }
    targets
}

/// The nearest-cluster decisions of one planning pass
/// ([`NearestCrowd::round`], as many rounds as the pass has time for).
pub struct NearestCrowd<'a> {
    map: &'a Grid,
    components: &'a [u32],
    claim_radius_cells: f64,
    /// Every cluster's targets ignoring claims, and their field: made when
    /// a robot first reaches no open cluster.
    fallback: Option<Fallback>,
}

/// The field to every cluster, claimed or not, settled as far as the
/// robots of `until` (cell indices) that no open cluster reaches.
struct Fallback {
    targets: Vec<usize>,
    field: SourceField,
    until: HashSet<usize>,
}

impl<'a> NearestCrowd<'a> {
    /// Decisions on `map`, whose free cells `components` labels
    /// ([`crate::nav::free_components`]); each goal claims the frontier
    /// within `claim_radius_cells` of its target.
    pub fn new(map: &'a Grid, components: &'a [u32], claim_radius_cells: f64) -> Self {
        Self { map, components, claim_radius_cells, fallback: None }
    }

    /// Decide the robots at `robots` (all on free cells) from the clusters
    /// of `open` (the frontier less the blacklist and every goal's claim),
    /// leaving each goal's claim out of `open`. `unclaimed` gives the
    /// clusters less the blacklist alone (called at most once a pass).
    /// One decision per robot (its index in `robots`), in the order the
    /// round took them: nearest robot first.
    pub fn round(
        &mut self,
        open: &mut FrontierClusters,
        unclaimed: impl FnOnce() -> Vec<FrontierCluster>,
        robots: &[CellPos],
    ) -> Vec<(usize, CrowdDecision)> {
        let map = self.map;
        let targets = targets_of(map, self.components, &open.all());
        // the field ends at the robots (those a target can reach)
        let field = source_field_until(map, &targets, &self.reached_by(&targets, robots.iter().map(|&p| map.index(p))));
        let at_start: HashSet<usize> = targets.iter().copied().collect();
        let mut alive = at_start.clone();
        // targets of clusters a claim cut this round, which the field lacks
        let mut fresh: Vec<CellPos> = Vec::new();
        let mut order: Vec<(u32, usize)> = robots
            .iter()
            .enumerate()
            .map(|(k, &p)| (field.nearest(map.index(p)).map_or(u32::MAX, |(_, c)| c), k))
            .collect();
        order.sort_unstable();
        let mut out = Vec::with_capacity(robots.len());
        let mut unclaimed = Some(unclaimed);
        for (cost, k) in order {
            let at = robots[k];
            let choice = match field.nearest(map.index(at)) {
                Some((t, _)) => {
                    let stale = !alive.contains(&targets[t]) || fresh.iter().any(|&n| octile(at, n) <= cost);
                    if stale {
                        out.push((k, CrowdDecision::Later));
                        continue;
                    }
                    self.goal(&field, at, cost, false)
                }
                None => {
                    let i = map.index(at);
                    if self.fallback.as_ref().is_none_or(|f| !f.until.contains(&i)) {
                        // every robot of this round that no open target reaches
                        let mut until: HashSet<usize> =
                            robots.iter().map(|&p| map.index(p)).filter(|&j| field.nearest(j).is_none()).collect();
                        let targets = match self.fallback.take() {
                            Some(f) => {
                                until.extend(f.until);
                                f.targets
                            }
                            None => {
                                targets_of(map, self.components, &unclaimed.take().map(|f| f()).unwrap_or_default())
                            }
                        };
                        let field =
                            source_field_until(map, &targets, &self.reached_by(&targets, until.iter().copied()));
                        self.fallback = Some(Fallback { targets, field, until });
                    }
                    let fallback = self.fallback.as_ref().map(|f| &f.field);
                    let near = fallback.and_then(|f| f.nearest(map.index(at)).map(|(_, c)| (f, c)));
                    near.and_then(|(f, c)| self.goal(f, at, c, true))
                }
            };
            let Some(choice) = choice else {
                out.push((k, CrowdDecision::Done));
                continue;
            };
            let disc = BlacklistDisc { centre: choice.target, radius_cells: self.claim_radius_cells };
            let (gone, made) = open.leave_out_changed(map, &in_discs(map, open.frontier(), &[disc]));
            for t in targets_of(map, self.components, &gone) {
                alive.remove(&t);
            }
            for t in targets_of(map, self.components, &made) {
                alive.insert(t);
                if !at_start.contains(&t) {
                    fresh.push(map.pos(t));
                }
            }
            out.push((k, CrowdDecision::Goal(choice)));
        }
        out
    }

    /// Those of `cells` whose free component holds one of `targets`:
    /// where a field from the targets may end (it never reaches the others).
    fn reached_by(&self, targets: &[usize], cells: impl IntoIterator<Item = usize>) -> Vec<usize> {
        let with_target: HashSet<u32> = targets.iter().filter_map(|&t| self.components.get(t).copied()).collect();
        cells.into_iter().filter(|&i| self.components.get(i).is_some_and(|k| with_target.contains(k))).collect()
    }

    /// The goal at the end of `at`'s route down `field`, `cost` away.
    fn goal(&self, field: &SourceField, at: CellPos, cost: u32, shares_claim: bool) -> Option<GoalChoice> {
        let route = field.route_from(self.map, at)?;
        Some(GoalChoice {
            target: *route.last()?,
            cost_m: cost_to_m(cost, self.map.resolution_m()),
            route,
            alternatives: Vec::new(),
            shares_claim,
            viewpoint: None,
            tour: Vec::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontier::frontier_cells;
    use crate::grid::Cell;
    use crate::nav::free_components;
    use crate::plan::Candidates;

    /// The nearest clusters' cost from `at` over `clusters`, and their targets.
    fn nearest(
        map: &Grid,
        components: &[u32],
        clusters: Vec<FrontierCluster>,
        at: CellPos,
    ) -> Option<(u32, Vec<CellPos>)> {
        let cand = Candidates::nearest_of(map, clusters, at, 0, components, 1);
        let best = cand.robot_cost.iter().copied().min()?;
        let at_best = (0..cand.clusters.len()).filter(|&k| cand.robot_cost[k] == best);
        Some((best, at_best.map(|k| cand.clusters[k].representative).collect()))
    }

    #[test]
    fn two_robots_in_one_corridor_take_its_two_ends() {
        let map = Grid::from_ascii(
            "
            ##############################
            ?............................?
            ?............................?
            ##############################",
            0.2,
        )
        .unwrap();
        let frontier = frontier_cells(&map);
        let mut open = FrontierClusters::new(&map, &frontier, 3, 0);
        let (components, _) = free_components(&map);
        let mut crowd = NearestCrowd::new(&map, &components, 10.0);
        let robots = [CellPos::new(1, 5), CellPos::new(2, 8)];
        let first = crowd.round(&mut open, Vec::new, &robots);
        let goal = |d: &CrowdDecision| match d {
            CrowdDecision::Goal(g) => g.target.col,
            other => panic!("{other:?}"),
        };
        assert_eq!(first[0].0, 0, "the robot nearer the left end is decided first");
        assert_eq!(goal(&first[0].1), 1, "and goes there");
        assert_eq!(first[1], (1, CrowdDecision::Later), "the other's nearest end was just claimed");
        let second = crowd.round(&mut open, Vec::new, &robots[1..]);
        assert_eq!(goal(&second[0].1), 28, "the other end is left for the other robot");
    }

    proptest::proptest! {
        /// Replayed one robot at a time in the order the rounds decided
        /// them, with the same claims, every goal is at the least path cost
        /// of a nearest open cluster (of every cluster, ignoring claims,
        /// where none is open), its route that long, and a robot is done
        /// only where no cluster is reachable.
        #[test]
        fn every_goal_is_a_nearest_open_cluster_at_its_turn(
            seed in 0u64..100_000, w in 4u32..40, h in 4u32..40, robots in 1usize..12, radius in 0u32..12,
        ) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let kinds = [Cell::Unknown, Cell::Free, Cell::Free, Cell::Free, Cell::Free, Cell::Occupied];
            let cells: Vec<Cell> = (0..w * h).map(|_| kinds[rng.below(6) as usize]).collect();
            let map = Grid::from_cells(w, h, 0.2, cells).unwrap();
            let free: Vec<usize> = (0..map.len()).filter(|&i| map.cells()[i] == Cell::Free).collect();
            proptest::prop_assume!(!free.is_empty());
            let at: Vec<CellPos> = (0..robots).map(|_| map.pos(free[rng.below(free.len() as u64) as usize])).collect();
            let frontier = frontier_cells(&map);
            let (components, _) = free_components(&map);
            let all = FrontierClusters::new(&map, &frontier, 3, 6);
            let (mut open, mut replay) = (all.clone(), all.clone());
            let mut crowd = NearestCrowd::new(&map, &components, f64::from(radius));
            let mut waiting: Vec<usize> = (0..robots).collect();
            let mut rounds = 0;
            while !waiting.is_empty() {
                rounds += 1;
                proptest::prop_assert!(rounds <= robots, "a round decided nobody");
                let here: Vec<CellPos> = waiting.iter().map(|&k| at[k]).collect();
                let decided = crowd.round(&mut open, || all.all(), &here);
                proptest::prop_assert_eq!(decided.len(), here.len());
                let mut later = Vec::new();
                for (j, d) in decided {
                    let k = waiting[j];
                    let g = match d {
                        CrowdDecision::Later => {
                            later.push(k);
                            continue;
                        }
                        CrowdDecision::Done => {
                            proptest::prop_assert!(nearest(&map, &components, all.all(), at[k]).is_none());
                            continue;
                        }
                        CrowdDecision::Goal(g) => g,
                    };
                    let pool = if g.shares_claim { all.all() } else { replay.all() };
                    let (cost, targets) = nearest(&map, &components, pool, at[k]).expect("a goal where none is reachable");
                    proptest::prop_assert!((g.cost_m - cost_to_m(cost, 0.2)).abs() < 1e-9, "robot {} cost", k);
                    proptest::prop_assert!(targets.contains(&g.target), "robot {}: {:?} not in {:?}", k, g.target, targets);
                    if g.shares_claim {
                        proptest::prop_assert!(nearest(&map, &components, replay.all(), at[k]).is_none());
                    }
                    proptest::prop_assert_eq!(g.route.first().copied(), Some(at[k]));
                    proptest::prop_assert_eq!(g.route.last().copied(), Some(g.target));
                    let disc = BlacklistDisc { centre: g.target, radius_cells: f64::from(radius) };
                    replay.leave_out(&map, &in_discs(&map, replay.frontier(), &[disc]));
                }
                waiting = later;
            }
        }
    }
}
