//! The vocabulary every planner shares: the [`Strategy`] trait, what one
//! decision sees ([`Candidates`]) and what the decisions of one pass share
//! ([`PlanContext`]). It sits below both the strategies (`crate::explore`)
//! and the fleet decision (`crate::fleet`), so neither needs the other.

mod candidates;
mod context;

pub use candidates::{in_blacklist, in_discs, retain_outside_discs, BlacklistDisc, Candidates, FrontierParams};
pub use context::{Allotment, PlanContext};

/// An exploration strategy: picks the next goal cluster, or `None` to stop.
pub trait Strategy: Send {
    /// Short name used on the command line and in reports.
    fn name(&self) -> &'static str;
    /// Index into `c.clusters` of the next goal, `None` when there is none.
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize>;
    /// `Some(n)` when the choice depends only on the `n` nearest clusters
    /// by path cost and their order (ties at the same cost kept): decisions
    /// may then give it those alone ([`Candidates::nearest_of`]).
    /// `None` (the default): it looks at every cluster.
    fn nearest_only(&self) -> Option<usize> {
        None
    }
}
