//! Geometry kernels: deformation gradients, polar decomposition, rigid fits, slerp.
//! Pure functions on `math` types; no mesh knowledge beyond triangles of points.

mod gradient;
mod polar;
mod rigid_fit;
mod slerp;
mod volume;

pub use gradient::{deformation_gradient, triangle_area, triangle_frame, triangle_normal};
pub use polar::{polar, Polar};
pub use rigid_fit::{rigid_fit, RigidTransform};
pub use slerp::{slerp, slerp_lanes};
pub use volume::signed_volume;
