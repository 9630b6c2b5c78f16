//! [`PoseSet`]: n poses of one character sharing one connectivity.

use std::sync::Arc;

use super::topology::Topology;
use super::trimesh::TriMesh;
use super::weld::{weld, WeldMap, WeldParams};
use crate::math::{Aabb, Point};

/// A pose as given: a name (file or morph target) and its mesh in uploaded layout.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedMesh {
    pub name: String,
    pub mesh: TriMesh,
}

/// What is wrong with a set of poses handed to [`PoseSet::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseSetError {
    #[error("no poses were given")]
    NoPoses,
    #[error("pose {pose} ({name}) has no triangles")]
    Empty { pose: usize, name: String },
    #[error("pose {pose} ({name}) has {found} vertices but pose 0 ({first}) has {expected}")]
    VertexCount {
        pose: usize,
        name: String,
        first: String,
        found: usize,
        expected: usize,
    },
    #[error("pose {pose} ({name}): triangle {triangle} is {found:?} but in pose 0 ({first}) it is {expected:?}")]
    Connectivity {
        pose: usize,
        name: String,
        first: String,
        triangle: usize,
        found: Option<[u32; 3]>,
        expected: Option<[u32; 3]>,
    },
    #[error("pose {pose} ({name}): triangle {triangle} refers to vertex {index} but there are {count} vertices")]
    IndexOutOfRange {
        pose: usize,
        name: String,
        triangle: usize,
        index: u32,
        count: usize,
    },
    #[error("pose {pose} ({name}): vertex {vertex} has a non-finite coordinate {value}")]
    NonFinite {
        pose: usize,
        name: String,
        vertex: usize,
        value: f64,
    },
    #[error("reference pose {reference} does not exist: there are {count} poses")]
    Reference { reference: usize, count: usize },
}

/// The uploaded layout every output is written back in (DESIGN "Welding").
#[derive(Clone, Debug, PartialEq)]
pub struct UploadLayout {
    pub vertex_count: usize,
    /// The uploaded index buffer, all triangles, including ones welding collapses.
    pub triangles: Vec<[u32; 3]>,
}

/// n poses sharing one welded connectivity, one of them the reference pose R.
///
/// Positions are welded: `pose(p)[v]` for welded vertex `v`. The map back to the
/// uploaded layout is kept (`uploaded_positions`).
#[derive(Clone, Debug)]
pub struct PoseSet {
    names: Vec<String>,
    reference: usize,
    layout: UploadLayout,
    weld: WeldMap,
    /// Welded triangle of each uploaded triangle; `None` where welding collapsed it.
    welded_triangle_of_uploaded: Vec<Option<u32>>,
    topology: Arc<Topology>,
    poses: Vec<Vec<Point>>,
}

impl PoseSet {
    /// Bytes held on the heap (poses, layouts, weld map, topology), for cache accounting.
    pub fn heap_bytes(&self) -> usize {
        self.poses
            .iter()
            .map(|p| p.capacity() * std::mem::size_of::<Point>())
            .sum::<usize>()
            + self.layout.triangles.capacity() * 12
            + self.welded_triangle_of_uploaded.capacity() * 8
            + (self.weld.welded_of_uploaded.capacity() + self.weld.representative.capacity()) * 4
            + self.topology.heap_bytes()
    }

    /// Validates the poses (same vertex count and index buffer, finite positions,
    /// indices in range), welds them and builds the welded topology.
    pub fn new(meshes: Vec<NamedMesh>, reference: usize) -> Result<PoseSet, PoseSetError> {
        Self::with_params(meshes, reference, &WeldParams::default())
    }

