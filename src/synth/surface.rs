//! The skin of a synthetic character: the zero set of a smooth union of capsules,
//! polygonized by marching tetrahedra on a regular grid (welded, watertight and
//! manifold by construction), then relaxed along the surface for even triangles.

use std::collections::HashMap;

use super::skeleton::Skeleton;
use crate::math::{Point, Vector};

/// Polynomial smooth minimum (C¹) of width `k`.
fn smin(a: f64, b: f64, k: f64) -> f64 {
    if k <= 0.0 {
        return a.min(b);
    }
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// Signed distance-like field of the character: negative inside.
pub(crate) fn field(sk: &Skeleton, p: &Point) -> f64 {
    sk.parts
        .iter()
        .map(|part| part.distance(p))
        .fold(f64::INFINITY, |acc, d| {
            if acc.is_infinite() {
                d
            } else {
                smin(acc, d, sk.blend)
            }
        })
}

fn gradient(sk: &Skeleton, p: &Point, eps: f64) -> Vector {
    let d = |v: Vector| field(sk, &(p + v)) - field(sk, &(p - v));
    Vector::new(
        d(Vector::x() * eps),
        d(Vector::y() * eps),
        d(Vector::z() * eps),
    ) / (2.0 * eps)
}

/// The six Kuhn tetrahedra of a cube (corner bits: x = 1, y = 2, z = 4); they share
/// the main diagonal and tile the grid conformingly.
const KUHN: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Polygonizes the character with cells of size `cell`, then runs `relax` rounds of
/// tangential smoothing. Returns welded positions and outward-facing triangles.
pub(crate) fn polygonize(sk: &Skeleton, cell: f64, relax: usize) -> (Vec<Point>, Vec<[u32; 3]>) {
    let grid = Grid::around(sk, cell);
    let value = grid.sample(sk);
    let (mut positions, triangles) = grid.march(&value);
    relax_on_surface(sk, &mut positions, &triangles, relax, cell);
    (positions, triangles)
}

/// The cubic grid the field is sampled on: `dims` nodes from `origin`, `cell` apart.
struct Grid {
    origin: Vector,
    cell: f64,
    dims: [usize; 3],
}

impl Grid {
    /// A grid covering every part, with room for the blend.
    fn around(sk: &Skeleton, cell: f64) -> Grid {
        let mut lo = Vector::repeat(f64::INFINITY);
        let mut hi = Vector::repeat(f64::NEG_INFINITY);
        for p in &sk.parts {
            for e in [p.a, p.b] {
                lo = lo.inf(&(e.coords - Vector::repeat(p.radius)));
                hi = hi.sup(&(e.coords + Vector::repeat(p.radius)));
            }
        }
        let pad = 2.0 * cell + sk.blend;
        Grid {
            origin: lo - Vector::repeat(pad),
            cell,
            dims: std::array::from_fn(|k| {
                (((hi[k] - lo[k] + 2.0 * pad) / cell).ceil() as usize).max(1) + 1
            }),
        }
    }

    fn node(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    fn at(&self, i: usize, j: usize, k: usize) -> Point {
        Point::from(self.origin + Vector::new(i as f64, j as f64, k as f64) * self.cell)
    }

    /// The field at every node, kept away from zero so no surface vertex sits on a node
    /// (which would make slivers and zero-length edges).
    fn sample(&self, sk: &Skeleton) -> Vec<f64> {
        let guard = 0.05 * self.cell;
        let [nx, ny, nz] = self.dims;
        let mut value = vec![0.0; nx * ny * nz];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let f = field(sk, &self.at(i, j, k));
                    value[self.node(i, j, k)] = if f.abs() < guard { guard } else { f };
                }
            }
        }
        value
    }

    /// The zero set by marching tetrahedra (each cube cut into Kuhn's six), welded
    /// along grid edges, triangles facing outward.
    fn march(&self, value: &[f64]) -> (Vec<Point>, Vec<[u32; 3]>) {
        let mut surface = Surface::default();
        let [nx, ny, nz] = self.dims;
        for k in 0..nz - 1 {
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let corner = |b: usize| (i + (b & 1), j + ((b >> 1) & 1), k + ((b >> 2) & 1));
                    let ids: [usize; 8] = std::array::from_fn(|b| {
                        let (x, y, z) = corner(b);
                        self.node(x, y, z)
                    });
                    if ids.iter().all(|&n| value[n] > 0.0) || ids.iter().all(|&n| value[n] < 0.0) {
                        continue;
                    }
                    for tet in KUHN {
                        let v = tet.map(|b| ids[b]);
                        let p = tet.map(|b| {
                            let (x, y, z) = corner(b);
                            self.at(x, y, z)
                        });
                        surface.tetrahedron(v, p, value);
                    }
                }
            }
        }
        (surface.positions, surface.triangles)
    }
}

