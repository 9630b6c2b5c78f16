//! Per-triangle deformation gradient (DESIGN "Deformation gradient", paper §4.2).

use crate::math::{Matrix3, Point, Vector};

/// The frame [x1−x3, x2−x3, n] of a triangle, n its unit normal (zero if degenerate).
pub fn triangle_frame(a: &Point, b: &Point, c: &Point) -> Matrix3 {
    let e1 = a - c;
    let e2 = b - c;
    let n = e1.cross(&e2);
    let len = n.norm();
    let n = if len > 0.0 { n / len } else { n };
    Matrix3::from_columns(&[e1, e2, n])
}

/// The unit normal of triangle abc, (b − a) × (c − a) normalised (zero if degenerate).
pub fn triangle_normal(a: &Point, b: &Point, c: &Point) -> Vector {
    let n = (b - a).cross(&(c - a));
    let len = n.norm();
    if len > 0.0 {
        n / len
    } else {
        Vector::zeros()
    }
}

/// The area of triangle abc.
pub fn triangle_area(a: &Point, b: &Point, c: &Point) -> f64 {
    0.5 * (b - a).cross(&(c - a)).norm()
}

/// G = [x1−x3, x2−x3, n] · [X1−X3, X2−X3, N]⁻¹ mapping the reference triangle
/// (`inv_ref` = the inverse of its frame) to the posed one. Column vectors.
pub fn deformation_gradient(inv_ref: &Matrix3, a: &Point, b: &Point, c: &Point) -> Matrix3 {
    triangle_frame(a, b, c) * inv_ref
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Rotation, Vector};

    #[test]
    fn rigid_motion_has_its_rotation_as_gradient() {
        let (a, b, c) = (
            Point::new(0.0, 0.0, 0.0),
            Point::new(1.0, 0.2, 0.0),
            Point::new(0.3, 1.0, 0.1),
        );
        let inv = triangle_frame(&a, &b, &c).try_inverse().unwrap();
        let q = Rotation::from_axis_angle(&Vector::z_axis(), 1.0);
        let t = Vector::new(3.0, -1.0, 2.0);
        let g = deformation_gradient(&inv, &(q * a + t), &(q * b + t), &(q * c + t));
        assert!((g - q.to_rotation_matrix().into_inner()).norm() < 1e-12);
    }
}
