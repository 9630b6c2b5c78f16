//! Near-isometric refinement of a solved frame (beyond the paper): local/global
//! iterations in the manner of ARAP and projective dynamics, reusing the session's
//! factored Poisson system. Local: each triangle's target is the triangle whose edge
//! lengths are the frame's target lengths (the δ-blend of the end poses' lengths, or
//! the weighted mean of all poses' for a blend), rotated within the current
//! triangle's plane onto the current triangle (2-D Procrustes about the centroids).
//! Global: one Poisson back-substitution with those corner targets and the frame's pins.
//! On a closed mesh a Newton step then holds the volume to the poses' blend. An
//! iteration costs one 3-column solve and two passes over the triangles.

use super::poisson::{PoissonScratch, PoissonSystem};
use crate::math::{Point, Vector};

/// Iterates Anderson acceleration keeps (Peng et al. 2018 use 5–6 for ARAP).
const HISTORY: usize = 5;

/// A triangle with the target edge lengths in its own plane, corners P₀, P₁, P₂ about
/// their centroid with P₀P₁ along the x axis, in the form the local step reads
/// (`None`: no target, the triangle keeps its shape).
type TargetTriangle = Option<Target>;

#[derive(Clone, Copy, Debug)]
struct Target {
    /// P₁ₓ, P₁ᵧ (= P₀ᵧ), P₂ₓ, P₂ᵧ: P₀ drops out of the Procrustes sums (ΣPₖ = 0).
    p1: [f64; 2],
    p2: [f64; 2],
    /// P₀ − P₂ and P₁ − P₂: what the local step rotates into place.
    d0: [f64; 2],
    d1: [f64; 2],
}

/// Per-thread workspace: each triangle's target, the iterate, and Anderson
/// acceleration's history.
#[derive(Default)]
pub struct RefineScratch {
    targets: Vec<TargetTriangle>,
    /// The volume the frame is held to (closed meshes): Σ_p w_p V_p.
    volume: Option<f64>,
    grad: Vec<Vector>,
    step: Vec<Vector>,
    current: Vec<Point>,
    previous_g: Vec<Point>,
    previous_f: Vec<Vector>,
    /// Ring of differences of successive residuals f = G(x) − x and of images G(x).
    df: Vec<Vec<Vector>>,
    dg: Vec<Vec<Vector>>,
}

/// The triangles' targets from edge lengths Σ_p w_p |edge in pose p| (`weights`:
/// (pose, w_p) summing to 1): P₀ at the origin, P₁ on the x axis, P₂ from its two distances (the triangle
/// inequality clamped), then centred; `volume` is the one the frame is held to (closed
/// meshes).
pub(super) fn target_lengths(
    triangles: &[[u32; 3]],
    poses: &[Vec<Point>],
    weights: &[(usize, f64)],
    volume: Option<f64>,
    scratch: &mut RefineScratch,
) {
    scratch.volume = volume;
    scratch.targets.clear();
    scratch.targets.extend(triangles.iter().map(|t| {
        let mut l = [0.0; 3];
        for &(p, w) in weights {
            let [a, b, c] = t.map(|v| poses[p][v as usize]);
            l[0] += w * (b - a).norm();
            l[1] += w * (c - b).norm();
            l[2] += w * (a - c).norm();
        }
        if l[0].is_nan() || l[0] <= 0.0 {
            return None;
        }
        let px = (l[0] * l[0] + l[2] * l[2] - l[1] * l[1]) / (2.0 * l[0]);
        let py = (l[2] * l[2] - px * px).max(0.0).sqrt();
        let (cx, cy) = ((l[0] + px) / 3.0, py / 3.0);
        let p = [[-cx, -cy], [l[0] - cx, -cy], [px - cx, py - cy]];
        Some(Target {
            p1: p[1],
            p2: p[2],
            d0: [p[0][0] - p[2][0], p[0][1] - p[2][1]],
            d1: [p[1][0] - p[2][0], p[1][1] - p[2][1]],
        })
    }));
}

