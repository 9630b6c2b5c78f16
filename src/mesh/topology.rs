//! Connectivity of a triangle mesh, shared by all poses of a [`PoseSet`](super::PoseSet).
//!
//! Real exports are not always manifold: an edge may have one triangle (boundary),
//! two (manifold) or more (non-manifold). All three are kept; nothing here panics
//! on them.

use rustc_hash::FxHashMap as HashMap;

/// Edges, their triangles, triangle adjacency and connected pieces of one index buffer.
///
/// Indexing: `edges[e]` is `[a, b]` with `a < b`; `triangle_edges[t][k]` is the edge
/// opposite corner `k` of triangle `t` (between corners `k+1` and `k+2`).
#[derive(Clone, Debug)]
pub struct Topology {
    vertex_count: usize,
    triangles: Vec<[u32; 3]>,
    edges: Vec<[u32; 2]>,
    triangle_edges: Vec<[u32; 3]>,
    /// CSR: the triangles of edge `e` are `edge_tris[edge_tri_start[e]..edge_tri_start[e+1]]`.
    edge_tri_start: Vec<u32>,
    edge_tris: Vec<u32>,
    /// Connected piece per vertex (`u32::MAX` for a vertex no triangle uses).
    vertex_piece: Vec<u32>,
    /// Connected piece per triangle.
    triangle_piece: Vec<u32>,
    piece_count: usize,
}

impl Topology {
    /// Bytes held on the heap (for cache accounting).
    pub fn heap_bytes(&self) -> usize {
        (self.triangles.capacity() + self.triangle_edges.capacity()) * 12
            + self.edges.capacity() * 8
            + (self.edge_tri_start.capacity()
                + self.edge_tris.capacity()
                + self.vertex_piece.capacity()
                + self.triangle_piece.capacity())
                * 4
    }

    /// Builds the topology. Every index must be `< vertex_count` and no triangle may
    /// repeat a vertex (the caller validates and drops such triangles first).
    pub fn new(vertex_count: usize, triangles: Vec<[u32; 3]>) -> Topology {
        debug_assert!(triangles
            .iter()
            .all(|t| t.iter().all(|&v| (v as usize) < vertex_count)
                && t[0] != t[1]
                && t[1] != t[2]
                && t[0] != t[2]));
        let mut edge_index: HashMap<(u32, u32), u32> =
            HashMap::with_capacity_and_hasher(triangles.len() * 2, Default::default());
        let mut edges = Vec::with_capacity(triangles.len() * 3 / 2 + 1);
        let mut triangle_edges = Vec::with_capacity(triangles.len());
        for t in &triangles {
            let mut te = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (t[(k + 1) % 3], t[(k + 2) % 3]);
                let key = (a.min(b), a.max(b));
                let next = edges.len() as u32;
                let e = *edge_index.entry(key).or_insert(next);
                if e == next {
                    edges.push([key.0, key.1]);
                }
                te[k] = e;
            }
            triangle_edges.push(te);
        }

        // CSR edge → triangles.
        let mut counts = vec![0u32; edges.len() + 1];
        for te in &triangle_edges {
            for &e in te {
                counts[e as usize + 1] += 1;
            }
        }
        for e in 0..edges.len() {
            counts[e + 1] += counts[e];
        }
        let edge_tri_start = counts.clone();
        let mut fill = counts;
        let mut edge_tris = vec![0u32; triangle_edges.len() * 3];
        for (t, te) in triangle_edges.iter().enumerate() {
            for &e in te {
                edge_tris[fill[e as usize] as usize] = t as u32;
                fill[e as usize] += 1;
            }
        }