/// The surface being built, one vertex per cut grid edge.
#[derive(Default)]
struct Surface {
    vertex_of_edge: HashMap<(usize, usize), u32>,
    positions: Vec<Point>,
    triangles: Vec<[u32; 3]>,
}

impl Surface {
    /// The piece of surface in one tetrahedron (nodes `v` at `p`): a triangle or a quad.
    fn tetrahedron(&mut self, v: [usize; 4], p: [Point; 4], value: &[f64]) {
        let inside: Vec<usize> = (0..4).filter(|&c| value[v[c]] < 0.0).collect();
        let outside: Vec<usize> = (0..4).filter(|&c| value[v[c]] > 0.0).collect();
        if inside.is_empty() || outside.is_empty() {
            return;
        }
        let dir = outside.iter().map(|&c| p[c].coords).sum::<Vector>() / outside.len() as f64
            - inside.iter().map(|&c| p[c].coords).sum::<Vector>() / inside.len() as f64;
        let mut edge_vertex = |a: usize, b: usize| -> u32 {
            let key = (v[a].min(v[b]), v[a].max(v[b]));
            let positions = &mut self.positions;
            *self.vertex_of_edge.entry(key).or_insert_with(|| {
                let (fa, fb) = (value[v[a]], value[v[b]]);
                let t = fa / (fa - fb);
                positions.push(p[a] + (p[b] - p[a]) * t);
                positions.len() as u32 - 1
            })
        };
        let polygon: Vec<u32> = match (inside.len(), outside.len()) {
            (1, 3) => outside.iter().map(|&o| edge_vertex(inside[0], o)).collect(),
            (3, 1) => inside.iter().map(|&i| edge_vertex(i, outside[0])).collect(),
            _ => {
                let (i0, i1, o0, o1) = (inside[0], inside[1], outside[0], outside[1]);
                vec![
                    edge_vertex(i0, o0),
                    edge_vertex(i0, o1),
                    edge_vertex(i1, o1),
                    edge_vertex(i1, o0),
                ]
            }
        };
        for w in 1..polygon.len() - 1 {
            let mut t = [polygon[0], polygon[w], polygon[w + 1]];
            let [a, b, c] = t.map(|x| self.positions[x as usize]);
            if (b - a).cross(&(c - a)).dot(&dir) < 0.0 {
                t.swap(1, 2);
            }
            self.triangles.push(t);
        }
    }
}

/// Moves each vertex halfway to its neighbours' mean, then back onto the zero set by
/// a Newton step along the field gradient: evens out marching-tetrahedra slivers.
fn relax_on_surface(
    sk: &Skeleton,
    positions: &mut [Point],
    triangles: &[[u32; 3]],
    rounds: usize,
    cell: f64,
) {
    let mut neighbors: Vec<Vec<u32>> = vec![Vec::new(); positions.len()];
    for t in triangles {
        for c in 0..3 {
            let (a, b) = (t[c], t[(c + 1) % 3]);
            if !neighbors[a as usize].contains(&b) {
                neighbors[a as usize].push(b);
            }
            if !neighbors[b as usize].contains(&a) {
                neighbors[b as usize].push(a);
            }
        }
    }
    let eps = cell * 1e-3;
    for _ in 0..rounds {
        let old = positions.to_vec();
        for (v, nb) in neighbors.iter().enumerate() {
            if nb.is_empty() {
                continue;
            }
            let mean = nb.iter().map(|&u| old[u as usize].coords).sum::<Vector>() / nb.len() as f64;
            let mut p = Point::from(old[v].coords * 0.5 + mean * 0.5);
            for _ in 0..2 {
                let g = gradient(sk, &p, eps);
                let g2 = g.norm_squared();
                if g2 > 1e-12 {
                    p -= g * (field(sk, &p) / g2);
                }
            }
            positions[v] = p;
        }
    }
}
