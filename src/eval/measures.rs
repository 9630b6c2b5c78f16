//! Quality measures of DESIGN ("Quality measures"): in-between error against ground
//! truth, edge-length and area distortion, boundary error.

use rayon::prelude::*;

use crate::geom::{crossing_pairs, enclosed_volume, rigid_fit, triangle_normal, Caps};
use crate::math::{Aabb, Point, Vector};
use crate::mesh::Topology;

/// Mean vertex distance between `frame` and `truth` after the best rigid alignment of
/// the frame onto the truth, divided by `diagonal` (DESIGN: the bbox diagonal of F_0).
pub fn inbetween_error(frame: &[Point], truth: &[Point], diagonal: f64) -> f64 {
    let fit = rigid_fit(frame.iter().zip(truth).map(|(a, b)| (*a, *b, 1.0)));
    let sum: f64 = frame
        .iter()
        .zip(truth)
        .map(|(a, b)| (fit.apply(a) - b).norm())
        .sum();
    sum / frame.len().max(1) as f64 / diagonal
}

/// |x(δ) − lerp(x(0), x(1), δ)| / lerp(x(0), x(1), δ) of each `(x(0), x(1), x(δ))`,
/// skipping elements whose expected value is zero.
fn relative_deviations(
    values: impl Iterator<Item = (f64, f64, f64)>,
    delta: f64,
) -> impl Iterator<Item = f64> {
    values.filter_map(move |(a, b, x)| {
        let expect = a * (1.0 - delta) + b * delta;
        (expect > 0.0).then(|| (x - expect).abs() / expect)
    })
}

/// The mean of [`relative_deviations`].
fn mean_relative_deviation(values: impl Iterator<Item = (f64, f64, f64)>, delta: f64) -> f64 {
    let (sum, n) =
        relative_deviations(values, delta).fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
    sum / n.max(1) as f64
}

/// Each edge's length in the start, the end and the frame.
fn edge_lengths<'a>(
    topo: &'a Topology,
    start: &'a [Point],
    end: &'a [Point],
    frame: &'a [Point],
) -> impl Iterator<Item = (f64, f64, f64)> + 'a {
    let len = |x: &[Point], e: &[u32; 2]| (x[e[0] as usize] - x[e[1] as usize]).norm();
    topo.edges()
        .iter()
        .map(move |e| (len(start, e), len(end, e), len(frame, e)))
}

/// Mean over edges of |l(δ) − lerp(l(0), l(1), δ)| / lerp(l(0), l(1), δ).
pub fn edge_length_distortion(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
    delta: f64,
) -> f64 {
    mean_relative_deviation(edge_lengths(topo, start, end, frame), delta)
}

/// The same for triangle areas.
pub fn area_distortion(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
    delta: f64,
) -> f64 {
    let area = |x: &[Point], t: &[u32; 3]| {
        let [a, b, c] = t.map(|v| x[v as usize]);
        crate::geom::triangle_area(&a, &b, &c)
    };
    mean_relative_deviation(
        topo.triangles()
            .iter()
            .map(|t| (area(start, t), area(end, t), area(frame, t))),
        delta,
    )
}

/// Largest vertex distance between `frame` and `input`, divided by the input's bbox
/// diagonal (DESIGN: ≤ 1e-6 at δ = 0 and 1).
pub fn boundary_error(frame: &[Point], input: &[Point]) -> f64 {
    let diag = Aabb::of(input).map_or(1.0, |b| b.diagonal()).max(1e-300);
    frame
        .iter()
        .zip(input)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
        / diag
}

/// Unit normal of triangle `t` in `x` (zero for a degenerate one).
fn normal(x: &[Point], t: &[u32; 3]) -> Vector {
    let [a, b, c] = t.map(|v| x[v as usize]);
    triangle_normal(&a, &b, &c)
}

/// The angle between the normals of the two triangles of each interior manifold edge.
fn dihedral_angles<'a>(topo: &'a Topology, x: &'a [Point]) -> impl Iterator<Item = f64> + 'a {
    let tris = topo.triangles();
    (0..topo.edges().len()).filter_map(move |e| match topo.edge_triangles(e) {
        &[s, t] => {
            let (m, n) = (normal(x, &tris[s as usize]), normal(x, &tris[t as usize]));
            Some(m.cross(&n).norm().atan2(m.dot(&n)))
        }
        _ => None,
    })
}

