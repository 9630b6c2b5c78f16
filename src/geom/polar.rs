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
pub fn polar(g: &Matrix3) -> Polar {
    let det = g.determinant();
    if det > 1e-12 * g.norm_squared().powf(1.5).max(1e-300) {
        let mut r = *g;
        for _ in 0..30 {
            let Some(inv) = r.try_inverse() else { break };
            let inv_t = inv.transpose();
            // Frobenius-norm scaling speeds up the first steps.
            let zeta = ((inv.norm()) / r.norm()).sqrt();
            let next = (r * zeta + inv_t / zeta) * 0.5;
            let delta = (next - r).norm();
            r = next;
            // Quadratic convergence: one step past 1e-9 leaves rounding error only.
            if delta < 1e-9 {
                let stretch = r.transpose() * g;
                return Polar {
                    rotation: r,
                    stretch,
                };
            }
        }
    }
    polar_svd(g)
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

    #[test]
    fn reflections_and_singular_matrices_give_proper_rotations() {
        let reflect = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
        let p = polar(&reflect);
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
        assert!((p.rotation * p.stretch - reflect).norm() < 1e-12);
        let flat = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let p = polar(&flat);
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
        let p = polar(&Matrix3::zeros());
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
    }
}