        let (vertex_piece, triangle_piece, piece_count) = pieces(vertex_count, &triangles);
        Topology {
            vertex_count,
            triangles,
            edges,
            triangle_edges,
            edge_tri_start,
            edge_tris,
            vertex_piece,
            triangle_piece,
            piece_count,
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }
    /// The three edges of triangle `t`, opposite its corners 0, 1, 2.
    pub fn triangle_edges(&self, t: usize) -> [u32; 3] {
        self.triangle_edges[t]
    }
    /// The triangles that contain edge `e` (one: boundary, two: manifold, more: non-manifold).
    pub fn edge_triangles(&self, e: usize) -> &[u32] {
        &self.edge_tris[self.edge_tri_start[e] as usize..self.edge_tri_start[e + 1] as usize]
    }
    /// Triangles sharing an edge with `t`, each once, in edge order.
    pub fn triangle_neighbors(&self, t: usize) -> impl Iterator<Item = u32> + '_ {
        self.triangle_edges[t].into_iter().flat_map(move |e| {
            self.edge_triangles(e as usize)
                .iter()
                .copied()
                .filter(move |&o| o as usize != t)
        })
    }
    pub fn boundary_edge_count(&self) -> usize {
        (0..self.edges.len())
            .filter(|&e| self.edge_triangles(e).len() == 1)
            .count()
    }
    pub fn non_manifold_edge_count(&self) -> usize {
        (0..self.edges.len())
            .filter(|&e| self.edge_triangles(e).len() > 2)
            .count()
    }
    /// Number of connected pieces (triangles joined through shared vertices).
    pub fn piece_count(&self) -> usize {
        self.piece_count
    }
    /// Connected piece of each triangle.
    pub fn triangle_pieces(&self) -> &[u32] {
        &self.triangle_piece
    }
    /// Connected piece of each vertex, `None` for a vertex no triangle uses.
    pub fn vertex_piece(&self, v: usize) -> Option<u32> {
        let p = self.vertex_piece[v];
        (p != u32::MAX).then_some(p)
    }
    /// Vertices that no triangle uses.
    pub fn unreferenced_vertex_count(&self) -> usize {
        self.vertex_piece.iter().filter(|&&p| p == u32::MAX).count()
    }
}

/// Connected pieces through shared vertices (union–find), numbered in order of first
/// appearance so the numbering is deterministic.
fn pieces(vertex_count: usize, triangles: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>, usize) {
    let mut sets = crate::union_find::UnionFind::new(vertex_count);
    for t in triangles {
        for &v in &t[1..] {
            sets.union(t[0] as usize, v as usize);
        }
    }
    let mut root_piece = vec![u32::MAX; vertex_count];
    let mut vertex_piece = vec![u32::MAX; vertex_count];
    let mut triangle_piece = Vec::with_capacity(triangles.len());
    let mut count = 0u32;
    for t in triangles {
        let r = sets.find(t[0] as usize);
        if root_piece[r] == u32::MAX {
            root_piece[r] = count;
            count += 1;
        }
        let p = root_piece[r];
        triangle_piece.push(p);
        for &v in t {
            vertex_piece[v as usize] = p;
        }
    }
    (vertex_piece, triangle_piece, count as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Vec<[u32; 3]> {
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]]
    }

    #[test]
    fn closed_tetrahedron_has_six_manifold_edges_and_one_piece() {
        let t = Topology::new(4, tetrahedron());
        assert_eq!(t.edges().len(), 6);
        assert_eq!(t.boundary_edge_count(), 0);
        assert_eq!(t.non_manifold_edge_count(), 0);
        assert_eq!(t.piece_count(), 1);
        assert_eq!(t.triangle_neighbors(0).count(), 3);
    }

    #[test]
    fn fin_edge_is_non_manifold_and_pieces_are_counted() {
        // Three triangles on edge (0,1) plus a separate triangle.
        let t = Topology::new(7, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [5, 6, 4]]);
        assert_eq!(t.non_manifold_edge_count(), 1);
        assert_eq!(t.piece_count(), 1, "vertex 4 joins the last triangle");
        let t = Topology::new(8, vec![[0, 1, 2], [5, 6, 7]]);
        assert_eq!(t.piece_count(), 2);
        assert_eq!(t.boundary_edge_count(), 6);
        assert_eq!(t.unreferenced_vertex_count(), 2);
        assert_eq!(t.vertex_piece(3), None);
        assert_eq!(t.triangle_pieces(), &[0, 1]);
    }
}