/// Bending deviation: mean over interior edges of |θ(δ) − lerp(θ(0), θ(1), δ)|, θ the
/// dihedral angle (between the faces' normals, radians).
pub fn bending_deviation(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
    delta: f64,
) -> f64 {
    let (sum, n) = dihedral_angles(topo, start)
        .zip(dihedral_angles(topo, end))
        .zip(dihedral_angles(topo, frame))
        .fold((0.0, 0usize), |(sum, n), ((a, b), x)| {
            (sum + (x - (a * (1.0 - delta) + b * delta)).abs(), n + 1)
        });
    sum / n.max(1) as f64
}

/// Signed volume enclosed by the triangles (outward-oriented), an open surface's with
/// each boundary loop capped by a fan to its centroid ([`crate::geom::Caps`]); `None`
/// where an edge has more than two triangles or the orientation is not consistent.
pub fn volume(topo: &Topology, x: &[Point]) -> Option<f64> {
    let caps = Caps::new(topo.triangles(), topo.vertex_count())?;
    Some(enclosed_volume(topo.triangles(), &caps, x))
}

/// |V(δ) − lerp(V(0), V(1), δ)| / |lerp(V(0), V(1), δ)|, V the capped volume of
/// [`volume`]; 0 where it has none.
pub fn volume_change(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
    delta: f64,
) -> f64 {
    let Some(caps) = Caps::new(topo.triangles(), topo.vertex_count()) else {
        return 0.0;
    };
    let v = |x: &[Point]| enclosed_volume(topo.triangles(), &caps, x);
    let expect = v(start) * (1.0 - delta) + v(end) * delta;
    (v(frame) - expect).abs() / expect.abs().max(1e-300)
}

/// The largest |l(δ) − lerp(l(0), l(1), δ)| / lerp(l(0), l(1), δ) over the edges: the
/// worst single edge (the mean is [`edge_length_distortion`]).
pub fn worst_edge_distortion(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
    delta: f64,
) -> f64 {
    relative_deviations(edge_lengths(topo, start, end, frame), delta).fold(0.0, f64::max)
}

/// Pairs of triangles that share no vertex and cross each other at `x` (an edge of
/// one passes through the other): the surface passing through itself.
pub fn intersecting_pairs(topo: &Topology, x: &[Point]) -> usize {
    let edges = topo.edges();
    let mean = edges
        .iter()
        .map(|e| (x[e[0] as usize] - x[e[1] as usize]).norm())
        .sum::<f64>()
        / edges.len().max(1) as f64;
    crossing_pairs(topo.triangles(), x, 2.0 * mean).len()
}

/// Triangles folded over in the frame: facing away from a neighbour (normals' dot < 0)
/// across an edge where both end poses face the same way.
pub fn folded_triangles(topo: &Topology, start: &[Point], end: &[Point], frame: &[Point]) -> usize {
    let tris = topo.triangles();
    let facing = |x: &[Point], s: u32, t: u32| {
        normal(x, &tris[s as usize]).dot(&normal(x, &tris[t as usize]))
    };
    let mut folded = vec![false; tris.len()];
    for e in 0..topo.edges().len() {
        if let &[s, t] = topo.edge_triangles(e) {
            if facing(frame, s, t) < 0.0 && facing(start, s, t) > 0.0 && facing(end, s, t) > 0.0 {
                folded[s as usize] = true;
                folded[t as usize] = true;
            }
        }
    }
    folded.iter().filter(|&&f| f).count()
}

/// Triangles inverted in the frame: where the two end poses' normals of a triangle
/// agree (less than 90° apart), its normal in the frame faces away from both. (Where
/// they do not, a triangle's path between them is the method's to choose.)
pub fn inverted_triangles(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
) -> usize {
    topo.triangles()
        .iter()
        .filter(|t| {
            let (a, b, n) = (normal(start, t), normal(end, t), normal(frame, t));
            a.dot(&b) > 0.0 && n.dot(&a) < 0.0 && n.dot(&b) < 0.0
        })
        .count()
}

