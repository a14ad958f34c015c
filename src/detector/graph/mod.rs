//! The skeleton-graph end detector: ends by the longest geodesic path of the pruned skeleton
//! graph, tip extension, entanglement, grasp points and fiber measurements; beyond the paper
//! (issue 6).

pub mod distance;
pub mod geodesic;
pub mod measure;
pub mod prune;
pub mod skeleton_graph;
pub mod tip;
