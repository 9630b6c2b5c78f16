//! The signed volume a closed triangle mesh encloses.

use crate::math::Point;

/// Signed volume enclosed by `triangles` in positions `x` (positive for a closed,
/// outward-oriented surface): Σ a·(b × c) / 6.
pub fn signed_volume(triangles: &[[u32; 3]], x: &[Point]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}
