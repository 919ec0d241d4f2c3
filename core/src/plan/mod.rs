//! The vocabulary every planner shares: the [`Strategy`] trait, what one
//! decision sees ([`Candidates`]), what it gives ([`Choice`], with a
//! [`Viewpoint`] plan beyond the frontier) and what the decisions of one
//! pass share ([`PlanContext`]). It sits below both the strategies
//! (`crate::explore`) and the fleet decision (`crate::fleet`), so neither
//! needs the other.

mod candidates;
mod context;

pub use candidates::{in_blacklist, in_discs, retain_outside_discs, BlacklistDisc, Candidates, FrontierParams};
pub use context::{Allotment, PassSpec, PlanContext, NO_OWNER};

use crate::grid::CellPos;

/// A goal anywhere on a strategy's (predicted) map, and how to get there.
#[derive(Debug, Clone, PartialEq)]
pub struct Viewpoint {
    /// The cell to head for (it may still be unknown on the robot's map).
    pub cell: CellPos,
    /// The route on the planning map, the robot's cell first and `cell`
    /// last; an executor steps onto a cell only once its own map shows it
    /// free.
    pub route: Vec<CellPos>,
    /// Linear indices of the cells this viewpoint is for: the plan ends
    /// when every one of them is observed (or `cell` is reached).
    pub targets: Vec<u32>,
}

/// What a strategy decides: the frontier cluster to drive to and, for a
/// strategy that plans beyond the frontier, the viewpoint plan an executor
/// that follows plans takes instead (executors that drive to clusters use
/// `cluster`, the one through which the route leaves the observed map).
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// Index into the candidates' clusters.
    pub cluster: usize,
    /// The plan beyond the frontier, when the strategy makes one.
    pub viewpoint: Option<Viewpoint>,
    /// The strategy's tour as it stands after this decision, the next stop
    /// first (viewpoints for `p2-tour`, cluster representatives for
    /// `tsp`; empty for a strategy that keeps none): what the live views
    /// draw, whether or not executors are handed the viewpoint.
    pub tour: Vec<CellPos>,
}

/// Whether every one of a plan's `targets` (linear indices of `map`) is
/// observed on `map`: the test by which every executor ends a [`Viewpoint`]
/// plan.
pub fn targets_seen(map: &crate::Grid, targets: &[u32]) -> bool {
    targets.iter().all(|&i| map.cells().get(i as usize) != Some(&crate::Cell::Unknown))
}

impl Choice {
    /// A choice of cluster `k` alone.
    pub fn cluster(k: usize) -> Self {
        Self { cluster: k, viewpoint: None, tour: Vec::new() }
    }

    /// This choice with `tour` as its tour.
    pub fn with_tour(self, tour: Vec<CellPos>) -> Self {
        Self { tour, ..self }
    }
}

/// An exploration strategy: picks the next goal cluster, or `None` to stop.
pub trait Strategy: Send {
    /// Short name used on the command line and in reports.
    fn name(&self) -> &'static str;
    /// Index into `c.clusters` of the next goal, `None` when there is none.
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize>;
    /// The next plan: by default the cluster of [`Strategy::choose`];
    /// strategies that plan beyond the frontier add a [`Viewpoint`].
    fn plan(&mut self, c: &Candidates<'_>) -> Option<Choice> {
        self.choose(c).map(Choice::cluster)
    }
    /// `Some(n)` when the choice depends only on the `n` nearest clusters
    /// by path cost and their order (ties at the same cost kept): decisions
    /// may then give it those alone ([`Candidates::nearest_of`]).
    /// `None` (the default): it looks at every cluster.
    fn nearest_only(&self) -> Option<usize> {
        None
    }
}
