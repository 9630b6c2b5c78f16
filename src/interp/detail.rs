//! Per-triangle factors (§5.2): every pose's deformation gradient G = R·S by polar
//! decomposition, and its local detail relative to the triangle's component,
//! G = R_c·Q·S, with S kept as its products with the Poisson system's weighted
//! gradients. Also the stiffness the Poisson weights take from the stretches.

use rayon::prelude::*;

use crate::geom::{polar, RigidTransform};
use crate::math::{Matrix3, Rotation, Vector};

/// A symmetric 3×3 matrix by its six entries (xx, yy, zz, xy, xz, yz).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Sym3([f64; 6]);

impl Sym3 {
    /// The symmetric part of `m` (a polar stretch is symmetric up to rounding).
    pub fn of(m: &Matrix3) -> Sym3 {
        let h = |i: usize, k: usize| 0.5 * (m[(i, k)] + m[(k, i)]);
        Sym3([m[(0, 0)], m[(1, 1)], m[(2, 2)], h(0, 1), h(0, 2), h(1, 2)])
    }
    pub fn matrix(&self) -> Matrix3 {
        let [xx, yy, zz, xy, xz, yz] = self.0;
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    }
}

/// A triangle's factors in one pose (80 bytes): a rotation Q and the symmetric
/// stretch S, kept as its products S·(A∇φ₀), S·(A∇φ₁) with the triangle's weighted
/// gradients in the Poisson system. A target T = R·S then enters the right-hand side
/// as R·(S·A∇φ): two matrix-vector products instead of a 3×3 matrix product and three.
/// S blends linearly, so its products do.
#[derive(Clone, Copy, Debug)]
pub(super) struct Factors {
    pub rotation: Rotation,
    pub stretched: [Vector; 2],
}

impl Factors {
    pub fn stretched_lerp(&self, b: &Factors, t: f64) -> [Vector; 2] {
        [0, 1].map(|k| self.stretched[k].lerp(&b.stretched[k], t))
    }
}

/// The quaternion of a rotation matrix (`m` is already orthonormal: it comes from a
/// polar decomposition, so no iterative re-orthogonalization).
fn quat(m: &Matrix3) -> Rotation {
    Rotation::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*m))
}

/// Σ wᵢ qᵢ through the exponential map around `base`: base·exp(Σ wᵢ log(base⁻¹ qᵢ)).
/// With two rotations and weights (1 − t, t) around either of them this is their slerp.
pub(super) fn blend_rotations<'a>(
    base: &Rotation,
    items: impl Iterator<Item = (&'a Rotation, f64)>,
) -> Rotation {
    let mut v = Vector::zeros();
    for (q, w) in items {
        v += (base.inverse() * q).scaled_axis() * w;
    }
    base * Rotation::from_scaled_axis(v)
}

/// polar[pose][triangle] = (R, S) with G = R·S. One decomposition per triangle and pose
/// serves both methods: the §5.2 detail is polar(R_cᵀ·G) = (R_cᵀ·R)·S.
pub(super) fn polar_factors(gradients: &[Vec<Matrix3>]) -> Vec<Vec<(Rotation, Sym3)>> {
    gradients
        .par_iter()
        .map(|g| {
            g.iter()
                .map(|gt| {
                    let p = polar(gt);
                    (quat(&p.rotation), Sym3::of(&p.stretch))
                })
                .collect()
        })
        .collect()
}

/// detail[pose][triangle]: Q = R_cᵀ·R in the hemisphere nearest identity, and S times
/// the triangle's weighted gradients (`weighted`, from the Poisson system; zero for a
/// triangle the system leaves out).
pub(super) fn component_detail(
    polar: &[Vec<(Rotation, Sym3)>],
    global: &[Vec<RigidTransform>],
    labels: &[u32],
    weighted: &[Option<[Vector; 2]>],
) -> Vec<Vec<Factors>> {
    polar
        .par_iter()
        .zip(global)
        .map(|(f, gl)| {
            f.iter()
                .zip(labels)
                .enumerate()
                .map(|(t, ((r, stretch), &l))| {
                    let q = gl[l as usize].rotation.inverse() * r;
                    // The hemisphere nearest identity: detail rotations are small.
                    let rotation = if q.w < 0.0 {
                        Rotation::new_unchecked(-q.into_inner())
                    } else {
                        q
                    };
                    let s = stretch.matrix();
                    let stretched = weighted
                        .get(t)
                        .copied()
                        .flatten()
                        .map_or([Vector::zeros(); 2], |g| g.map(|g| s * g));
                    Factors {
                        rotation,
                        stretched,
                    }
                })
                .collect()
        })
        .collect()
}

