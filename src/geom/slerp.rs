//! Spherical linear interpolation of unit quaternions without trigonometry in the
//! common case (per-triangle slerps dominate a frame's cost).

use crate::math::Rotation;

/// Terms of the series below; with |cos θ − 1| ≤ ½ the weights are within 3e-8.
const TERMS: usize = 10;

/// Slerp from `a` (t = 0) to `b` (t = 1) along the shorter arc (q and −q are one
/// rotation). Exact at t = 0 and 1.
///
/// For quaternions at most 60° apart (rotations up to 120°) the slerp weights
/// sin((1−t)θ)/sin θ and sin(tθ)/sin θ come from their series in (cos θ − 1), evaluated
/// by Horner's rule (Eberly, "A fast and accurate algorithm for computing SLERP", 2011):
/// only multiplications and additions. Farther apart, acos and sin.
#[inline]
pub fn slerp(a: &Rotation, b: &Rotation, t: f64) -> Rotation {
    let (qa, mut qb) = (a.into_inner(), b.into_inner());
    let mut x = qa.coords.dot(&qb.coords);
    if x < 0.0 {
        qb = -qb;
        x = -x;
    }
    if x >= 0.5 {
        let (wa, wb) = weights_series(x.min(1.0), t);
        // Unit up to the series' ~1e-8: one Newton step of 1/√n (no sqrt, no divide).
        let q = qa * wa + qb * wb;
        let n = q.norm_squared();
        Rotation::new_unchecked(q * (1.5 - 0.5 * n))
    } else {
        let theta = x.acos();
        let sin = theta.sin();
        let (wa, wb) = (((1.0 - t) * theta).sin() / sin, (t * theta).sin() / sin);
        Rotation::new_normalize(qa * wa + qb * wb)
    }
}

/// sin((1−t)θ)/sin θ and sin(tθ)/sin θ for cos θ = x, from
/// sin(sθ)/sin θ = s·(1 + b₁(1 + b₂(1 + …))) with bᵢ = (x − 1)(s²/(i(2i+1)) − i/(2i+1)).
/// Term i shrinks like ((1 − x)/2)ⁱ, so nearly equal rotations (most triangles' detail)
/// need only a few terms: the chain of dependent multiply-adds is the cost.
#[inline]
fn weights_series(x: f64, t: f64) -> (f64, f64) {
    let xm1 = x - 1.0;
    let terms = series_terms(xm1);
    let d = 1.0 - t;
    let (tt, dd) = (t * t, d * d);
    let (mut ct, mut cd) = (1.0, 1.0);
    for i in (0..terms).rev() {
        let (u, v) = (U[i] * xm1, V[i] * xm1);
        ct = 1.0 + (u * tt - v) * ct;
        cd = 1.0 + (u * dd - v) * cd;
    }
    (d * cd, t * ct)
}

/// [`slerp`] from `a` to `b` at `F` values of t at once, as lanes (a batch's frames
/// side by side, vectorized): the quaternions' coordinates (i, j, k, w), each
/// `[lane]`. Each lane is [`slerp`] at its t, bit for bit (the same operations in the
/// same order).
#[inline(always)]
pub fn slerp_lanes<const F: usize>(a: &Rotation, b: &Rotation, t: &[f64; F]) -> [[f64; F]; 4] {
    let (qa, mut qb) = (a.into_inner().coords, b.into_inner().coords);
    let mut x = qa.dot(&qb);
    if x < 0.0 {
        qb = -qb;
        x = -x;
    }
    let (wa, wb) = if x >= 0.5 {
        weights_series_lanes(x.min(1.0), t)
    } else {
        let theta = x.acos();
        let sin = theta.sin();
        (
            t.map(|t| ((1.0 - t) * theta).sin() / sin),
            t.map(|t| (t * theta).sin() / sin),
        )
    };
    let mut q = [[0.0; F]; 4];
    for (c, q) in q.iter_mut().enumerate() {
        for l in 0..F {
            q[l] = qa[c] * wa[l] + qb[c] * wb[l];
        }
    }
    // |q|² summed as nalgebra's 4-vector dot product sums it, so that one lane is
    // [`slerp`] bit for bit.
    let mut n = [0.0; F];
    for l in 0..F {
        n[l] = (q[0][l] * q[0][l] + q[2][l] * q[2][l]) + (q[1][l] * q[1][l] + q[3][l] * q[3][l]);
    }
    if x >= 0.5 {
        // The series' weights are unit to ~1e-8: one Newton step of 1/√n.
        let scale = n.map(|n| 1.5 - 0.5 * n);
        for q in q.iter_mut() {
            for l in 0..F {
                q[l] *= scale[l];
            }
        }
    } else {
        let norm = n.map(f64::sqrt);
        for q in q.iter_mut() {
            for l in 0..F {
                q[l] /= norm[l];
            }
        }
    }
    q
}

