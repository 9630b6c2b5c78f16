//! Least-squares rigid fit of eq. (1): Horn's quaternion method.

use crate::math::{Matrix3, Point, Rotation, Vector};

/// A rigid motion x ↦ rotation·x + translation (reference → pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    pub rotation: Rotation,
    pub translation: Vector,
}

impl RigidTransform {
    pub fn identity() -> Self {
        RigidTransform {
            rotation: Rotation::identity(),
            translation: Vector::zeros(),
        }
    }
    pub fn apply(&self, p: &Point) -> Point {
        self.rotation * p + self.translation
    }
}

/// The rigid motion minimizing Σ wᵢ‖(q·xᵢ + t) − yᵢ‖² (paper eq. 1; Horn 1987 /
/// Besl–McKay). `pairs` yields (x, y, w). Fewer than three independent points give
/// the rotation Horn's method picks for them (identity when nothing is given).
pub fn rigid_fit(pairs: impl Iterator<Item = (Point, Point, f64)> + Clone) -> RigidTransform {
    let mut wsum = 0.0;
    let mut cx = Vector::zeros();
    let mut cy = Vector::zeros();
    for (x, y, w) in pairs.clone() {
        wsum += w;
        cx += x.coords * w;
        cy += y.coords * w;
    }
    if wsum <= 0.0 {
        return RigidTransform::identity();
    }
    cx /= wsum;
    cy /= wsum;
    let mut m = Matrix3::zeros();
    for (x, y, w) in pairs {
        m += (x.coords - cx) * (y.coords - cy).transpose() * w;
    }
    let q = horn_rotation(&m);
    RigidTransform {
        rotation: q,
        translation: cy - q * cx,
    }
}

/// The rotation maximizing tr(R·M) for the cross-covariance M = Σ x yᵀ: the top
/// eigenvector of Horn's symmetric 4×4 matrix.
fn horn_rotation(m: &Matrix3) -> Rotation {
    let (sxx, sxy, sxz) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let (syx, syy, syz) = (m[(1, 0)], m[(1, 1)], m[(1, 2)]);
    let (szx, szy, szz) = (m[(2, 0)], m[(2, 1)], m[(2, 2)]);
    let n = nalgebra::Matrix4::new(
        sxx + syy + szz,
        syz - szy,
        szx - sxz,
        sxy - syx,
        syz - szy,
        sxx - syy - szz,
        sxy + syx,
        szx + sxz,
        szx - sxz,
        sxy + syx,
        -sxx + syy - szz,
        syz + szy,
        sxy - syx,
        szx + sxz,
        syz + szy,
        -sxx - syy + szz,
    );
    let eig = n.symmetric_eigen();
    let k = (0..4)
        .max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
        .unwrap_or(0);
    let v = eig.eigenvectors.column(k);
    let q = nalgebra::Quaternion::new(v[0], v[1], v[2], v[3]);
    if q.norm() > 0.0 {
        Rotation::from_quaternion(q)
    } else {
        Rotation::identity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_rigid_motion_exactly() {
        let xs: Vec<Point> = (0..20)
            .map(|i| {
                let f = i as f64;
                Point::new((f * 0.7).sin(), (f * 1.3).cos(), f * 0.1)
            })
            .collect();
        let q = Rotation::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector::new(0.3, -1.0, 0.4)),
            2.9,
        );
        let t = Vector::new(1.0, 2.0, -3.0);
        let fit = rigid_fit(xs.iter().map(|x| (*x, q * x + t, 1.0)));
        assert!(fit.rotation.angle_to(&q) < 1e-9);
        assert!((fit.translation - t).norm() < 1e-9);
    }
}
