//! A collapse's per-pose solve four poses at a time: each lane is one pose's summed
//! quadric, its optimum ([`Quadric::optimum`]) and its error ([`Quadric::error`]),
//! with the same operations in the same order, so a lane gives the scalar code's bits
//! (no fused multiply-add). Compiled for AVX2 where the CPU has it: the two divisions
//! and the cofactor products of four poses share one instruction each.

use super::Quadric;
use crate::math::Point;

/// Poses per group.
pub(super) const LANES: usize = 4;

/// Component `[k][lane]` of four poses' summed quadrics.
type QuadricLanes = [[f64; LANES]; 10];

/// Coordinate `[c][lane]` of four poses' points.
type PointLanes = [[f64; LANES]; 3];

/// Up to `LANES` poses' summed quadrics `qu[l] + qv[l]` and their edge ends, lane by
/// lane; lanes past `qu.len()` repeat the first (their results are not read).
#[inline(always)]
fn gather(
    qu: &[Quadric],
    qv: &[Quadric],
    pu: &[Point],
    pv: &[Point],
) -> (QuadricLanes, PointLanes, PointLanes) {
    let (mut q, mut a, mut b) = ([[0.0; LANES]; 10], [[0.0; LANES]; 3], [[0.0; LANES]; 3]);
    for l in 0..LANES {
        let s = if l < qu.len() { l } else { 0 };
        for (k, qk) in q.iter_mut().enumerate() {
            qk[l] = qu[s].0[k] + qv[s].0[k];
        }
        for c in 0..3 {
            a[c][l] = pu[s][c];
            b[c][l] = pv[s][c];
        }
    }
    (q, a, b)
}

/// Four lanes of one number.
type L = [f64; LANES];

// Lane-wise arithmetic: whole-lane operations, so the compiler keeps them in vectors.
#[inline(always)]
fn add(a: L, b: L) -> L {
    let mut r = a;
    for (r, b) in r.iter_mut().zip(b) {
        *r += b;
    }
    r
}
#[inline(always)]
fn sub(a: L, b: L) -> L {
    let mut r = a;
    for (r, b) in r.iter_mut().zip(b) {
        *r -= b;
    }
    r
}
#[inline(always)]
fn mul(a: L, b: L) -> L {
    let mut r = a;
    for (r, b) in r.iter_mut().zip(b) {
        *r *= b;
    }
    r
}
#[inline(always)]
fn div(a: L, b: L) -> L {
    let mut r = a;
    for (r, b) in r.iter_mut().zip(b) {
        *r /= b;
    }
    r
}
#[inline(always)]
fn splat(x: f64) -> L {
    [x; LANES]
}

/// [`Quadric::optimum`] of each lane.
#[inline(always)]
fn optimum(q: &QuadricLanes, a: &PointLanes, b: &PointLanes) -> PointLanes {
    let mid: PointLanes = [0, 1, 2].map(|c| mul(add(a[c], b[c]), splat(0.5)));
    let mu = div(mul(splat(1e-3), add(add(q[0], q[4]), q[7])), splat(3.0));
    let (sa, sb, sc) = (add(q[0], mu), q[1], q[2]);
    let (sd, se, sf) = (add(q[4], mu), q[5], q[7]);
    let sf = add(sf, mu);
    let r = [
        sub(mul(mu, mid[0]), q[3]),
        sub(mul(mu, mid[1]), q[6]),
        sub(mul(mu, mid[2]), q[8]),
    ];
    let c00 = sub(mul(sd, sf), mul(se, se));
    let c01 = sub(mul(sc, se), mul(sb, sf));
    let c02 = sub(mul(sb, se), mul(sc, sd));
    let c11 = sub(mul(sa, sf), mul(sc, sc));
    let c12 = sub(mul(sb, sc), mul(sa, se));
    let c22 = sub(mul(sa, sd), mul(sb, sb));
    let det = add(add(mul(sa, c00), mul(sb, c01)), mul(sc, c02));
    let inv = div(splat(1.0), det);
    let row = |a: L, b: L, c: L| mul(add(add(mul(a, r[0]), mul(b, r[1])), mul(c, r[2])), inv);
    let p = [row(c00, c01, c02), row(c01, c11, c12), row(c02, c12, c22)];
    // The scalar code's fallbacks to the midpoint, as selects.
    let mut x = mid;
    for l in 0..LANES {
        let solved = !(mu[l].is_nan() || mu[l] <= 0.0 || det[l].is_nan() || det[l] == 0.0)
            && p[0][l].is_finite()
            && p[1][l].is_finite()
            && p[2][l].is_finite();
        if solved {
            for c in 0..3 {
                x[c][l] = p[c][l];
            }
        }
    }
    x
}