/// Triangles turned over against their surroundings. The rotation that best carries
/// a triangle's ring (the vertices of every triangle sharing a vertex with it) from
/// one shape onto another turns its normal there; where the end poses agree so (the
/// start's normal turned onto the end faces the end's, less than 90° apart), the
/// triangle is flipped when its frame normal faces away from both end normals turned
/// onto the frame. A rigid motion of the ring flips nothing, so articulated motion
/// counts only where a triangle folds over its neighbours.
pub fn flipped_triangles(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
) -> usize {
    let rings = TriangleRings::new(topo);
    let tris = topo.triangles();
    (0..tris.len())
        .into_par_iter()
        .filter(|&t| {
            let ring = rings.of(t);
            let [ns, ne, nf] = [start, end, frame].map(|x| normal(x, &tris[t]));
            // The cosine between x's normal n turned onto y and y's own, ny.
            let facing = |x: &[Point], n: Vector, y: &[Point], ny: Vector| {
                let fit = rigid_fit(ring.iter().map(|&v| (x[v as usize], y[v as usize], 1.0)));
                (fit.rotation * n).dot(&ny)
            };
            // Most triangles face their start: one fit decides them.
            facing(start, ns, frame, nf) < 0.0
                && facing(end, ne, frame, nf) < 0.0
                && facing(start, ns, end, ne) > 0.0
        })
        .count()
}

/// Each triangle's ring: the vertices of the triangles that share a vertex with it.
struct TriangleRings {
    start: Vec<usize>,
    vertices: Vec<u32>,
}

impl TriangleRings {
    fn new(topo: &Topology) -> TriangleRings {
        let tris = topo.triangles();
        let mut around = vec![Vec::new(); topo.vertex_count()];
        for (t, tri) in tris.iter().enumerate() {
            for &v in tri {
                around[v as usize].push(t as u32);
            }
        }
        let mut start = vec![0];
        let mut vertices = Vec::new();
        let mut ring = Vec::new();
        for tri in tris {
            ring.clear();
            for &v in tri {
                ring.extend(around[v as usize].iter().flat_map(|&s| tris[s as usize]));
            }
            ring.sort_unstable();
            ring.dedup();
            vertices.extend_from_slice(&ring);
            start.push(vertices.len());
        }
        TriangleRings { start, vertices }
    }