/// `iterations` local/global steps on `out` (a solved frame) towards the lengths of
/// [`target_lengths`], Anderson-accelerated; the pinned vertices stay at `pinned`,
/// floating ones where they are (both are fixed points of every step).
pub(super) fn refine(
    system: &PoissonSystem,
    triangles: &[[u32; 3]],
    iterations: usize,
    pinned: &[Point],
    poisson: &mut PoissonScratch,
    scratch: &mut RefineScratch,
    out: &mut Vec<Point>,
) {
    let RefineScratch {
        targets,
        volume: target_volume,
        grad,
        step,
        current,
        previous_g,
        previous_f,
        df,
        dg,
    } = scratch;
    let n = out.len();
    df.resize_with(HISTORY, Vec::new);
    dg.resize_with(HISTORY, Vec::new);
    let mut filled = 0;
    for k in 0..iterations {
        // x ← out; out ← G(x), one local/global step.
        std::mem::swap(current, out);
        let x: &[Point] = current;
        system.solve_corners(
            |t| local_target(triangles[t].map(|v| x[v as usize]), &targets[t]),
            pinned,
            |v| x[v as usize],
            poisson,
            out,
        );
        if let Some(v) = *target_volume {
            if k == 0 {
                volume_direction(system, triangles, poisson, grad, step, out);
            }
            hold_volume(triangles, v, step, out);
        }
        if k + 1 == iterations {
            break;
        }
        // Residual f = G(x) − x; the history's newest column the change since last step.
        if k > 0 {
            let slot = (k - 1) % HISTORY;
            let (f_col, g_col) = (&mut df[slot], &mut dg[slot]);
            f_col.clear();
            g_col.clear();
            for v in 0..n {
                let f = out[v] - x[v];
                f_col.push(f - previous_f[v]);
                g_col.push(out[v] - previous_g[v]);
            }
            filled = (filled + 1).min(HISTORY);
        }
        previous_f.clear();
        previous_f.extend((0..n).map(|v| out[v] - x[v]));
        previous_g.clear();
        previous_g.extend_from_slice(out);
        if filled == 0 {
            continue;
        }
        anderson_mix(&df[..filled], &dg[..filled], previous_f, out);
    }
}

/// Anderson's extrapolation over the `filled` history columns: θ = argmin ‖f − ΔF θ‖
/// (normal equations, lightly regularized), then G(x) ← G(x) − ΔG θ in `out`.
fn anderson_mix(df: &[Vec<Vector>], dg: &[Vec<Vector>], f: &[Vector], out: &mut [Point]) {
    let filled = df.len();
    let mut gram = [[0.0f64; HISTORY]; HISTORY];
    let mut rhs = [0.0f64; HISTORY];
    for i in 0..filled {
        rhs[i] = dot(&df[i], f);
        for j in 0..=i {
            gram[i][j] = dot(&df[i], &df[j]);
            gram[j][i] = gram[i][j];
        }
    }
    let Some(theta) = solve_small(&mut gram, &mut rhs, filled) else {
        return;
    };
    for (col, &th) in dg.iter().zip(&theta) {
        if th != 0.0 {
            for (o, d) in out.iter_mut().zip(col) {
                *o -= d * th;
            }
        }
    }
}

/// K⁻¹∇V at `x`: the smoothest change of the frame that moves its volume, in the
/// energy's own metric. Computed once per frame: the iterates move too little for a
/// fresh one to pay its solve, and [`hold_volume`] measures V and ∇V each time.
fn volume_direction(
    system: &PoissonSystem,
    triangles: &[[u32; 3]],
    poisson: &mut PoissonScratch,
    grad: &mut Vec<Vector>,
    step: &mut Vec<Vector>,
    x: &[Point],
) {
    grad.clear();
    grad.resize(x.len(), Vector::zeros());
    for t in triangles {
        let [a, b, c] = t.map(|v| x[v as usize].coords);
        grad[t[0] as usize] += b.cross(&c) / 6.0;
        grad[t[1] as usize] += c.cross(&a) / 6.0;
        grad[t[2] as usize] += a.cross(&b) / 6.0;
    }
    system.solve_vertex_rhs(|v| grad[v as usize], poisson, step);
}

/// One Newton step of the volume towards `target` along `step`: x += λ step with
/// λ = (target − V) / (∇V · step).
fn hold_volume(triangles: &[[u32; 3]], target: f64, step: &[Vector], x: &mut [Point]) {
    let (mut v, mut along) = (0.0, 0.0);
    for t in triangles {
        let [a, b, c] = t.map(|v| x[v as usize].coords);
        let [da, db, dc] = t.map(|v| step[v as usize]);
        let (bc, ca, ab) = (b.cross(&c), c.cross(&a), a.cross(&b));
        v += a.dot(&bc);
        along += bc.dot(&da) + ca.dot(&db) + ab.dot(&dc);
    }
    if along.is_nan() || along == 0.0 {
        return;
    }
    let lambda = (target - v / 6.0) / (along / 6.0);
    for (p, d) in x.iter_mut().zip(step) {
        *p += d * lambda;
    }
}

