//! Geometry kernels: deformation gradients, polar decomposition, rigid fits, slerp,
//! enclosed volume, triangles near each other.
//! Pure functions on `math` types; no mesh knowledge beyond triangles of points.

mod gradient;
mod polar;
mod proximity;
mod rigid_fit;
mod slerp;
mod volume;

pub use gradient::{deformation_gradient, triangle_area, triangle_frame, triangle_normal};
pub use polar::{polar, polar_rotation, Polar};
pub use proximity::{crossing_pairs, triangles_cross};
pub use rigid_fit::{rigid_fit, RigidTransform};
pub use slerp::{slerp, slerp_lanes};
pub use volume::{enclosed_volume, signed_volume, Caps};
