//! Summary counts of a pose set (what `shapeshift inspect` prints).

use super::{PoseSet, Topology};
use crate::math::Aabb;

/// Counts describing a [`PoseSet`]; serialized as the JSON of `inspect`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PoseSetStats {
    pub poses: usize,
    pub pose_names: Vec<String>,
    pub reference: usize,
    pub vertices_uploaded: usize,
    pub vertices_welded: usize,
    pub triangles_uploaded: usize,
    /// Triangles of the welded mesh (uploaded ones minus those welding collapsed).
    pub triangles: usize,
    pub collapsed_triangles: usize,
    pub pieces_before_weld: usize,
    pub pieces: usize,
    pub edges: usize,
    pub boundary_edges: usize,
    pub non_manifold_edges: usize,
    pub unreferenced_vertices: usize,
    /// Bounding box of the reference pose.
    pub bbox: Aabb,
    pub bbox_diagonal: f64,
    /// Groups of poses with identical positions (a repeated pose).
    pub identical_poses: Vec<Vec<usize>>,
}

impl PoseSetStats {
    pub fn of(set: &PoseSet) -> PoseSetStats {
        let topo = set.topology();
        let layout = set.layout();
        let unwelded: Vec<[u32; 3]> = layout
            .triangles
            .iter()
            .copied()
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        let before = Topology::new(layout.vertex_count, unwelded);
        let bbox = set.bbox(set.reference());
        PoseSetStats {
            poses: set.pose_count(),
            pose_names: set.names().to_vec(),
            reference: set.reference(),
            vertices_uploaded: layout.vertex_count,
            vertices_welded: topo.vertex_count(),
            triangles_uploaded: layout.triangles.len(),
            triangles: topo.triangles().len(),
            collapsed_triangles: set.collapsed_triangle_count(),
            pieces_before_weld: before.piece_count(),
            pieces: topo.piece_count(),
            edges: topo.edges().len(),
            boundary_edges: topo.boundary_edge_count(),
            non_manifold_edges: topo.non_manifold_edge_count(),
            unreferenced_vertices: topo.unreferenced_vertex_count(),
            bbox,
            bbox_diagonal: bbox.diagonal(),
            identical_poses: set.identical_poses(),
        }
    }
}