/// Largest ‖S − I‖_F of every triangle over the poses.
pub(super) fn max_stretch(factors: &[Vec<(Rotation, Sym3)>]) -> Vec<f64> {
    let nt = factors.first().map_or(0, Vec::len);
    (0..nt)
        .map(|t| {
            factors
                .iter()
                .map(|d| (d[t].1.matrix() - Matrix3::identity()).norm())
                .fold(0.0, f64::max)
        })
        .collect()
}

/// A never-stretching triangle's Poisson weight, relative to a deforming one's.
const STIFF: f64 = 100.0;
/// The stretch ‖S − I‖_F over which the weight falls from STIFF toward 1.
const STRETCH_SCALE: f64 = 0.02;

/// Poisson weight of a triangle from its largest stretch over the poses (‖S − I‖_F):
/// STIFF for a triangle that never stretches, falling to 1 over ~STRETCH_SCALE. The
/// least-squares mismatch of interpolated gradients then stays in the joints that
/// deform instead of bending the rigid parts (measured in docs/decisions.md).
pub(super) fn stiffness(max_stretch: &[f64]) -> Vec<f64> {
    max_stretch
        .iter()
        .map(|&s| 1.0 + (STIFF - 1.0) * (-s / STRETCH_SCALE).exp())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::slerp;

    fn rotation(axis: Vector, angle: f64) -> Rotation {
        Rotation::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle)
    }

    #[test]
    fn a_symmetric_matrix_round_trips_and_an_asymmetric_one_is_symmetrized() {
        let m = Matrix3::new(2.0, 0.1, 0.2, 0.1, 3.0, 0.3, 0.2, 0.3, 4.0);
        assert_eq!(Sym3::of(&m).matrix(), m);
        let a = Matrix3::new(1.0, 0.4, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(Sym3::of(&a).matrix()[(0, 1)], 0.2);
        assert_eq!(Sym3::of(&a).matrix()[(1, 0)], 0.2);
    }

    #[test]
    fn two_rotations_blend_as_their_slerp() {
        let (a, b) = (
            rotation(Vector::new(1.0, 2.0, 0.5), 0.4),
            rotation(Vector::new(-1.0, 0.0, 1.0), 1.1),
        );
        for t in [0.0, 0.3, 0.5, 1.0] {
            let blend = blend_rotations(&a, [(&a, 1.0 - t), (&b, t)].into_iter());
            assert!(blend.angle_to(&slerp(&a, &b, t)) < 1e-7, "t {t}");
        }
    }

    #[test]
    fn polar_factors_rebuild_the_gradient() {
        let r = rotation(Vector::new(0.3, -1.0, 0.2), 0.8);
        let s = Matrix3::new(1.2, 0.1, 0.0, 0.1, 0.9, 0.05, 0.0, 0.05, 1.0);
        let g = r.to_rotation_matrix().into_inner() * s;
        let f = polar_factors(&[vec![g]]);
        let (rr, ss) = f[0][0];
        assert!(rr.angle_to(&r) < 1e-9);
        assert!((ss.matrix() - s).norm() < 1e-9);
    }

    #[test]
    fn detail_is_relative_to_the_component_and_near_identity() {
        let rc = rotation(Vector::new(0.0, 0.0, 1.0), 2.5);
        let small = rotation(Vector::new(1.0, 0.0, 0.0), 0.1);
        let polar = vec![vec![(rc * small, Sym3::of(&Matrix3::identity()))]];
        let global = vec![vec![RigidTransform {
            rotation: rc,
            translation: Vector::zeros(),
        }]];
        let g = [Vector::new(1.0, 0.0, 0.0), Vector::new(0.0, 2.0, 0.0)];
        let d = component_detail(&polar, &global, &[0], &[Some(g)]);
        assert!(d[0][0].rotation.angle_to(&small) < 1e-12);
        assert!(d[0][0].rotation.w >= 0.0);
        assert_eq!(d[0][0].stretched, g);
        // A triangle the system leaves out has no stretched products.
        let none = component_detail(&polar, &global, &[0], &[None]);
        assert_eq!(none[0][0].stretched, [Vector::zeros(); 2]);
    }

    #[test]
    fn rigid_triangles_are_stiff_and_stretching_ones_are_not() {
        let w = stiffness(&[0.0, STRETCH_SCALE, 1.0]);
        assert_eq!(w[0], STIFF);
        assert!(w[1] > 1.0 && w[1] < STIFF);
        assert!((w[2] - 1.0).abs() < 1e-9);
        let stretched = Sym3::of(&Matrix3::from_diagonal(&Vector::new(1.1, 1.0, 1.0)));
        let rigid = Sym3::of(&Matrix3::identity());
        let q = Rotation::identity();
        let m = max_stretch(&[
            vec![(q, rigid), (q, rigid)],
            vec![(q, rigid), (q, stretched)],
        ]);
        assert_eq!(m[0], 0.0);
        assert!((m[1] - 0.1).abs() < 1e-12);
    }
}
