//! Rooms: the segmentation of a map into rooms (whole, [`segment`], and kept
//! up to date from changed blocks, [`incremental`]), the room graph and its
//! visiting order ([`graph`]), and one map's rooms shared by a pass
//! ([`shared`]).

pub mod graph;
pub mod incremental;
pub mod segment;
pub mod shared;
