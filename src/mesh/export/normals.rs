//! Per-vertex normals recomputed for each written frame.

use crate::math::{Point, Vector};
use crate::mesh::Asset;

/// Area-weighted vertex normals over `triangles` in the layout of `positions`.
/// Split vertices keep their own normals (a flat-shaded upload stays flat). A vertex
/// with no area around it gets +Z so every written normal is unit length.
pub fn vertex_normals(positions: &[Point], triangles: &[[u32; 3]]) -> Vec<Vector> {
    let mut n = vec![Vector::zeros(); positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        let face = (b - a).cross(&(c - a)); // length = 2 × area
        for &v in t {
            n[v as usize] += face;
        }
    }
    for v in &mut n {
        let len = v.norm();
        *v = if len > 0.0 && len.is_finite() {
            *v / len
        } else {
            Vector::z()
        };
    }
    n
}

/// Area-weighted normals shared within each normal group of `asset`.
pub(crate) fn group_normals(
    asset: &Asset,
    positions: &[Point],
    triangles: &[[u32; 3]],
    group_of: impl Fn(usize) -> usize,
) -> Vec<Vector> {
    let mut acc = vec![Vector::zeros(); asset.group_count];
    for t in triangles {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        let face = (b - a).cross(&(c - a));
        for &v in t {
            acc[group_of(v as usize)] += face;
        }
    }
    (0..positions.len())
        .map(|v| {
            let n = acc[group_of(v)];
            let len = n.norm();
            if len > 0.0 && len.is_finite() {
                n / len
            } else {
                Vector::z()
            }
        })
        .collect()
}
