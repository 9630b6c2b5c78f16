//! Rotation sequences (paper §4.1, James & Twigg 2005): for each triangle the n
//! rotation matrices R_{R→a} of its deformation gradients, concatenated row-major
//! into 9n numbers.

use rayon::prelude::*;

use crate::geom::{deformation_gradient, polar, triangle_frame};
use crate::math::{Matrix3, Point};

/// Rotation sequences of a set of elements, `dim = 9n` numbers each, stored flat.
#[derive(Clone, Debug, PartialEq)]
pub struct RotationSequences {
    pub dim: usize,
    pub data: Vec<f32>,
}

impl RotationSequences {
    pub fn len(&self) -> usize {
        self.data.len() / self.dim.max(1)
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn get(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
    /// Appends the rotations (one per pose) of one element.
    pub fn push_rotations(&mut self, rotations: impl Iterator<Item = Matrix3>) {
        for r in rotations {
            for row in 0..3 {
                for col in 0..3 {
                    self.data.push(r[(row, col)] as f32);
                }
            }
        }
    }
}

/// Per-triangle quantities of one level: rotation sequences, the full deformation
/// gradients (for edge rigidity, eq. 3) and reference areas.
#[derive(Clone, Debug)]
pub struct TriangleDeformation {
    pub sequences: RotationSequences,
    /// gradients[t * n + a]: G of triangle t, reference → pose a.
    pub gradients: Vec<Matrix3>,
    /// Area in the reference pose.
    pub areas: Vec<f64>,
}

/// Deformation of every triangle in `corners` from the `reference` pose to each pose.
/// A triangle degenerate in the reference pose gets identity gradients (it carries
/// no rotation information; erosion gives it to a neighbour).
pub fn triangle_deformation(
    corners: &[[u32; 3]],
    positions: &[Vec<Point>],
    reference: usize,
) -> TriangleDeformation {
    let n = positions.len();
    let x_ref = &positions[reference];
    let per: Vec<(Vec<Matrix3>, Vec<f32>, f64)> = corners
        .par_iter()
        .map(|c| {
            let [a, b, d] = c.map(|v| x_ref[v as usize]);
            let frame = triangle_frame(&a, &b, &d);
            let area = 0.5 * (b - a).cross(&(d - a)).norm();
            let inv = frame.try_inverse().filter(|_| area > 0.0);
            let mut grads = Vec::with_capacity(n);
            let mut seq = Vec::with_capacity(9 * n);
            for pose in positions {
                let g = match &inv {
                    Some(inv) => {
                        let [pa, pb, pd] = c.map(|v| pose[v as usize]);
                        deformation_gradient(inv, &pa, &pb, &pd)
                    }
                    None => Matrix3::identity(),
                };
                let r = polar(&g).rotation;
                for row in 0..3 {
                    for col in 0..3 {
                        seq.push(r[(row, col)] as f32);
                    }
                }
                grads.push(g);
            }
            (grads, seq, area)
        })
        .collect();
    let mut out = TriangleDeformation {
        sequences: RotationSequences {
            dim: 9 * n,
            data: Vec::with_capacity(corners.len() * 9 * n),
        },
        gradients: Vec::with_capacity(corners.len() * n),
        areas: Vec::with_capacity(corners.len()),
    };
    for (g, s, a) in per {
        out.gradients.extend(g);
        out.sequences.data.extend(s);
        out.areas.push(a);
    }
    out
}

/// L1 distance between two sequences, stopping early once it exceeds `limit`.
#[inline]
pub fn l1_within(a: &[f32], b: &[f32], limit: f32) -> Option<f32> {
    let mut d = 0.0f32;
    for (ca, cb) in a.chunks(9).zip(b.chunks(9)) {
        for k in 0..ca.len() {
            d += (ca[k] - cb[k]).abs();
        }
        if d > limit {
            return None;
        }
    }
    Some(d)
}

/// Paper eq. (2): max over poses of ‖R_a^f − R_a^σ‖²_F.
pub fn similarity_distance(a: &[f32], b: &[f32]) -> f32 {
    a.chunks(9)
        .zip(b.chunks(9))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q) * (p - q)).sum::<f32>())
        .fold(0.0, f32::max)
}
