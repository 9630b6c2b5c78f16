//! The signed volume a triangle mesh encloses, an open one's with each boundary loop
//! capped by a fan to the loop's centroid (so the volume does not depend on where the
//! origin is, and a frame's change of it is the shape's).

use std::collections::HashMap;

use crate::math::{Point, Vector};
use crate::union_find::UnionFind;

/// Signed volume enclosed by `triangles` in positions `x` (positive for a closed,
/// outward-oriented surface): Σ a·(b × c) / 6.
pub fn signed_volume(triangles: &[[u32; 3]], x: &[Point]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

/// The caps of a surface's boundary loops: each boundary edge i→j (as its one triangle
/// runs it) closed by the triangle (j, i, c), c the centroid of its loop's vertices.
/// Empty for a closed surface.
#[derive(Clone, Debug, Default)]
pub struct Caps {
    /// The boundary half-edges, grouped by loop: loop ℓ's are `edges[edge_start[ℓ]..]`.
    edges: Vec<[u32; 2]>,
    edge_start: Vec<u32>,
    /// Loop ℓ's vertices, each once: `vertices[vertex_start[ℓ]..]`.
    vertices: Vec<u32>,
    vertex_start: Vec<u32>,
}

impl Caps {
    /// The caps of `triangles`' boundary (`vertex_count` vertices); `None` when an edge
    /// has more than two triangles or two triangles run an edge the same way (no
    /// inside to measure).
    pub fn new(triangles: &[[u32; 3]], vertex_count: usize) -> Option<Caps> {
        // Each undirected edge: the directed edge first seen, and how often it was.
        let mut seen: HashMap<(u32, u32), ([u32; 2], u32)> = HashMap::new();
        for t in triangles {
            for k in 0..3 {
                let (i, j) = (t[k], t[(k + 1) % 3]);
                let e = seen.entry((i.min(j), i.max(j))).or_insert(([i, j], 0));
                if e.1 == 1 && e.0 == [i, j] {
                    return None;
                }
                e.1 += 1;
            }
        }
        let mut boundary: Vec<[u32; 2]> = Vec::new();
        for (half, count) in seen.into_values() {
            match count {
                1 => boundary.push(half),
                2 => {}
                _ => return None,
            }
        }
        boundary.sort_unstable();
        let mut loops = UnionFind::new(vertex_count);
        for &[i, j] in &boundary {
            loops.union(i as usize, j as usize);
        }
        let mut keyed: Vec<(usize, [u32; 2])> = boundary
            .iter()
            .map(|&e| (loops.find(e[0] as usize), e))
            .collect();
        keyed.sort_unstable();
        let mut members: Vec<(usize, u32)> = boundary
            .iter()
            .flat_map(|e| *e)
            .map(|v| (loops.find(v as usize), v))
            .collect();
        members.sort_unstable();
        members.dedup();
        let mut caps = Caps::default();
        for (k, &(root, e)) in keyed.iter().enumerate() {
            if k == 0 || keyed[k - 1].0 != root {
                caps.edge_start.push(caps.edges.len() as u32);
            }
            caps.edges.push(e);
        }
        caps.edge_start.push(caps.edges.len() as u32);
        for (k, &(root, v)) in members.iter().enumerate() {
            if k == 0 || members[k - 1].0 != root {
                caps.vertex_start.push(caps.vertices.len() as u32);
            }
            caps.vertices.push(v);
        }
        caps.vertex_start.push(caps.vertices.len() as u32);
        Some(caps)
    }

    /// Number of boundary loops.
    pub fn loops(&self) -> usize {
        self.edge_start.len().saturating_sub(1)
    }

    /// Loop ℓ's boundary half-edges and vertices.
    fn ring(&self, l: usize) -> (&[[u32; 2]], &[u32]) {
        let (e0, e1) = (self.edge_start[l] as usize, self.edge_start[l + 1] as usize);
        let (v0, v1) = (
            self.vertex_start[l] as usize,
            self.vertex_start[l + 1] as usize,
        );
        (&self.edges[e0..e1], &self.vertices[v0..v1])
    }

    fn centroid(x: &[Point], vertices: &[u32]) -> Vector {
        vertices
            .iter()
            .map(|&v| x[v as usize].coords)
            .sum::<Vector>()
            / vertices.len() as f64
    }

    /// Six times the caps' signed volume at `x`.
    pub fn volume6(&self, x: &[Point]) -> f64 {
        (0..self.loops())
            .map(|l| {
                let (edges, vertices) = self.ring(l);
                let c = Self::centroid(x, vertices);
                edges
                    .iter()
                    .map(|&[i, j]| x[j as usize].coords.dot(&x[i as usize].coords.cross(&c)))
                    .sum::<f64>()
            })
            .sum()
    }

    /// Adds `scale` × the gradient of [`Caps::volume6`] at `x` to `g` (the centroid's
    /// share spread evenly over its loop's vertices).
    pub fn add_gradient6(&self, x: &[Point], scale: f64, g: &mut [Vector]) {
        self.each_gradient6(x, |v, d| g[v] += d * scale);
    }

    /// The gradient of [`Caps::volume6`] at `x` dotted with `step`, without a vector of
    /// the gradient (a frame's volume hold asks for it).
    pub fn gradient6_along(&self, x: &[Point], step: &[Vector]) -> f64 {
        let mut along = 0.0;
        self.each_gradient6(x, |v, d| along += d.dot(&step[v]));
        along
    }

    /// Calls `f(vertex, part of the gradient)` for each term of [`Caps::volume6`]'s
    /// gradient at `x`.
    fn each_gradient6(&self, x: &[Point], mut f: impl FnMut(usize, Vector)) {
        for l in 0..self.loops() {
            let (edges, vertices) = self.ring(l);
            let c = Self::centroid(x, vertices);
            let mut dc = Vector::zeros();
            for &[i, j] in edges {
                let (pi, pj) = (x[i as usize].coords, x[j as usize].coords);
                f(j as usize, pi.cross(&c));
                f(i as usize, c.cross(&pj));
                dc += pj.cross(&pi);
            }
            let share = dc / vertices.len() as f64;
            for &v in vertices {
                f(v as usize, share);
            }
        }
    }
}

/// The volume `triangles` enclose at `x` with their boundary `caps`.
pub fn enclosed_volume(triangles: &[[u32; 3]], caps: &Caps, x: &[Point]) -> f64 {
    signed_volume(triangles, x) + caps.volume6(x) / 6.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_top_open() -> (Vec<[u32; 3]>, Vec<Point>) {
        let x = (0..8)
            .map(|i| Point::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        // Outward faces of the unit cube without its top (z = 1).
        let tris = vec![
            [0, 2, 1],
            [1, 2, 3], // bottom
            [0, 1, 5],
            [0, 5, 4], // y = 0
            [2, 6, 7],
            [2, 7, 3], // y = 1
            [0, 4, 6],
            [0, 6, 2], // x = 0
            [1, 3, 7],
            [1, 7, 5], // x = 1
        ];
        (tris, x)
    }

    #[test]
    fn an_open_box_capped_holds_its_volume_wherever_it_stands() {
        let (tris, x) = cube_top_open();
        let caps = Caps::new(&tris, 8).unwrap();
        assert_eq!(caps.loops(), 1);
        assert!((enclosed_volume(&tris, &caps, &x) - 1.0).abs() < 1e-12);
        let moved: Vec<Point> = x.iter().map(|p| p + Vector::new(3.0, -7.0, 2.0)).collect();
        assert!((enclosed_volume(&tris, &caps, &moved) - 1.0).abs() < 1e-12);
        assert!(
            (signed_volume(&tris, &moved) - 1.0).abs() > 0.5,
            "uncapped, the open box's volume depends on the origin"
        );
        let closed = Caps::new(&[[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]], 4).unwrap();
        assert_eq!(closed.loops(), 0);
        assert!(
            Caps::new(&[[0, 1, 2], [0, 1, 3]], 4).is_none(),
            "edge 0→1 run twice"
        );
    }

    #[test]
    fn the_caps_gradient_is_its_derivative() {
        let (tris, mut x) = cube_top_open();
        x[5].z += 0.3;
        x[6].x -= 0.2;
        let caps = Caps::new(&tris, 8).unwrap();
        let mut g = vec![Vector::zeros(); 8];
        caps.add_gradient6(&x, 1.0, &mut g);
        for v in 0..8 {
            for c in 0..3 {
                let h = 1e-6;
                let (mut up, mut down) = (x.clone(), x.clone());
                up[v][c] += h;
                down[v][c] -= h;
                let fd = (caps.volume6(&up) - caps.volume6(&down)) / (2.0 * h);
                assert!(
                    (fd - g[v][c]).abs() < 1e-6,
                    "vertex {v} axis {c}: {} vs {fd}",
                    g[v][c]
                );
            }
        }
    }
}
