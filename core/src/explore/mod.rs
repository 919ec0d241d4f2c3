//! The exploration strategies, each behind [`crate::plan::Strategy`], and
//! the registry that builds them by name.
//!
//! - [`Nearest`] and [`Nbv`] (`basic`), the frontier tour [`FrontierTsp`]
//!   (`frontier_tsp`);
//! - on rooms: [`P2Observed`] and its [`RoomGuidance`] (`p2`);
//! - on the predicted floor plan: [`P2`] and [`Prebased`] (`predicted`) and
//!   the predictive tour [`P2Tour`] (`tour`) over its viewpoint cover
//!   (`cover`).

pub mod basic;
pub mod cover;
pub mod frontier_tsp;
pub mod on_the_way;
pub mod p2;
pub mod predicted;
pub mod registry;
pub mod tour;

pub use basic::{Nbv, Nearest, UnknownCounter};
pub use frontier_tsp::{cluster_cost_matrix, warm_tour, FrontierTsp, WARM_REACH_M};
pub use p2::{Guided, P2Observed, RoomGuidance};
pub use predicted::{predicted_gain_grid, Prebased, P2};
pub use tour::P2Tour;
