//! TANGENT recomputed for a written frame: MikkTSpace (the glTF reference) over one
//! primitive's triangles, from its positions, written normals and TEXCOORD_0.

use crate::math::{Point, Vector};

/// One primitive's geometry in its own vertex numbering (`first` is subtracted).
struct Primitive<'a> {
    positions: &'a [Point],
    normals: &'a [Vector],
    uvs: &'a [[f32; 2]],
    triangles: &'a [[u32; 3]],
    first: u32,
    tangents: Vec<[f32; 4]>,
}

impl Primitive<'_> {
    fn vertex(&self, face: usize, vert: usize) -> usize {
        (self.triangles[face][vert] - self.first) as usize
    }
}

impl bevy_mikktspace::Geometry for Primitive<'_> {
    fn num_faces(&self) -> usize {
        self.triangles.len()
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        let p = self.positions[self.vertex(face, vert)];
        [p.x as f32, p.y as f32, p.z as f32]
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        let n = self.normals[self.vertex(face, vert)];
        [n.x as f32, n.y as f32, n.z as f32]
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        self.uvs
            .get(self.vertex(face, vert))
            .copied()
            .unwrap_or([0.0; 2])
    }
    fn set_tangent_encoded(&mut self, tangent: [f32; 4], face: usize, vert: usize) {
        let v = self.vertex(face, vert);
        self.tangents[v] = tangent;
    }
}

/// Tangents (xyz unit, w the bitangent's sign) of the vertices `first..first + n`, whose
/// triangles (numbered in the whole layout) are `triangles`. Corners of one vertex that
/// MikkTSpace would split keep the last; a vertex on no triangle gets +X.
pub(crate) fn tangents(
    positions: &[Point],
    normals: &[Vector],
    uvs: &[[f32; 2]],
    triangles: &[[u32; 3]],
    first: u32,
) -> Vec<[f32; 4]> {
    let mut p = Primitive {
        positions,
        normals,
        uvs,
        triangles,
        first,
        tangents: vec![[1.0, 0.0, 0.0, 1.0]; positions.len()],
    };
    if !bevy_mikktspace::generate_tangents(&mut p) {
        // Degenerate UVs everywhere: any unit tangent orthogonal to the normal is valid.
        for (t, n) in p.tangents.iter_mut().zip(normals) {
            let a = if n.x.abs() < 0.9 {
                Vector::x()
            } else {
                Vector::y()
            };
            let u = (a - n * n.dot(&a)).normalize();
            *t = [u.x as f32, u.y as f32, u.z as f32, 1.0];
        }
    }
    p.tangents
}
