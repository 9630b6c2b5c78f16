//! Pose configuration extraction by multiresolution mean shift (paper §4).

mod simplify;

pub use simplify::{level_targets, simplify, Level, MeshHierarchy, VertexSplit};
