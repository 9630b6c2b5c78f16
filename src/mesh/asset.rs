//! The input asset an output is written back into (DESIGN "Round trip"): a glTF
//! document with everything it holds besides the deformed mesh's positions, or an OBJ's
//! text with its `vt`, materials and face layout. Read by `import::read_asset`, written
//! by `export::Output`.

use serde_json::{Map, Value};

use crate::math::{Matrix4, Vector};

/// What an input carries that the pose set does not, and what reading it noticed.
#[derive(Clone, Debug)]
pub struct Asset {
    pub(crate) kind: AssetKind,
    /// Per uploaded vertex, the normal group: vertices of one group share their written
    /// normal. A welded vertex is one group, split where the input's own normals differ
    /// (a hard edge stays hard, a UV seam does not show).
    pub(crate) groups: Vec<u32>,
    pub(crate) group_count: usize,
    /// What is not passed through, in words (tangents dropped, an image left by URI).
    pub warnings: Vec<String>,
}

#[derive(Clone, Debug)]
pub(crate) enum AssetKind {
    Gltf(GltfAsset),
    Obj(ObjAsset),
}

/// A glTF input kept whole.
#[derive(Clone, Debug)]
pub(crate) struct GltfAsset {
    /// The input's JSON, every buffer merged into buffer 0 (a glb's BIN chunk) and
    /// images given beside it embedded.
    pub root: Map<String, Value>,
    pub bin: Vec<u8>,
    /// Length of the input's JSON text (the document's size in memory is about 3×).
    pub json_bytes: usize,
    /// The deformed mesh.
    pub mesh: usize,
    pub prims: Vec<GltfPrim>,
    /// Nodes that instance the mesh; the first placed the poses in the world.
    pub instances: Vec<usize>,
    /// Nodes whose input animation is dropped: the frames replace it (the skin's joints,
    /// the instances and their ancestors).
    pub frozen: Vec<bool>,
    /// World → the mesh's local space (inverse world matrix of the first instance).
    pub to_local: Matrix4,
}

/// One primitive of the deformed mesh: its uploaded vertices are `start..start + count`.
#[derive(Clone, Debug)]
pub(crate) struct GltfPrim {
    pub start: usize,
    pub count: usize,
    /// TEXCOORD_0 of a primitive whose TANGENT is recomputed per frame.
    pub tangent_uv: Option<Vec<[f32; 2]>>,
}

/// An OBJ input kept as its statements.
#[derive(Clone, Debug)]
pub(crate) struct ObjAsset {
    pub lines: Vec<ObjLine>,
    /// `vt` values (u, v) in file order.
    pub uvs: Vec<[f32; 2]>,
    /// glb vertices when the OBJ has `vt`: one per distinct (vertex, vt) corner, first
    /// use first; the triangles over them, in the order of the uploaded triangles.
    pub corners: Vec<(u32, Option<u32>)>,
    pub corner_triangles: Vec<[u32; 3]>,
}

#[derive(Clone, Debug)]
pub(crate) enum ObjLine {
    /// A `v` line: its position comes from the frame; `extra` is what followed x y z
    /// (a w, or vertex colours), verbatim.
    Vertex { extra: String },
    /// An `f` line: per corner the vertex (0-based, absolute) and the `vt` text as given.
    Face { corners: Vec<(u32, Option<String>)> },
    /// Anything else but `vn` (written anew, one per vertex), verbatim.
    Verbatim(String),
}

impl Asset {
    pub(crate) fn new(
        kind: AssetKind,
        welded_of_uploaded: &[u32],
        input_normals: &[Option<Vector>],
        warnings: Vec<String>,
    ) -> Asset {
        let (groups, group_count) = normal_groups(welded_of_uploaded, input_normals);
        Asset {
            kind,
            groups,
            group_count,
            warnings,
        }
    }

    /// Heap bytes held (the document and its buffer, or the OBJ's statements), for the
    /// cache's accounting.
    pub fn heap_bytes(&self) -> usize {
        let kind = match &self.kind {
            AssetKind::Gltf(g) => {
                g.bin.capacity()
                    + g.json_bytes * 3
                    + g.prims
                        .iter()
                        .map(|p| p.tangent_uv.as_ref().map_or(0, |u| u.capacity() * 8))
                        .sum::<usize>()
            }
            AssetKind::Obj(o) => {
                o.lines.len() * 48
                    + o.uvs.capacity() * 8
                    + o.corners.capacity() * 8
                    + o.corner_triangles.capacity() * 12
            }
        };
        kind + self.groups.capacity() * 4
    }
}

/// Two uploaded copies of one welded vertex share a normal unless both have input
/// normals more than ~2.5° apart.
const SAME_NORMAL_COS: f64 = 0.999;

/// The normal group of each uploaded vertex, and how many groups there are.
pub(crate) fn normal_groups(
    welded_of_uploaded: &[u32],
    input_normals: &[Option<Vector>],
) -> (Vec<u32>, usize) {
    let welded = welded_of_uploaded
        .iter()
        .map(|&w| w as usize + 1)
        .max()
        .unwrap_or(0);
    // Per welded vertex, its groups so far with the normal each stands for.
    let mut seen: Vec<Vec<(u32, Option<Vector>)>> = vec![Vec::new(); welded];
    let mut groups = Vec::with_capacity(welded_of_uploaded.len());
    let mut count = 0u32;
    for (u, &w) in welded_of_uploaded.iter().enumerate() {
        let n = input_normals
            .get(u)
            .copied()
            .flatten()
            .and_then(|n| n.try_normalize(1e-12));
        let here = &mut seen[w as usize];
        let found = here.iter().find(|(_, m)| match (n, m) {
            (Some(n), Some(m)) => n.dot(m) >= SAME_NORMAL_COS,
            _ => true,
        });
        let g = match found {
            Some(&(g, _)) => g,
            None => {
                here.push((count, n));
                count += 1;
                count - 1
            }
        };
        groups.push(g);
    }
    (groups, count as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seams_share_a_normal_and_hard_edges_keep_theirs() {
        // Uploaded 0 and 1 are one welded vertex with one normal (a UV seam); 2 and 3
        // are one welded vertex with normals 90° apart (a hard edge); 4 has none.
        let welded = [0, 0, 1, 1, 1];
        let z = Some(Vector::z());
        let x = Some(Vector::x());
        let (g, n) = normal_groups(&welded, &[z, z, z, x, None]);
        assert_eq!(g[0], g[1]);
        assert_ne!(g[2], g[3]);
        assert_eq!(g[4], g[2], "no input normal: the first group of its vertex");
        assert_eq!(n, 3);
    }
}
