//! Quality measures.

mod ari;
mod measures;

pub use ari::adjusted_rand_index;
pub use measures::{
    area_distortion, bending_deviation, boundary_error, edge_length_distortion, flipped_triangles,
    folded_triangles, inbetween_error, intersecting_pairs, inverted_triangles, volume,
    volume_change, worst_edge_distortion,
};
