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
    #[inline(always)]
    pub fn stretched_lerp(&self, b: &Factors, t: f64) -> [Vector; 2] {
        [
            self.stretched[0].lerp(&b.stretched[0], t),
            self.stretched[1].lerp(&b.stretched[1], t),
        ]
    }
}

/// One frame's [`mms_products`] at `t` with its component's rotation `rc`, through
/// nalgebra (faster for one frame: it packs each vector's coordinates).
#[inline(always)]
pub(super) fn mms_products_one(a: &Factors, b: &Factors, t: f64, rc: &Matrix3) -> [Vector; 2] {
    let q = crate::geom::slerp(&a.rotation, &b.rotation, t)
        .to_rotation_matrix()
        .into_inner();
    let [s0, s1] = a.stretched_lerp(b, t);
    [rc * (q * s0), rc * (q * s1)]
}

/// [`mms_products`] for a batch's lanes, compiled for AVX2 where the CPU has it (`avx2`,
/// from [`has_avx2`]): four lanes at a time, no fused multiply-add, the same bits.
#[inline(always)]
pub(super) fn mms_products_batch<const F: usize>(
    avx2: bool,
    a: &Factors,
    b: &Factors,
    t: &[f64; F],
    rc: &[[f64; F]; 9],
    out: &mut [Lanes3<F>; 2],
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        #[target_feature(enable = "avx2")]
        unsafe fn wide<const F: usize>(
            a: &Factors,
            b: &Factors,
            t: &[f64; F],
            rc: &[[f64; F]; 9],
            out: &mut [Lanes3<F>; 2],
        ) {
            mms_products(a, b, t, rc, out)
        }
        // SAFETY: `avx2` says the CPU has AVX2.
        return unsafe { wide(a, b, t, rc, out) };
    }
    let _ = avx2;
    mms_products(a, b, t, rc, out)
}

/// Whether this CPU runs AVX2 code ([`mms_products_batch`]).
pub(super) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// A 3-vector for `F` lanes: `[coordinate][lane]`.
pub(super) type Lanes3<const F: usize> = [[f64; F]; 3];

/// One triangle's right-hand-side products R_c·Q·S·(A∇φ₀), R_c·Q·S·(A∇φ₁) in `F`
/// frames between poses with factors `a` and `b` (frame l at `t[l]`, its component's
/// rotation `rc[row * 3 + col][l]`): Q slerped, S's products lerped, the frames side
/// by side as lanes (vectorized). Each lane does the operations of [`mms_products_one`]
/// (nalgebra's), in the same order, so a batch's frame is the frame alone bit for bit.
#[inline(always)]
pub(super) fn mms_products<const F: usize>(
    a: &Factors,
    b: &Factors,
    t: &[f64; F],
    rc: &[[f64; F]; 9],
    out: &mut [Lanes3<F>; 2],
) {
    let [i, j, k, w] = crate::geom::slerp_lanes(&a.rotation, &b.rotation, t);
    // Q as a matrix, row-major.
    let mut q = [[0.0; F]; 9];
    for l in 0..F {
        let (ii, jj, kk, ww) = (i[l] * i[l], j[l] * j[l], k[l] * k[l], w[l] * w[l]);
        let (ij, ik, jk) = (2.0 * i[l] * j[l], 2.0 * i[l] * k[l], 2.0 * j[l] * k[l]);
        let (wi, wj, wk) = (2.0 * w[l] * i[l], 2.0 * w[l] * j[l], 2.0 * w[l] * k[l]);
        q[0][l] = ww + ii - jj - kk;
        q[1][l] = ij - wk;
        q[2][l] = ik + wj;
        q[3][l] = ij + wk;
        q[4][l] = ww - ii + jj - kk;
        q[5][l] = jk - wi;
        q[6][l] = ik - wj;
        q[7][l] = jk + wi;
        q[8][l] = ww - ii - jj + kk;
    }
    for (g, out) in out.iter_mut().enumerate() {
        let (sa, sb) = (a.stretched[g], b.stretched[g]);
        let mut s = [[0.0; F]; 3];
        for (c, s) in s.iter_mut().enumerate() {
            for l in 0..F {
                s[l] = sa[c] * (1.0 - t[l]) + sb[c] * t[l];
            }
        }
        let mut u = [[0.0; F]; 3];
        for (r, u) in u.iter_mut().enumerate() {
            for l in 0..F {
                u[l] =
                    q[3 * r][l] * s[0][l] + q[3 * r + 1][l] * s[1][l] + q[3 * r + 2][l] * s[2][l];
            }
        }
        for (r, out) in out.iter_mut().enumerate() {
            for l in 0..F {
                out[l] = rc[3 * r][l] * u[0][l]
                    + rc[3 * r + 1][l] * u[1][l]
                    + rc[3 * r + 2][l] * u[2][l];
            }
        }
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
    fn a_batchs_lanes_are_each_frame_alone_bit_for_bit() {
        let factors = |angle: f64, s: f64| Factors {
            rotation: rotation(Vector::new(0.3, -1.0, 0.5), angle),
            stretched: [
                Vector::new(1.0 + s, -0.2, 0.1),
                Vector::new(0.3, 0.9 - s, 0.4),
            ],
        };
        let t = [0.0, 0.125, 0.3, 0.5, 0.61, 0.875, 1.0, 1.2];
        let rc: [[f64; 8]; 9] = std::array::from_fn(|e| {
            std::array::from_fn(|l| {
                let r = rotation(Vector::new(1.0, 0.2, l as f64), 0.1 * l as f64);
                r.to_rotation_matrix().into_inner()[(e / 3, e % 3)]
            })
        });
        // Detail rotations apart by 0 to 170°: both sides of the slerp's series.
        for (angle, s) in [
            (0.0, 0.0),
            (0.02, 0.1),
            (0.4, -0.05),
            (1.9, 0.2),
            (2.97, 0.3),
        ] {
            let (a, b) = (factors(0.1, 0.0), factors(0.1 + angle, s));
            for avx2 in [false, has_avx2()] {
                let mut lanes = [[[0.0; 8]; 3]; 2];
                mms_products_batch(avx2, &a, &b, &t, &rc, &mut lanes);
                for l in 0..8 {
                    let m = Matrix3::from_fn(|r, c| rc[3 * r + c][l]);
                    let one = mms_products_one(&a, &b, t[l], &m);
                    for g in 0..2 {
                        for c in 0..3 {
                            assert_eq!(
                                lanes[g][c][l].to_bits(),
                                one[g][c].to_bits(),
                                "{angle} rad apart, lane {l}, avx2 {avx2}"
                            );
                        }
                    }
                }
            }
        }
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