fn dot(a: &[Vector], b: &[Vector]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

/// Solves the k × k symmetric system by Cholesky with a relative ridge; `None` when
/// it is not positive definite (the history is then not used this step).
// Index loops read as the textbook's triangular factor and substitutions.
#[allow(clippy::needless_range_loop)]
fn solve_small(
    a: &mut [[f64; HISTORY]; HISTORY],
    b: &mut [f64; HISTORY],
    k: usize,
) -> Option<[f64; HISTORY]> {
    let scale = (0..k).map(|i| a[i][i]).fold(0.0, f64::max);
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for (i, row) in a.iter_mut().enumerate().take(k) {
        row[i] += 1e-10 * scale;
    }
    for j in 0..k {
        let mut d = a[j][j];
        for p in 0..j {
            d -= a[j][p] * a[j][p];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..k {
            let mut s = a[i][j];
            for p in 0..j {
                s -= a[i][p] * a[j][p];
            }
            a[i][j] = s / d;
        }
    }
    let mut y = [0.0; HISTORY];
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= a[i][p] * y[p];
        }
        y[i] = s / a[i][i];
    }
    let mut x = [0.0; HISTORY];
    for i in (0..k).rev() {
        let mut s = y[i];
        for p in i + 1..k {
            s -= a[p][i] * x[p];
        }
        x[i] = s / a[i][i];
    }
    Some(x)
}

/// The `target` triangle placed best onto the current corners `c` within their plane
/// (2-D Procrustes about the centroids), as [X₀ − X₂, X₁ − X₂]; the current triangle
/// itself where it has no plane or no target. The plane's frame is u = e₁/|e₁|,
/// v = n × e₁ / (|n| |e₁|), where the current corners sit at (0, 0), (|e₁|, 0) and
/// (e₁·e₂/|e₁|, |n|/|e₁|); the 1/|e₁| is folded into the rotation.
#[inline]
fn local_target(c: [Point; 3], target: &TargetTriangle) -> [Vector; 2] {
    let keep = [c[0] - c[2], c[1] - c[2]];
    let Some(t) = target else {
        return keep;
    };
    let (e1, e2) = (c[1] - c[0], c[2] - c[0]);
    let n = e1.cross(&e2);
    let (ll, nn) = (e1.norm_squared(), n.norm_squared());
    if !(ll > 0.0 && nn > 0.0) {
        return keep;
    }
    let nl = nn.sqrt();
    // |e₁| times the plane coordinates of the current corners c₁, c₂ (c₀ at the origin).
    let (x1, x2, y2) = (ll, e1.dot(&e2), nl);
    // |e₁| Σ Pₖ·cₖ and |e₁| Σ Pₖ × cₖ (centring c drops out since ΣPₖ = 0).
    let dot = t.p1[0] * x1 + t.p2[0] * x2 + t.p2[1] * y2;
    let cross = t.p2[0] * y2 - t.p1[1] * x1 - t.p2[1] * x2;
    let r = (dot * dot + cross * cross).sqrt();
    let (cos, sin) = if r > 0.0 {
        (dot / r, cross / r)
    } else {
        (1.0, 0.0)
    };
    let inv = 1.0 / ll.sqrt();
    let u = e1 * inv;
    let v = n.cross(&e1) * (inv / nl);
    let rotate = |d: [f64; 2]| u * (cos * d[0] - sin * d[1]) + v * (sin * d[0] + cos * d[1]);
    [rotate(t.d0), rotate(t.d1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The target of the triangle with the lengths of `p`.
    fn target_of(p: &[Point; 3]) -> TargetTriangle {
        let mut s = RefineScratch::default();
        target_lengths(&[[0, 1, 2]], &[p.to_vec()], &[(0, 1.0)], None, &mut s);
        s.targets[0]
    }

    #[test]
    fn a_triangle_with_its_own_lengths_is_its_own_target() {
        let c = [
            Point::new(0.1, 0.2, 0.3),
            Point::new(1.0, 0.4, -0.2),
            Point::new(0.3, 1.2, 0.5),
        ];
        let [d0, d1] = local_target(c, &target_of(&c));
        assert!((d0 - (c[0] - c[2])).norm() < 1e-12);
        assert!((d1 - (c[1] - c[2])).norm() < 1e-12);
    }

    #[test]
    fn a_stretched_triangle_gets_its_target_lengths_in_its_plane() {
        let c = [
            Point::new(0.0, 0.0, 0.0),
            Point::new(2.0, 0.0, 0.0),
            Point::new(0.0, 1.0, 0.0),
        ];
        let goal = [
            Point::new(0.0, 0.0, 0.0),
            Point::new(0.0, 1.0, 0.0),
            Point::new(-1.0, 0.0, 0.0),
        ];
        let [d0, d1] = local_target(c, &target_of(&goal));
        // Edges 20, 21 and 01 of the target.
        assert!((d0.norm() - 1.0).abs() < 1e-12);
        assert!(((d1).norm() - 2f64.sqrt()).abs() < 1e-12);
        assert!(((d1 - d0).norm() - 1.0).abs() < 1e-12);
        assert!(
            d0.z.abs() < 1e-12 && d1.z.abs() < 1e-12,
            "stays in the plane"
        );
    }
}
