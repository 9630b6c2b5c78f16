//! Shape interpolation (paper §5): pose transformation, local detail, nonlinear
//! interpolation and the Poisson solve of the reference pose.

mod interpolator;
mod poisson;

pub use interpolator::{FrameScratch, InterpError, InterpMethod, Interpolator};
pub use poisson::{pose_gradients, PoissonError, PoissonScratch, PoissonSystem};