/// [`weights_series`] at `F` values of t (one number of terms: it depends on x only).
#[inline(always)]
fn weights_series_lanes<const F: usize>(x: f64, t: &[f64; F]) -> ([f64; F], [f64; F]) {
    let xm1 = x - 1.0;
    let terms = series_terms(xm1);
    let d = t.map(|t| 1.0 - t);
    let (tt, dd) = (t.map(|t| t * t), d.map(|d| d * d));
    let (mut ct, mut cd) = ([1.0; F], [1.0; F]);
    for i in (0..terms).rev() {
        let (u, v) = (U[i] * xm1, V[i] * xm1);
        for l in 0..F {
            ct[l] = 1.0 + (u * tt[l] - v) * ct[l];
            cd[l] = 1.0 + (u * dd[l] - v) * cd[l];
        }
    }
    let mut w = ([0.0; F], [0.0; F]);
    for l in 0..F {
        w.0[l] = d[l] * cd[l];
        w.1[l] = t[l] * ct[l];
    }
    w
}

/// Terms of the series for cos θ − 1 = `xm1`: truncation after n terms is about
/// ((1 − x)/2)ⁿ⁺¹, under 1e-10 with these.
fn series_terms(xm1: f64) -> usize {
    if xm1 > -1e-3 {
        3
    } else if xm1 > -0.05 {
        6
    } else {
        TERMS
    }
}

/// 1/(i(2i+1)) and i/(2i+1) for i = 1..=TERMS.
const U: [f64; TERMS] = {
    let mut u = [0.0; TERMS];
    let mut i = 0;
    while i < TERMS {
        let k = (i + 1) as f64;
        u[i] = 1.0 / (k * (2.0 * k + 1.0));
        i += 1;
    }
    u
};
const V: [f64; TERMS] = {
    let mut v = [0.0; TERMS];
    let mut i = 0;
    while i < TERMS {
        let k = (i + 1) as f64;
        v[i] = k / (2.0 * k + 1.0);
        i += 1;
    }
    v
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector;

    fn rot(axis: [f64; 3], angle: f64) -> Rotation {
        Rotation::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector::new(axis[0], axis[1], axis[2])),
            angle,
        )
    }

    #[test]
    fn matches_exact_slerp_over_all_angles() {
        let a = rot([0.3, -1.0, 0.2], 0.7);
        let mut worst: f64 = 0.0;
        for k in 0..=90 {
            // Rotations up to 178° apart, on both sides of the series threshold.
            let b = a * rot([1.0, 0.5, -0.3], (k as f64 * 2.0).min(178.0).to_radians());
            for j in 0..=20 {
                let t = j as f64 / 20.0;
                let exact = a.slerp(&b, t);
                worst = worst.max(slerp(&a, &b, t).angle_to(&exact));
            }
        }
        assert!(worst < 1e-7, "largest angle from exact slerp {worst:e}");
        for k in 0..=20 {
            let b = a * rot([0.2, 1.0, 0.1], k as f64 * 0.06);
            let q = slerp(&a, &b, 0.37);
            assert!((q.into_inner().norm() - 1.0).abs() < 1e-12, "not unit");
        }
    }

    #[test]
    fn lanes_are_the_slerp_at_each_t() {
        let a = rot([0.3, -1.0, 0.2], 0.7);
        for angle in [0.01, 0.3, 1.5, 2.9] {
            let b = a * rot([1.0, 0.5, -0.3], angle);
            let t = [0.0, 0.1, 0.37, 0.5, 0.9, 1.0, -0.2, 1.3];
            let lanes = slerp_lanes(&a, &b, &t);
            let one = slerp_lanes(&a, &b, &[t[2]]);
            for (l, &t) in t.iter().enumerate() {
                let q =
                    nalgebra::Quaternion::new(lanes[3][l], lanes[0][l], lanes[1][l], lanes[2][l]);
                let q = Rotation::new_unchecked(q);
                assert!(q.angle_to(&slerp(&a, &b, t)) < 1e-7, "angle {angle}, t {t}");
                assert!((q.into_inner().norm() - 1.0).abs() < 1e-12, "not unit");
            }
            // A lane is the slerp alone, bit for bit.
            assert_eq!(one.map(|c| c[0]), lanes.map(|c| c[2]));
            let alone = slerp(&a, &b, t[2]).into_inner().coords;
            assert_eq!(one.map(|c| c[0]), [alone[0], alone[1], alone[2], alone[3]]);
        }
    }

    #[test]
    fn endpoints_are_exact_and_the_short_arc_is_taken() {
        let a = rot([0.0, 1.0, 0.0], 0.4);
        let b = rot([1.0, 0.0, 1.0], 2.0);
        assert!(slerp(&a, &b, 0.0).angle_to(&a) < 1e-12);
        assert!(slerp(&a, &b, 1.0).angle_to(&b) < 1e-12);
        // −b is the same rotation: the result must not go the long way round.
        let nb = Rotation::new_unchecked(-b.into_inner());
        assert!(slerp(&a, &nb, 0.5).angle_to(&slerp(&a, &b, 0.5)) < 1e-12);
        assert!(slerp(&a, &a, 0.3).angle_to(&a) < 1e-12);
    }
}
