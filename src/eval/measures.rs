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

/// Mean of |x(δ) − lerp(x(0), x(1), δ)| / lerp(x(0), x(1), δ) over `(x(0), x(1), x(δ))`,
/// skipping elements whose expected value is zero.
fn mean_relative_deviation(values: impl Iterator<Item = (f64, f64, f64)>, delta: f64) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(sum, n), (a, b, x)| {
        let expect = a * (1.0 - delta) + b * delta;
        if expect > 0.0 {
            (sum + (x - expect).abs() / expect, n + 1)
        } else {
            (sum, n)
        }
    });
    sum / n.max(1) as f64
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
    mean_relative_deviation(
        topo.edges()
            .iter()
            .map(|e| (len(start, e), len(end, e), len(frame, e))),
        delta,
    )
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Rotation, Vector};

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
        assert!((boundary_error(&half, &x) - (0.5 * 2f64.sqrt()) / 2f64.sqrt()).abs() < 1e-12);
    }
}