/// [`Quadric::error`] of each lane at its point.
#[inline(always)]
fn error(q: &QuadricLanes, p: &PointLanes) -> L {
    let [x, y, z] = *p;
    let two = splat(2.0);
    let terms = [
        mul(mul(q[0], x), x),
        mul(mul(mul(two, q[1]), x), y),
        mul(mul(mul(two, q[2]), x), z),
        mul(mul(two, q[3]), x),
        mul(mul(q[4], y), y),
        mul(mul(mul(two, q[5]), y), z),
        mul(mul(two, q[6]), y),
        mul(mul(q[7], z), z),
        mul(mul(two, q[8]), z),
        q[9],
    ];
    terms[1..].iter().fold(terms[0], |s, &t| add(s, t))
}

/// Whether this CPU runs AVX2 code.
pub(super) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// An edge's two ends in every pose: their quadrics (`qu`, `qv`) and positions.
pub(super) struct Ends<'a> {
    pub qu: &'a [Quadric],
    pub qv: &'a [Quadric],
    pub pu: &'a [Point],
    pub pv: &'a [Point],
}

impl Ends<'_> {
    /// Poses `g .. g + LANES` (fewer at the end) as lanes.
    #[inline(always)]
    fn group(&self, g: usize) -> (usize, (QuadricLanes, PointLanes, PointLanes)) {
        let end = (g + LANES).min(self.pu.len());
        let r = g..end;
        let lanes = gather(
            &self.qu[r.clone()],
            &self.qv[r.clone()],
            &self.pu[r.clone()],
            &self.pv[r],
        );
        (end - g, lanes)
    }
}

/// The cost of collapsing an edge: the sum over poses, in pose order, of each pose's
/// summed quadric at its optimum ([`Quadric::error`] floored at 0).
#[inline(always)]
fn cost_portable(e: &Ends) -> f64 {
    let mut total = 0.0;
    for g in (0..e.pu.len()).step_by(LANES) {
        let (n, (q, a, b)) = e.group(g);
        let x = optimum(&q, &a, &b);
        for &ep in &error(&q, &x)[..n] {
            total += ep.max(0.0);
        }
    }
    total
}

/// [`cost_portable`], compiled for AVX2 when `avx2` (from [`has_avx2`]).
pub(super) fn cost(avx2: bool, e: &Ends) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        #[target_feature(enable = "avx2")]
        unsafe fn wide(e: &Ends) -> f64 {
            cost_portable(e)
        }
        // SAFETY: `avx2` says the CPU has AVX2.
        return unsafe { wide(e) };
    }
    let _ = avx2;
    cost_portable(e)
}

/// Each pose's optimum ([`Quadric::optimum`] of the summed quadrics) into `out`.
#[inline(always)]
fn optima_portable(e: &Ends, out: &mut Vec<Point>) {
    out.clear();
    for g in (0..e.pu.len()).step_by(LANES) {
        let (n, (q, a, b)) = e.group(g);
        let x = optimum(&q, &a, &b);
        out.extend((0..n).map(|l| Point::new(x[0][l], x[1][l], x[2][l])));
    }
}

/// [`optima_portable`], compiled for AVX2 when `avx2`.
pub(super) fn optima(avx2: bool, e: &Ends, out: &mut Vec<Point>) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        #[target_feature(enable = "avx2")]
        unsafe fn wide(e: &Ends, out: &mut Vec<Point>) {
            optima_portable(e, out)
        }
        // SAFETY: `avx2` says the CPU has AVX2.
        return unsafe { wide(e, out) };
    }
    let _ = avx2;
    optima_portable(e, out)
}
