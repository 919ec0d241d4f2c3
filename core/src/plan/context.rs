//! What the decisions of one planning pass share ([`PlanContext`]), and one
//! robot's share of a room allocation ([`Allotment`]).

use crate::frontier::clusters::FrontierClusters;
use crate::grid::Grid;
use crate::nav::paircost::PathCostCache;
use crate::rooms::segment::{SegmentParams, NO_ROOM};
use crate::rooms::shared::SharedRooms;

/// What a planning pass predicts for a strategy (`StrategyKind::pass_spec`
/// in `crate::explore`, [`crate::fleet::SharedPass::predict`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PassSpec {
    /// Segment the prediction into rooms with these (`p2`).
    pub rooms: Option<SegmentParams>,
    /// Predict the whole floor (`Prediction::predict_floor`, `p2-tour`),
    /// else the windows around the frontier clusters.
    pub whole_floor: bool,
}

/// What the decisions made on one map can share (a coordinator cycle).
#[derive(Debug, Default, Clone, Copy)]
pub struct PlanContext<'a> {
    /// The map's frontier cells, ascending, as `frontier_cells_with(map,
    /// params.frontier.ignore_wall_holes)` (e.g. from a
    /// [`crate::frontier::FrontierSet`] kept with the map), so no decision
    /// scans the whole map.
    pub frontier: Option<&'a [usize]>,
    /// Path costs between frontier representatives that earlier decisions
    /// on this map have found.
    pub costs: Option<&'a PathCostCache>,
    /// The predicted map of this pass ([`crate::fleet::SharedPass`]: one prediction
    /// around every frontier cluster, for every robot); strategies that
    /// plan on a prediction use it instead of predicting themselves.
    pub predicted: Option<&'a Grid>,
    /// Each cell's P(occupied) on `predicted` as a byte
    /// ([`crate::predict::PredictedMap::wall_p`]).
    pub predicted_walls: Option<&'a [u8]>,
    /// The rooms of `predicted` (one segmentation and one room graph for
    /// every robot), for `p2`.
    pub rooms: Option<&'a SharedRooms>,
    /// The free cells' connected components of the map
    /// ([`crate::nav::free_components`]), for strategies that look at the
    /// nearest clusters only ([`super::Strategy::nearest_only`]): with them a
    /// decision reads reachability from the labels and settles its
    /// distance field only as far as those clusters.
    pub components: Option<&'a [u32]>,
    /// The clusters of `frontier` ([`FrontierClusters`], found once for
    /// the pass with `params.frontier`'s link and extent): each decision
    /// clusters again only the groups its claims touch.
    pub clusters: Option<&'a FrontierClusters>,
    /// `clusters` with exactly this decision's claims (the discs of
    /// `claim_radius_m` around the goals it is given as claimed) and its
    /// blacklist left out ([`FrontierClusters::leave_out`]), kept by a
    /// pass as it hands out goals: the decision then clusters nothing.
    pub claimed: Option<&'a FrontierClusters>,
    /// This robot's rooms from the pass's room allocation, or its clusters
    /// from the pass's tour split ([`crate::fleet::allocate`]): frontiers
    /// in other robots' rooms (clusters) are left out of its candidates,
    /// and taken back, as claims are, when its own leave it nothing.
    /// Unlike the rest, it is one robot's.
    pub allotted: Option<Allotment<'a>>,
}

/// One robot's share of the pass's division of the work.
#[derive(Debug, Clone, Copy)]
pub enum Allotment<'a> {
    /// A room allocation ([`crate::fleet::allocate::allocate_pass`]).
    Rooms {
        /// Room of every cell of the map planned on (`NO_ROOM` outside rooms).
        room_of_cell: &'a [u32],
        /// The robot's rooms.
        rooms: &'a [u32],
    },
    /// A split of the frontier clusters into tours
    /// ([`crate::fleet::allocate::split_clusters`]).
    Clusters {
        /// The frontier cells of the robot's clusters, ascending.
        mine: &'a [usize],
        /// The frontier cells of every robot's clusters, ascending.
        split: &'a [usize],
    },
    /// A split of the pass's viewpoint cover of the predicted floor into
    /// tours ([`crate::fleet::viewpoints::split_viewpoints`]): the robot
    /// covers the targets its tour sees, and every frontier stays a
    /// candidate.
    Targets {
        /// The robot whose tour sees each cell of the map first
        /// ([`NO_OWNER`]: none, or not a target).
        owner: &'a [u8],
        /// This robot's number in `owner`.
        me: u8,
    },
}

/// [`Allotment::Targets`]'s owner of cells no robot's tour sees.
pub const NO_OWNER: u8 = u8::MAX;

impl Allotment<'_> {
    /// Whether the frontier cell `i` is the robot's: in one of its rooms
    /// (clusters), or in none of anyone's.
    pub fn allows(&self, i: usize) -> bool {
        match *self {
            Self::Rooms { room_of_cell, rooms } => match room_of_cell.get(i) {
                Some(&room) if room != NO_ROOM => rooms.contains(&room),
                _ => true,
            },
            Self::Clusters { mine, split } => mine.binary_search(&i).is_ok() || split.binary_search(&i).is_err(),
            Self::Targets { .. } => true,
        }
    }

    /// Whether the robot was given nothing.
    pub fn is_empty(&self) -> bool {
        match self {
            Self::Rooms { rooms, .. } => rooms.is_empty(),
            Self::Clusters { mine, .. } => mine.is_empty(),
            Self::Targets { owner, me } => !owner.contains(me),
        }
    }
}
