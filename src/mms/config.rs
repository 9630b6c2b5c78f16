//! [`PoseConfiguration`]: the result of extraction and the schema of config.json.

use std::collections::BTreeMap;

use super::params::ExtractParams;
use super::stats::LevelStats;
use crate::geom::RigidTransform;
use crate::math::{Point, Rotation, Vector};

/// A rigid motion as config.json stores it: quaternion `[x, y, z, w]` (glTF order)
/// and translation, reference → pose.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TransformRecord {
    pub rotation: [f64; 4],
    pub translation: [f64; 3],
}

impl From<&RigidTransform> for TransformRecord {
    fn from(t: &RigidTransform) -> Self {
        let q = t.rotation.quaternion();
        TransformRecord {
            rotation: [q.i, q.j, q.k, q.w],
            translation: [t.translation.x, t.translation.y, t.translation.z],
        }
    }
}

impl From<&TransformRecord> for RigidTransform {
    fn from(r: &TransformRecord) -> Self {
        let [x, y, z, w] = r.rotation;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        RigidTransform {
            rotation: if q.norm() > 0.0 {
                Rotation::from_quaternion(q)
            } else {
                Rotation::identity()
            },
            translation: Vector::from(r.translation),
        }
    }
}

/// The pose configuration of a pose set (paper §4): near-rigid components (a label
/// per welded triangle), their hierarchy, and per pose a rigid transform per
/// component. Serializes to DESIGN's config.json.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseConfiguration {
    pub method: super::Method,
    /// Welded triangles.
    pub triangles: usize,
    pub vertices: usize,
    pub poses: usize,
    pub reference: usize,
    pub components: usize,
    /// Near-rigid component of every welded triangle.
    pub labels: Vec<u32>,
    /// Parent component of each component, `null` for roots.
    pub parents: Vec<Option<u32>>,
    /// One root per connected piece of the mesh.
    pub roots: Vec<u32>,
    /// Joint centre of each component (centroid of the boundary shared with its
    /// parent; a root's own centroid), reference pose.
    pub joint_centres: Vec<[f64; 3]>,
    /// `transforms[pose][component]`: least-squares rigid fit (eq. 1), reference → pose.
    pub transforms: Vec<Vec<TransformRecord>>,
    /// Rigid clusters before erosion.
    pub rigid_clusters: usize,
    /// Edge-connected flexible clusters before erosion.
    pub flexible_clusters: usize,
    /// Per MMS level (or MS round): points, modes, clusters, timings.
    pub levels: Vec<LevelStats>,
    pub params: ExtractParams,
    /// Wall time per stage, milliseconds.
    pub timings_ms: BTreeMap<String, f64>,
}

impl PoseConfiguration {
    /// The component colouring of the reference pose of `set`, in the uploaded layout.
    pub fn colors_glb(&self, set: &crate::mesh::PoseSet) -> Vec<u8> {
        let labels: Vec<Option<u32>> = set
            .welded_triangle_of_uploaded()
            .iter()
            .map(|t| t.map(|t| self.labels[t as usize]))
            .collect();
        crate::mesh::export::glb_labels(
            set.layout(),
            &set.uploaded_positions(set.pose(set.reference())),
            &labels,
        )
    }

    pub fn joint_centre(&self, c: usize) -> Point {
        Point::from(self.joint_centres[c])
    }
    pub fn transform(&self, pose: usize, c: usize) -> RigidTransform {
        RigidTransform::from(&self.transforms[pose][c])
    }
    /// Triangles of each component.
    pub fn component_sizes(&self) -> Vec<usize> {
        let mut n = vec![0; self.components];
        for &l in &self.labels {
            n[l as usize] += 1;
        }
        n
    }
}
