//! Shape interpolation (paper §5): pose transformation, local detail, nonlinear
//! interpolation and the Poisson solve of the reference pose.

mod cancel;
mod correction;
mod detail;
mod edge_system;
mod interpolator;
mod method;
mod pins;
mod poisson;
mod pose_transform;
mod refine;
mod rig;

pub use cancel::{Cancel, CancelOnDrop, Cancelled};
pub use interpolator::{keyframe_pairs, refinements_at_most, FrameScratch, Interpolator};
pub use method::{InterpError, InterpMethod, Interpolation};
pub use poisson::{
    pose_gradients, BatchScratch, PoissonError, PoissonScratch, PoissonSystem, BATCH_FRAMES,
};
pub use rig::{RigAnimation, Skin, FIT_POSES as RIG_FIT_POSES, IN_BETWEEN_STEPS};

/// N frames evenly spaced from δ = 0 to δ = 1, both included (one frame: δ = 0); the
/// meaning of a frame count in the CLI, the service and jobs.
pub fn even_deltas(n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![0.0],
        _ => (0..n).map(|k| k as f64 / (n - 1) as f64).collect(),
    }
}