    pub fn with_params(
        meshes: Vec<NamedMesh>,
        reference: usize,
        params: &WeldParams,
    ) -> Result<PoseSet, PoseSetError> {
        let first = meshes.first().ok_or(PoseSetError::NoPoses)?;
        if reference >= meshes.len() {
            return Err(PoseSetError::Reference {
                reference,
                count: meshes.len(),
            });
        }
        let vertex_count = first.mesh.positions.len();
        let triangles = first.mesh.triangles.clone();
        for (p, m) in meshes.iter().enumerate() {
            validate_pose(p, m, first, vertex_count, &triangles)?;
        }
        let names: Vec<String> = meshes.iter().map(|m| m.name.clone()).collect();
        let uploaded: Vec<Vec<Point>> = meshes.into_iter().map(|m| m.mesh.positions).collect();
        let weld_map = weld(&uploaded, params);

        let mut welded_triangles = Vec::with_capacity(triangles.len());
        let mut welded_triangle_of_uploaded = Vec::with_capacity(triangles.len());
        for t in &triangles {
            let w = t.map(|v| weld_map.welded_of_uploaded[v as usize]);
            if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
                welded_triangle_of_uploaded.push(None);
            } else {
                welded_triangle_of_uploaded.push(Some(welded_triangles.len() as u32));
                welded_triangles.push(w);
            }
        }
        let poses = uploaded
            .iter()
            .map(|pose| {
                weld_map
                    .representative
                    .iter()
                    .map(|&u| pose[u as usize])
                    .collect()
            })
            .collect();
        let topology = Arc::new(Topology::new(weld_map.welded_count(), welded_triangles));
        Ok(PoseSet {
            names,
            reference,
            layout: UploadLayout {
                vertex_count,
                triangles,
            },
            weld: weld_map,
            welded_triangle_of_uploaded,
            topology,
            poses,
        })
    }

    pub fn pose_count(&self) -> usize {
        self.poses.len()
    }
    /// Index of the reference pose R.
    pub fn reference(&self) -> usize {
        self.reference
    }
    pub fn names(&self) -> &[String] {
        &self.names
    }
    /// Welded positions of pose `p`.
    pub fn pose(&self, p: usize) -> &[Point] {
        &self.poses[p]
    }
    pub fn poses(&self) -> &[Vec<Point>] {
        &self.poses
    }
    /// The welded connectivity shared by all poses.
    pub fn topology(&self) -> &Arc<Topology> {
        &self.topology
    }
    pub fn layout(&self) -> &UploadLayout {
        &self.layout
    }
    pub fn weld_map(&self) -> &WeldMap {
        &self.weld
    }
    /// Welded triangle of each uploaded triangle, `None` where welding collapsed it.
    pub fn welded_triangle_of_uploaded(&self) -> &[Option<u32>] {
        &self.welded_triangle_of_uploaded
    }
    /// Uploaded triangles that welding collapsed (two corners became one vertex).
    pub fn collapsed_triangle_count(&self) -> usize {
        self.welded_triangle_of_uploaded
            .iter()
            .filter(|t| t.is_none())
            .count()
    }
    /// Writes welded positions back in the uploaded vertex order and count.
    pub fn uploaded_positions(&self, welded: &[Point]) -> Vec<Point> {
        self.weld
            .welded_of_uploaded
            .iter()
            .map(|&w| welded[w as usize])
            .collect()
    }
    /// Bounding box of pose `p`.
    pub fn bbox(&self, p: usize) -> Aabb {
        // A PoseSet has at least one triangle, hence at least three vertices.
        Aabb::of(&self.poses[p]).unwrap_or(Aabb {
            min: [0.0; 3],
            max: [0.0; 3],
        })
    }
    /// Groups of poses whose welded positions are identical (only groups of two or more).
    pub fn identical_poses(&self) -> Vec<Vec<usize>> {
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for p in 0..self.poses.len() {
            match groups
                .iter_mut()
                .find(|g| self.poses[g[0]] == self.poses[p])
            {
                Some(g) => g.push(p),
                None => groups.push(vec![p]),
            }
        }
        groups.retain(|g| g.len() > 1);
        groups
    }
}

fn validate_pose(
    p: usize,
    m: &NamedMesh,
    first: &NamedMesh,
    vertex_count: usize,
    triangles: &[[u32; 3]],
) -> Result<(), PoseSetError> {
    if m.mesh.triangles.is_empty() {
        return Err(PoseSetError::Empty {
            pose: p,
            name: m.name.clone(),
        });
    }
    if m.mesh.positions.len() != vertex_count {
        return Err(PoseSetError::VertexCount {
            pose: p,
            name: m.name.clone(),
            first: first.name.clone(),
            found: m.mesh.positions.len(),
            expected: vertex_count,
        });
    }
    if m.mesh.triangles != triangles {
        let t = (0..m.mesh.triangles.len().max(triangles.len()))
            .find(|&t| m.mesh.triangles.get(t) != triangles.get(t))
            .unwrap_or(0);
        return Err(PoseSetError::Connectivity {
            pose: p,
            name: m.name.clone(),
            first: first.name.clone(),
            triangle: t,
            found: m.mesh.triangles.get(t).copied(),
            expected: triangles.get(t).copied(),
        });
    }
    // Later poses share pose 0's index buffer (checked above): range-check it once.
    for (t, tri) in m.mesh.triangles.iter().enumerate().filter(|_| p == 0) {
        if let Some(&index) = tri.iter().find(|&&v| v as usize >= vertex_count) {
            return Err(PoseSetError::IndexOutOfRange {
                pose: p,
                name: m.name.clone(),
                triangle: t,
                index,
                count: vertex_count,
            });
        }
    }
    for (v, x) in m.mesh.positions.iter().enumerate() {
        if let Some(&value) = x.iter().find(|c| !c.is_finite()) {
            return Err(PoseSetError::NonFinite {
                pose: p,
                name: m.name.clone(),
                vertex: v,
                value,
            });
        }
    }
    Ok(())
}
