//! Numeric aliases shared by every module (one place, as in parry's `math`).
//!
//! Conventions, stated once: column vectors, right-handed coordinates, angles in
//! radians, rotations as unit quaternions mapping the reference pose to a pose.

/// A point in 3D, double precision (all geometry runs in `f64`; files hold `f32`).
pub type Point = nalgebra::Point3<f64>;
/// A vector in 3D.
pub type Vector = nalgebra::Vector3<f64>;
/// A 3×3 matrix.
pub type Matrix3 = nalgebra::Matrix3<f64>;
/// A 4×4 homogeneous matrix.
pub type Matrix4 = nalgebra::Matrix4<f64>;
/// A unit quaternion (rotation).
pub type Rotation = nalgebra::UnitQuaternion<f64>;

/// Axis-aligned bounding box of a point set.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Aabb {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Aabb {
    /// The box of `points`; `None` when there are none.
    pub fn of(points: &[Point]) -> Option<Aabb> {
        let first = points.first()?;
        let mut min = [first.x, first.y, first.z];
        let mut max = min;
        for p in points {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        Some(Aabb { min, max })
    }

    /// Length of the diagonal.
    pub fn diagonal(&self) -> f64 {
        let d: f64 = (0..3).map(|k| (self.max[k] - self.min[k]).powi(2)).sum();
        d.sqrt()
    }
}
