//! Polar decomposition G = R·S of a 3×3 matrix (DESIGN "Deformation gradient").

use crate::math::Matrix3;

/// The factors of G = R·S: R a rotation (det +1), S = Rᵀ·G (symmetric when G has
/// positive determinant).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Polar {
    pub rotation: Matrix3,
    pub stretch: Matrix3,
}

/// Polar decomposition. Scaled Newton iteration R ← (ζR + (ζR)⁻ᵀ)/2 (Higham) for the
/// usual case det G > 0, which converges in a handful of steps for deformation
/// gradients; SVD with the reflection fixed (det R = +1) otherwise.
///
/// R⁻ᵀ is the cofactor matrix over det R, so a step needs no general inverse, and the
/// scaling ζ = (‖R⁻¹‖/‖R‖)^½ comes from squared norms (this runs once per triangle and
/// pose, and again for every interpolated frame's details).
pub fn polar(g: &Matrix3) -> Polar {
    match newton_rotation(g) {
        Some(rotation) => Polar {
            rotation,
            stretch: rotation.transpose() * g,
        },
        None => polar_svd(g),
    }
}

/// The rotation factor of [`polar`] alone (a rotation sequence needs no stretch).
pub fn polar_rotation(g: &Matrix3) -> Matrix3 {
    newton_rotation(g).unwrap_or_else(|| polar_svd(g).rotation)
}

/// The scaled Newton iteration's rotation; `None` where the SVD must decide (det G
/// not clearly positive, or no convergence).
fn newton_rotation(g: &Matrix3) -> Option<Matrix3> {
    let det = g.determinant();
    let n2 = g.norm_squared();
    if det <= 1e-12 * n2 * n2.sqrt() {
        return None;
    }
    let mut r = *g;
    for _ in 0..30 {
        let cof = cofactors(&r);
        // det R = row 0 of R against row 0 of its cofactors.
        let d = r[(0, 0)] * cof[(0, 0)] + r[(0, 1)] * cof[(0, 1)] + r[(0, 2)] * cof[(0, 2)];
        if d.abs() <= f64::MIN_POSITIVE {
            return None;
        }
        // ζ² = ‖R⁻¹‖/‖R‖ = ‖cof‖/(|det|·‖R‖).
        let zeta = (cof.norm_squared() / (d * d * r.norm_squared()))
            .sqrt()
            .sqrt();
        let next = (r * zeta + cof * (1.0 / (zeta * d))) * 0.5;
        let delta2 = (next - r).norm_squared();
        r = next;
        // Quadratic convergence: one step past 1e-9 leaves rounding error only.
        if delta2 < 1e-18 {
            return Some(r);
        }
    }
    None
}

/// The cofactor matrix of `m` (det m · m⁻ᵀ).
fn cofactors(m: &Matrix3) -> Matrix3 {
    let c0 = m.column(0);
    let c1 = m.column(1);
    let c2 = m.column(2);
    // Columns of the cofactor matrix are cross products of the other two columns.
    Matrix3::from_columns(&[c1.cross(&c2), c2.cross(&c0), c0.cross(&c1)])
}

fn polar_svd(g: &Matrix3) -> Polar {
    let svd = g.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Polar {
            rotation: Matrix3::identity(),
            stretch: *g,
        };
    };
    let mut u = u;
    if (u * v_t).determinant() < 0.0 {
        // Flip the axis of the smallest singular value so R is a rotation.
        let k = (0..3)
            .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
            .unwrap_or(2);
        u.column_mut(k).neg_mut();
    }
    let rotation = u * v_t;
    Polar {
        rotation,
        stretch: rotation.transpose() * g,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Rotation, Vector};

    #[test]
    fn recovers_rotation_and_symmetric_stretch() {
        let r = Rotation::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector::new(1.0, 2.0, -0.5)),
            2.7,
        )
        .to_rotation_matrix()
        .into_inner();
        let s = Matrix3::new(1.3, 0.2, 0.0, 0.2, 0.8, 0.1, 0.0, 0.1, 1.1);
        let p = polar(&(r * s));
        assert!((p.rotation - r).norm() < 1e-10);
        assert!((p.stretch - s).norm() < 1e-10);
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
    }

    /// The Newton iteration agrees with the SVD route on stretched, sheared rotations.
    #[test]
    fn newton_iteration_matches_the_svd() {
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..500 {
            let axis = Vector::new(next(), next(), next() + 1e-3);
            let r = Rotation::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 3.0 * next())
                .to_rotation_matrix()
                .into_inner();
            let s = Matrix3::new(
                1.0 + 0.6 * next(),
                0.3 * next(),
                0.3 * next(),
                0.0,
                1.0 + 0.6 * next(),
                0.3 * next(),
                0.0,
                0.0,
                1.0 + 0.6 * next(),
            );
            let g = r * s * (0.5 + next().abs());
            let (a, b) = (polar(&g), polar_svd(&g));
            assert_eq!(polar_rotation(&g), a.rotation);
            assert!((a.rotation - b.rotation).norm() < 1e-9, "{g}");
            assert!((a.rotation.transpose() * a.rotation - Matrix3::identity()).norm() < 1e-12);
            assert!((a.rotation * a.stretch - g).norm() < 1e-12 * g.norm().max(1.0));
        }
    }

    #[test]
    fn reflections_and_singular_matrices_give_proper_rotations() {
        let reflect = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
        let p = polar(&reflect);
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
        assert_eq!(polar_rotation(&reflect), p.rotation);
        assert!((p.rotation * p.stretch - reflect).norm() < 1e-12);
        let flat = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let p = polar(&flat);
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
        let p = polar(&Matrix3::zeros());
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
    }
}
