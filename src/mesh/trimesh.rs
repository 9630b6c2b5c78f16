//! One triangle mesh: positions and an index buffer.

use crate::math::{Aabb, Point};

/// A triangle mesh as a file holds it (uploaded layout: vertices may be split at seams).
#[derive(Clone, Debug, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<Point>,
    /// Counter-clockwise triangles, indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    pub fn bbox(&self) -> Option<Aabb> {
        Aabb::of(&self.positions)
    }
}
