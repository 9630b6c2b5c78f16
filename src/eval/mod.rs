//! Quality measures.

mod ari;
mod measures;

pub use ari::adjusted_rand_index;
pub use measures::{area_distortion, boundary_error, edge_length_distortion, inbetween_error};
