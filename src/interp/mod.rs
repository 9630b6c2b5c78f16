//! Shape interpolation (paper §5): pose transformation, local detail, nonlinear
//! interpolation and the Poisson solve of the reference pose.

mod poisson;

pub use poisson::{pose_gradients, PoissonError, PoissonScratch, PoissonSystem};
