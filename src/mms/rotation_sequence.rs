//! Rotation sequences (paper §4.1, James & Twigg 2005): for each triangle the n
//! rotation matrices R_{R→a} of its deformation gradients, concatenated row-major
//! into 9n numbers.

use rayon::prelude::*;

use crate::geom::{deformation_gradient, polar_rotation, triangle_frame};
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
/// gradients (for edge rigidity, eq. 3; empty unless asked for) and reference areas.
#[derive(Clone, Debug)]
pub struct TriangleDeformation {
    pub sequences: RotationSequences,
    /// gradients[t * n + a]: G of triangle t, reference → pose a; empty when the
    /// deformation was computed without them ([`Gradients::Drop`]).
    pub gradients: Vec<Matrix3>,
    /// Area in the reference pose.
    pub areas: Vec<f64>,
}

/// Whether a [`TriangleDeformation`] keeps its gradients. Only the edge-rigidity
/// erosion reads them, and at 10 poses they are 72 bytes a triangle and pose: twice
/// the sequences' memory, written and paged in for nothing otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gradients {
    Keep,
    Drop,
}

/// Deformation of every triangle in `corners` from the `reference` pose to each pose,
/// gradients kept. A triangle degenerate in the reference pose gets identity gradients
/// (it carries no rotation information; erosion gives it to a neighbour).
pub fn triangle_deformation(
    corners: &[[u32; 3]],
    positions: &[Vec<Point>],
    reference: usize,
) -> TriangleDeformation {
    triangle_deformation_with(corners, positions, reference, Gradients::Keep)
}

/// [`triangle_deformation`], keeping the gradients or not.
pub(crate) fn triangle_deformation_with(
    corners: &[[u32; 3]],
    positions: &[Vec<Point>],
    reference: usize,
    gradients: Gradients,
) -> TriangleDeformation {
    triangle_deformation_reusing(corners, positions, reference, None, |_| None, gradients)
}

/// [`triangle_deformation`], copying triangle t's deformation from `known`'s triangle
/// `same(t)` where the caller knows them equal (same corners, same positions).
pub(crate) fn triangle_deformation_reusing(
    corners: &[[u32; 3]],
    positions: &[Vec<Point>],
    reference: usize,
    known: Option<&TriangleDeformation>,
    same: impl Fn(usize) -> Option<usize> + Sync,
    gradients: Gradients,
) -> TriangleDeformation {
    let n = positions.len();
    let keep = gradients == Gradients::Keep;
    let mut out = TriangleDeformation {
        sequences: RotationSequences {
            dim: 9 * n,
            data: vec![0.0; corners.len() * 9 * n],
        },
        gradients: if keep {
            vec![Matrix3::zeros(); corners.len() * n]
        } else {
            Vec::new()
        },
        areas: vec![0.0; corners.len()],
    };
    // A known deformation without gradients cannot give them.
    let from = known.filter(|k| !keep || !k.gradients.is_empty());
    // Without gradients each triangle writes into a scratch row of n (never read).
    let fill = |t: usize, seq: &mut [f32], grads: &mut [Matrix3], area: &mut f64| {
        if let (Some(k), Some(from)) = (same(t), from) {
            seq.copy_from_slice(from.sequences.get(k));
            if keep {
                grads.copy_from_slice(&from.gradients[k * n..(k + 1) * n]);
            }
            *area = from.areas[k];
            return;
        }
        *area = deform_triangle(corners[t], positions, reference, seq, grads);
    };
    let rows = out
        .sequences
        .data
        .par_chunks_mut(9 * n)
        .zip(out.areas.par_iter_mut())
        .enumerate();
    if keep {
        rows.zip(out.gradients.par_chunks_mut(n))
            .for_each(|((t, (seq, area)), grads)| fill(t, seq, grads, area));
    } else {
        rows.for_each_init(
            || vec![Matrix3::zeros(); n],
            |scratch, (t, (seq, area))| fill(t, seq, scratch, area),
        );
    }
    out
}

