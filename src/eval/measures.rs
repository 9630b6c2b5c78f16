//! Quality measures of DESIGN ("Quality measures"): in-between error against ground
//! truth, edge-length and area distortion, boundary error.

use crate::geom::rigid_fit;
use crate::math::{Aabb, Point};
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

/// Mean over edges of |l(δ) − lerp(l(0), l(1), δ)| / lerp(l(0), l(1), δ).
pub fn edge_length_distortion(
    topo: &Topology,
    start: &[Point],
    end: &[Point],
    frame: &[Point],
    delta: f64,
) -> f64 {
    let len = |x: &[Point], e: &[u32; 2]| (x[e[0] as usize] - x[e[1] as usize]).norm();
    let edges = topo.edges();
    let mut sum = 0.0;
    let mut n = 0usize;
    for e in edges {
        let expect = len(start, e) * (1.0 - delta) + len(end, e) * delta;
        if expect > 0.0 {
            sum += (len(frame, e) - expect).abs() / expect;
            n += 1;
        }
    }
    sum / n.max(1) as f64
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
        0.5 * (b - a).cross(&(c - a)).norm()
    };
    let mut sum = 0.0;
    let mut n = 0usize;
    for t in topo.triangles() {
        let expect = area(start, t) * (1.0 - delta) + area(end, t) * delta;
        if expect > 0.0 {
            sum += (area(frame, t) - expect).abs() / expect;
            n += 1;
        }
    }
    sum / n.max(1) as f64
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
