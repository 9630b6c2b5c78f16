//! Pose configuration extraction by multiresolution mean shift (paper §4).
//!
//! ```text
//! simplify        multi-pose QEM hierarchy, collapses recorded as vertex splits
//! rotation_sequence  per-triangle deformation gradients → rotation sequences
//! sequence_index  L1 range queries (kd-tree over sign-vector projections)
//! meanshift       flat-kernel L1 mean shift, significant modes
//! multiresolution the MMS loop: virtual flexible triangles, conditions #1–#3, splits
//! baseline        plain MS (`--method ms`)
//! erode           flexible triangle erosion by edge rigidity (eq. 3)
//! hierarchy       component graph, MST, roots, joint centres
//! config          PoseConfiguration (config.json)
//! ```

mod baseline;
mod bins;
mod clusters;
mod config;
mod erode;
mod error;
mod extract;
mod hierarchy;
mod meanshift;
mod multiresolution;
mod params;
mod queue;
mod rotation_sequence;
mod sequence_index;
mod simplify;
mod stats;
mod stop;

pub use config::{PoseConfiguration, TransformRecord};
pub use erode::{edge_rigidity, erode, erode_by, Erosion};
pub use error::ExtractError;
pub use extract::{check as check_params, extract, extract_until};
pub use hierarchy::{build_hierarchy, Hierarchy};
pub use meanshift::{mean_shift, mean_shift_seeded, MeanShiftParams, MeanShiftResult};
pub use params::{ErosionPriority, ExtractParams, Method};
pub use rotation_sequence::{
    similarity_distance, triangle_deformation, RotationSequences, TriangleDeformation,
};
pub use simplify::{level_targets, simplify, Level, MeshHierarchy, VertexSplit};
pub use stats::LevelStats;
pub use stop::Stop;