    fn of(&self, t: usize) -> &[u32] {
        &self.vertices[self.start[t]..self.start[t + 1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rotation;

    fn square() -> (Topology, Vec<Point>) {
        let x = vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(1.0, 0.0, 0.0),
            Point::new(1.0, 1.0, 0.0),
            Point::new(0.0, 1.0, 0.0),
        ];
        (Topology::new(4, vec![[0, 1, 2], [0, 2, 3]]), x)
    }

    #[test]
    fn rigid_frames_have_no_distortion_and_scaled_ones_do() {
        let (topo, x) = square();
        let q = Rotation::from_axis_angle(&Vector::z_axis(), 1.0);
        let moved: Vec<Point> = x
            .iter()
            .map(|p| q * p + Vector::new(3.0, 0.0, 0.0))
            .collect();
        assert!(edge_length_distortion(&topo, &x, &x, &moved, 0.5) < 1e-12);
        assert!(area_distortion(&topo, &x, &x, &moved, 0.5) < 1e-12);
        assert!(
            inbetween_error(&moved, &x, 1.0) < 1e-9,
            "rigid alignment removes the motion"
        );
        let half: Vec<Point> = x.iter().map(|p| Point::from(p.coords * 0.5)).collect();
        assert!((edge_length_distortion(&topo, &x, &x, &half, 0.5) - 0.5).abs() < 1e-12);
        assert!((area_distortion(&topo, &x, &x, &half, 0.5) - 0.75).abs() < 1e-12);
        assert_eq!(boundary_error(&x, &x), 0.0);
        // Scaled by half: every edge is off by half, the worst too.
        assert!((worst_edge_distortion(&topo, &x, &x, &half, 0.5) - 0.5).abs() < 1e-12);
        assert_eq!(intersecting_pairs(&topo, &x), 0);
        // A third triangle stabbed through the square's first one.
        let mut pierced = x.clone();
        pierced.extend([
            Point::new(0.7, 0.2, -0.5),
            Point::new(0.7, 0.2, 0.5),
            Point::new(1.5, -0.5, 0.5),
        ]);
        let stabbed = Topology::new(7, vec![[0, 1, 2], [0, 2, 3], [4, 5, 6]]);
        assert_eq!(intersecting_pairs(&stabbed, &pierced), 1);
        assert!((boundary_error(&half, &x) - (0.5 * 2f64.sqrt()) / 2f64.sqrt()).abs() < 1e-12);
    }

    /// A 5 × 5 grid of unit squares' vertices, two triangles a square, facing +z.
    fn grid() -> (Topology, Vec<Point>) {
        let x = (0..25)
            .map(|i| Point::new((i % 5) as f64, (i / 5) as f64, 0.0))
            .collect();
        let mut tris = Vec::new();
        for r in 0..4u32 {
            for c in 0..4u32 {
                let v = r * 5 + c;
                tris.extend([[v, v + 1, v + 6], [v, v + 6, v + 5]]);
            }
        }
        (Topology::new(25, tris), x)
    }

    #[test]
    fn a_flip_is_a_triangle_turned_over_its_neighbours_not_a_turn_of_the_whole() {
        let (topo, x) = grid();
        let turn = |deg: f64| {
            let r = Rotation::from_axis_angle(&Vector::x_axis(), deg.to_radians());
            x.iter().map(|p| r * p).collect::<Vec<_>>()
        };
        // The whole sheet turned past both ends faces away from their normals, but no
        // triangle turns against its neighbours.
        let (end, past) = (turn(80.0), turn(220.0));
        assert_eq!(inverted_triangles(&topo, &x, &end, &past), 32);
        assert_eq!(flipped_triangles(&topo, &x, &end, &past), 0);
        assert_eq!(flipped_triangles(&topo, &x, &end, &turn(40.0)), 0);
        // Vertex 12 (the centre) pushed in the plane across its ring's right side: the
        // triangles it drags over face down among neighbours facing up.
        let mut over = x.clone();
        over[12] = Point::new(3.4, 2.3, 0.0);
        let flipped = flipped_triangles(&topo, &x, &x, &over);
        let down = topo
            .triangles()
            .iter()
            .filter(|t| normal(&over, t).z < 0.0)
            .count();
        assert!(
            down > 0 && flipped == down,
            "{flipped} flipped, {down} facing down"
        );
    }

    #[test]
    fn a_fold_bends_and_flips_and_a_tetrahedron_has_its_volume() {
        let (topo, x) = square();
        assert_eq!(bending_deviation(&topo, &x, &x, &x, 0.5), 0.0);
        // Vertex 3 folded up by 90° about the diagonal 0–2, then folded right over.
        let mut up = x.clone();
        up[3] = Point::new(0.5, 0.5, std::f64::consts::FRAC_1_SQRT_2);
        let b = bending_deviation(&topo, &x, &x, &up, 0.5);
        assert!((b - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{b}");
        assert_eq!(folded_triangles(&topo, &x, &x, &up), 0);
        let mut over = x.clone();
        over[3] = Point::new(1.0, 0.0, 0.0) + Vector::new(0.2, -0.5, 0.0);
        assert_eq!(folded_triangles(&topo, &x, &x, &over), 2);
        // Folded right over, triangle 0–2–3 faces down: inverted against both ends.
        assert_eq!(inverted_triangles(&topo, &x, &x, &over), 1);
        assert_eq!(inverted_triangles(&topo, &x, &x, &up), 0);
        // Ends 80° apart: upright midway is fine, facing down is inverted; ends 120°
        // apart are not judged.
        let tri = Topology::new(3, vec![[0, 1, 2]]);
        let turn = |deg: f64| {
            let r = Rotation::from_axis_angle(&Vector::x_axis(), deg.to_radians());
            x[..3].iter().map(|p| r * p).collect::<Vec<_>>()
        };
        let inverted =
            |end: f64, frame: f64| inverted_triangles(&tri, &x[..3], &turn(end), &turn(frame));
        assert_eq!(inverted(80.0, 40.0), 0);
        assert_eq!(inverted(80.0, 220.0), 1);
        assert_eq!(inverted(120.0, 240.0), 0);
        let tet = Topology::new(4, vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]);
        let p = vec![
            Point::origin(),
            Point::new(1.0, 0.0, 0.0),
            Point::new(0.0, 1.0, 0.0),
            Point::new(0.0, 0.0, 1.0),
        ];
        assert!((volume(&tet, &p).unwrap() - 1.0 / 6.0).abs() < 1e-12);
        let big: Vec<Point> = p.iter().map(|q| Point::from(q.coords * 2.0)).collect();
        assert!((volume_change(&tet, &p, &p, &big, 0.5) - 7.0).abs() < 1e-9);
    }
}