/// Triangle `c`'s gradient and rotation from the `reference` pose to every pose (into
/// `grads` and `seq`); returns its reference area (identity gradients when that is 0).
fn deform_triangle(
    c: [u32; 3],
    positions: &[Vec<Point>],
    reference: usize,
    seq: &mut [f32],
    grads: &mut [Matrix3],
) -> f64 {
    let [a, b, d] = c.map(|v| positions[reference][v as usize]);
    let frame = triangle_frame(&a, &b, &d);
    let area = crate::geom::triangle_area(&a, &b, &d);
    let inv = frame.try_inverse().filter(|_| area > 0.0);
    for ((pose, g_out), r_out) in positions.iter().zip(grads).zip(seq.chunks_exact_mut(9)) {
        let g = match &inv {
            Some(inv) => {
                let [pa, pb, pd] = c.map(|v| pose[v as usize]);
                deformation_gradient(inv, &pa, &pb, &pd)
            }
            None => Matrix3::identity(),
        };
        let r = polar_rotation(&g);
        for row in 0..3 {
            for col in 0..3 {
                r_out[3 * row + col] = r[(row, col)] as f32;
            }
        }
        *g_out = g;
    }
    area
}

/// L1 distance between two sequences, stopping early once it exceeds `limit`.
///
/// Sums in eight independent lanes (so the compiler can vectorize) and checks the
/// limit every 32 numbers; this is the innermost loop of mean shift.
#[inline]
pub fn l1_within(a: &[f32], b: &[f32], limit: f32) -> Option<f32> {
    const LANES: usize = 8;
    const BLOCK: usize = 4 * LANES;
    debug_assert_eq!(a.len(), b.len());
    let mut d = 0.0f32;
    let (mut ba, mut bb) = (a.chunks_exact(BLOCK), b.chunks_exact(BLOCK));
    for (x, y) in (&mut ba).zip(&mut bb) {
        let mut acc = [0f32; LANES];
        for (xs, ys) in x.chunks_exact(LANES).zip(y.chunks_exact(LANES)) {
            for k in 0..LANES {
                acc[k] += (xs[k] - ys[k]).abs();
            }
        }
        d += acc.iter().sum::<f32>();
        if d > limit {
            return None;
        }
    }
    // The rest (all of a 3-pose sequence's 27 numbers): whole lanes, then single ones.
    let (mut ca, mut cb) = (
        ba.remainder().chunks_exact(LANES),
        bb.remainder().chunks_exact(LANES),
    );
    let mut acc = [0f32; LANES];
    for (xs, ys) in (&mut ca).zip(&mut cb) {
        for k in 0..LANES {
            acc[k] += (xs[k] - ys[k]).abs();
        }
    }
    d += acc.iter().sum::<f32>();
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        d += (x - y).abs();
    }
    (d <= limit).then_some(d)
}

/// Paper eq. (2): max over poses of ‖R_a^f − R_a^σ‖²_F.
pub fn similarity_distance(a: &[f32], b: &[f32]) -> f32 {
    a.chunks(9)
        .zip(b.chunks(9))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q) * (p - q)).sum::<f32>())
        .fold(0.0, f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn l1_within_is_the_l1_distance_up_to_its_limit() {
        for dim in [9, 18, 27, 40, 90] {
            let a: Vec<f32> = (0..dim).map(|i| ((i * 37) % 11) as f32 * 0.1).collect();
            let b: Vec<f32> = (0..dim).map(|i| ((i * 53) % 7) as f32 * -0.1).collect();
            let exact: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
            let d = l1_within(&a, &b, exact * 1.01).expect("within a limit above it");
            assert!(
                (d - exact).abs() <= 1e-4 * exact,
                "dim {dim}: {d} against {exact}"
            );
            assert_eq!(l1_within(&a, &b, exact * 0.99), None, "dim {dim}");
            assert_eq!(l1_within(&a, &a, 0.0), Some(0.0));
        }
    }
}
