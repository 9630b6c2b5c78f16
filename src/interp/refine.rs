//! Near-isometric refinement of a solved frame (beyond the paper). The frame is moved
//! towards a discrete shell's rest state: each edge's target length and each interior
//! edge's target dihedral angle are the δ-blend of the end poses' (the weighted mean of
//! all poses' for a blend). The energy is L1-like (Charbonnier) in both, so the errors
//! the shapes' conflict leaves gather on few edges instead of spreading as bends over
//! the surface, and it is minimised by L-BFGS whose initial Hessian is the edge term's
//! stiffness as a graph Laplacian: each edge weighted by its robust weight at the
//! solved frame over its target length squared, factored once per frame
//! (`edge_system`). An iteration costs one 3-column solve and one or two passes over
//! the edges. A volume term, then one Newton step, holds the volume (an open mesh's
//! with its boundary loops capped) to the poses' blend; a facing term keeps each
//! triangle from turning over against the solved frame; and a wall keeps each edge's
//! strain near or below the solved frame's worst.

use std::sync::OnceLock;

use super::cancel::{Cancel, Cancelled};
use super::edge_system::{EdgeFactor, EdgeSystem};
use super::poisson::{PoissonScratch, PoissonSystem};
use crate::geom::{triangle_normal, Caps};
use crate::math::{Point, Vector};
use crate::mesh::Topology;

/// Secant pairs L-BFGS keeps.
const HISTORY: usize = 5;
/// Weight of the bending term against the edge term (per edge, both relative).
const BENDING: f64 = 0.07;
/// Charbonnier widths: residuals below them are penalised quadratically, above
/// linearly (relative edge strain 0.2 %, dihedral angle 0.006 rad).
const EPS_EDGE: f64 = 2e-3;
const EPS_ANGLE: f64 = 6e-3;
/// Weight of the squared relative volume change (closed meshes).
const VOLUME: f64 = 100.0;
/// Weight of the term that keeps triangles from turning over against the solved
/// frame, and the cosine (73°) past which it acts (measured in docs/decisions.md).
const KEEP_FACING: f64 = 0.01;
const FACING: f64 = 0.3;
/// The strain wall: an edge whose relative strain passes this share of the solved
/// frame's worst pays W ((|r| − r_cap) / r_cap)², so the robust energy's gathering of
/// the residue on few edges seldom makes one worse than the solve left its worst.
/// (0.9 and W = 0.3 never did on the cat and the horse, but cost the cat a flipped
/// triangle; docs/quality.md, "Keeping no worse than mms".)
const CAP_SHARE: f64 = 0.95;
const CAP_WEIGHT: f64 = 0.1;
/// Armijo's sufficient-decrease constant and the smallest step tried.
const ARMIJO: f64 = 1e-4;
const MIN_STEP: f64 = 1.0 / 1024.0;

/// What a session's refinement reads, built the first time a frame is refined:
/// the edges, the hinges (interior edges with their two wings), each pose's edge
/// lengths and signed dihedral angles, and the preconditioner's pattern.
#[derive(Default)]
pub struct Shell {
    built: OnceLock<ShellData>,
}

struct ShellData {
    edges: Vec<[u32; 2]>,
    /// [i, j, a, b]: the edge i→j as face A = (i, j, a) runs it, B = (j, i, b).
    hinges: Vec<[u32; 4]>,
    lengths: Vec<Vec<f64>>,
    angles: Vec<Vec<f64>>,
    /// `None` when faer cannot analyse the pattern (then frames are not refined).
    stiffness: Option<EdgeSystem>,
}

impl Shell {
    fn data(
        &self,
        triangles: &[[u32; 3]],
        poses: &[Vec<Point>],
        system: &PoissonSystem,
    ) -> &ShellData {
        self.built
            .get_or_init(|| ShellData::new(triangles, poses, system.reduced_rows()))
    }

    /// Heap bytes it holds once built, counted before it is (so a session's size
    /// does not grow under the cache): 3/2 edges and as many hinges per triangle,
    /// and the preconditioner's symbolic factor, whose pattern is the Poisson
    /// matrix's (`factor_values` entries).
    pub fn heap_bytes(
        triangles: usize,
        poses: usize,
        vertices: usize,
        factor_values: usize,
    ) -> usize {
        let edges = triangles * 3 / 2;
        // Per edge: itself, its hinge, its slots and pattern entry; per vertex: its
        // row, column pointer and diagonal entry; per factor entry one index.
        edges * (8 + 16 + 12 + 8)
            + 2 * edges * 8 * poses
            + vertices * 24
            + (factor_values + vertices) * 8
    }
}

impl ShellData {
    #[cfg(test)]
    fn heap_bytes(&self) -> usize {
        let nested = |v: &[Vec<f64>]| v.iter().map(|x| x.capacity() * 8).sum::<usize>();
        self.edges.capacity() * 8
            + self.hinges.capacity() * 16
            + nested(&self.lengths)
            + nested(&self.angles)
            + self.stiffness.as_ref().map_or(0, EdgeSystem::heap_bytes)
    }

    fn new(
        triangles: &[[u32; 3]],
        poses: &[Vec<Point>],
        (row, rows): (&[Option<u32>], usize),
    ) -> ShellData {
        let vertices = poses.first().map_or(0, Vec::len);
        let topo = Topology::new(vertices, triangles.to_vec());
        let edges = topo.edges().to_vec();
        let mut hinges = Vec::with_capacity(edges.len());
        for (e, &[i, j]) in edges.iter().enumerate() {
            if let &[s, t] = topo.edge_triangles(e) {
                let ts = triangles[s as usize];
                let k = ts.iter().position(|&v| v == i).unwrap_or(0);
                let (i, j) = if ts[(k + 1) % 3] == j { (i, j) } else { (j, i) };
                hinges.push([i, j, third(ts, i, j), third(triangles[t as usize], i, j)]);
            }
        }
        hinges.shrink_to_fit();
        let lengths = poses
            .iter()
            .map(|x| {
                edges
                    .iter()
                    .map(|&[i, j]| (x[j as usize] - x[i as usize]).norm())
                    .collect()
            })
            .collect();
        let angles = poses
            .iter()
            .map(|x| hinges.iter().map(|&h| signed_angle(x, h)).collect())
            .collect();
        ShellData {
            stiffness: EdgeSystem::new(row, rows, &edges),
            edges,
            hinges,
            lengths,
            angles,
        }
    }
}

/// The corner of `t` that is neither `i` nor `j`.
fn third(t: [u32; 3], i: u32, j: u32) -> u32 {
    t.into_iter().find(|&v| v != i && v != j).unwrap_or(t[0])
}

/// `a` brought into (−π, π].
fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

/// The angle from face A's normal to face B's about the edge i→j.
fn signed_angle(x: &[Point], h: [u32; 4]) -> f64 {
    let [i, j, a, b] = h.map(|v| x[v as usize]);
    let e = j - i;
    let (na, nb) = (e.cross(&(a - i)), (i - j).cross(&(b - j)));
    (na.cross(&nb).dot(&e) / e.norm()).atan2(na.dot(&nb))
}

/// Charbonnier's ρ = 2ε(√(r² + ε²) − ε) (r² near 0, 2ε|r| far) and √(r² + ε²): its
/// derivative is 2εr / √(r² + ε²), a division each caller folds into its own.
#[inline]
fn charbonnier(r: f64, eps: f64) -> (f64, f64) {
    let root = (r * r + eps * eps).sqrt();
    (2.0 * eps * (root - eps), root)
}

/// Per-thread workspace: the frame's targets, gradients, the trial point and the
/// secant pairs.
#[derive(Default)]
pub struct RefineScratch {
    length: Vec<f64>,
    angle: Vec<f64>,
    /// cos Θ, sin Θ of each hinge's target angle.
    turn: Vec<[f64; 2]>,
    /// The preconditioner's edge weights and factor.
    weights: Vec<f64>,
    factor: EdgeFactor,
    /// The volume the frame is held to: Σ_p w_p V_p.
    volume: Option<f64>,
    /// The strain wall's r_cap.
    edge_cap: f64,
    /// Each triangle's unit normal in the solved frame.
    solved_normals: Vec<Vector>,
    g: Vec<Vector>,
    trial_g: Vec<Vector>,
    trial: Vec<Point>,
    dir: Vec<Vector>,
    s: Vec<Vec<Vector>>,
    y: Vec<Vec<Vector>>,
}

/// `iterations` L-BFGS steps on the solved frame `out` towards the shell of the poses
/// weighted by `weights`, then one Newton step of the volume (`volume` is the one
/// held, `caps` close an open mesh). The pinned and floating vertices stay where they
/// are.
#[allow(clippy::too_many_arguments)]
pub(super) fn refine(
    shell: &Shell,
    system: &PoissonSystem,
    triangles: &[[u32; 3]],
    caps: &Caps,
    poses: &[Vec<Point>],
    weights: &[(usize, f64)],
    volume: Option<f64>,
    iterations: usize,
    cancel: &Cancel,
    poisson: &mut PoissonScratch,
    scratch: &mut RefineScratch,
    out: &mut [Point],
) -> Result<(), Cancelled> {
    let data = shell.data(triangles, poses, system);
    let Some(stiffness) = &data.stiffness else {
        return Ok(());
    };
    targets(data, weights, volume, scratch);
    unit_normals(triangles, out, &mut scratch.solved_normals);
    edge_weights(data, &scratch.length, out, &mut scratch.weights);
    let worst = worst_strain(data, &scratch.length, out);
    scratch.edge_cap = (CAP_SHARE * worst).max(EPS_EDGE);
    if !stiffness.factor(&scratch.weights, &mut scratch.factor) {
        tracing::warn!("the refinement's preconditioner did not factor: frame left as solved");
        return Ok(());
    }
    cancel.check()?;
    let mesh = (triangles, caps);
    minimise(data, stiffness, mesh, iterations, cancel, scratch, out)?;
    hold(system, mesh, volume, poisson, scratch, out);
    Ok(())
}

/// The largest relative strain |l − L| / L of an edge of `x` against the targets.
fn worst_strain(data: &ShellData, length: &[f64], x: &[Point]) -> f64 {
    data.edges
        .iter()
        .zip(length)
        .filter(|(_, &l)| l > 0.0)
        .map(|(&[i, j], &l)| ((x[j as usize] - x[i as usize]).norm() - l).abs() / l)
        .fold(0.0, f64::max)
}

/// One Newton step of the frame `out`'s volume towards `volume` (closed meshes) along
/// K⁻¹∇V.
fn hold(
    system: &PoissonSystem,
    mesh: Mesh,
    volume: Option<f64>,
    poisson: &mut PoissonScratch,
    scratch: &mut RefineScratch,
    out: &mut [Point],
) {
    if let Some(v) = volume {
        let RefineScratch { trial_g, dir, .. } = scratch;
        volume_direction(system, mesh, poisson, trial_g, dir, out);
        hold_volume(mesh, v, dir, out);
    }
}

/// The triangles and the caps of their boundary loops.
type Mesh<'a> = (&'a [[u32; 3]], &'a Caps);

/// The preconditioner's weight of each edge at the solved frame `x`: the edge term's
/// curvature along the edge, ρ'(r)/r / L² (its Gauss–Newton weight, with the robust
/// energy's reweighting: an edge far from its target is softer), not below a
/// millionth of the mean so every piece stays connected to its pin.
fn edge_weights(data: &ShellData, length: &[f64], x: &[Point], w: &mut Vec<f64>) {
    w.clear();
    w.extend(data.edges.iter().zip(length).map(|(&[i, j], &l)| {
        let r = ((x[j as usize] - x[i as usize]).norm() - l) / l;
        let (_, root) = charbonnier(r, EPS_EDGE);
        2.0 * EPS_EDGE / (root * l * l)
    }));
    let finite = w.iter().filter(|v| v.is_finite());
    let mean = finite.clone().sum::<f64>() / finite.count().max(1) as f64;
    let floor = if mean > 0.0 { mean * 1e-6 } else { 1.0 };
    for v in w.iter_mut() {
        if !(v.is_finite() && *v >= floor) {
            *v = floor;
        }
    }
}

/// The frame's targets from the poses weighted by `weights` ((pose, w_p) summing
/// to 1): lengths Σ w_p l_p, angles θ_first + Σ w_p wrap(θ_p − θ_first) (the blend
/// the short way round) as their cosine and sine, and the `volume` held.
fn targets(data: &ShellData, weights: &[(usize, f64)], volume: Option<f64>, s: &mut RefineScratch) {
    s.volume = volume;
    s.length.clear();
    s.length.resize(data.edges.len(), 0.0);
    for &(p, w) in weights {
        for (l, &lp) in s.length.iter_mut().zip(&data.lengths[p]) {
            *l += w * lp;
        }
    }
    let first = &data.angles[weights[0].0];
    s.angle.clear();
    s.angle.extend_from_slice(first);
    for &(p, w) in &weights[1..] {
        for ((a, &ap), &a0) in s.angle.iter_mut().zip(&data.angles[p]).zip(first) {
            *a += w * wrap(ap - a0);
        }
    }
    s.turn.clear();
    s.turn.extend(s.angle.iter().map(|a| [a.cos(), a.sin()]));
}

/// `iterations` L-BFGS steps on `x` with H₀ = c K_w (K_w the factored edge
/// Laplacian, c = 1 and then from the newest secant pair, sᵀy / sᵀK_w s), each
/// step's length by Armijo backtracking from 1; `cancel` is checked before each step
/// (a step is the slice work stops within: ~130 ms on one thread of a 115K-vertex mesh).
fn minimise(
    data: &ShellData,
    stiffness: &EdgeSystem,
    mesh: Mesh,
    iterations: usize,
    cancel: &Cancel,
    sc: &mut RefineScratch,
    x: &mut [Point],
) -> Result<(), Cancelled> {
    let n = x.len();
    let RefineScratch {
        length,
        turn,
        volume,
        solved_normals,
        g,
        trial_g,
        trial,
        dir,
        s,
        y,
        weights,
        factor,
        edge_cap,
        ..
    } = sc;
    let targets = Targets {
        length,
        turn,
        volume: *volume,
        normals: solved_normals,
        edge_cap: *edge_cap,
    };
    g.resize(n, Vector::zeros());
    trial_g.resize(n, Vector::zeros());
    trial.resize(n, Point::origin());
    dir.resize(n, Vector::zeros());
    s.resize_with(HISTORY, Vec::new);
    y.resize_with(HISTORY, Vec::new);
    let mut history = History {
        s,
        y,
        newest: 0,
        filled: 0,
    };
    let mut f = energy(data, &targets, mesh, x, g);
    let mut inv_c = 1.0;
    for _ in 0..iterations {
        cancel.check()?;
        dir.copy_from_slice(g);
        history.direction(dir, |q| {
            stiffness.solve(factor, q);
            q.iter_mut().for_each(|d| *d *= inv_c);
        });
        let slope = -dot(g, dir);
        if slope.is_nan() || slope >= 0.0 {
            // Not a descent direction: start the history afresh (H₀ alone is one).
            if history.filled == 0 {
                return Ok(());
            }
            history.filled = 0;
            continue;
        }
        let Some(f_new) = backtrack(f, slope, x, dir, trial, |t| {
            energy(data, &targets, mesh, t, trial_g)
        }) else {
            return Ok(());
        };
        if let Some(sy) = history.push(trial, x, trial_g, g) {
            inv_c = laplacian_form(data, weights, &history.s[history.newest]) / sy;
        }
        x.copy_from_slice(trial);
        std::mem::swap(g, trial_g);
        f = f_new;
    }
    Ok(())
}

/// Armijo backtracking from step 1 along −`dir`: the energy at the accepted `trial`
/// point (`None` when no step down to [`MIN_STEP`] decreases it enough).
fn backtrack(
    f: f64,
    slope: f64,
    x: &[Point],
    dir: &[Vector],
    trial: &mut [Point],
    mut energy_at: impl FnMut(&[Point]) -> f64,
) -> Option<f64> {
    let mut step = 1.0;
    loop {
        for ((t, p), d) in trial.iter_mut().zip(x).zip(dir) {
            *t = p - d * step;
        }
        let f_new = energy_at(trial);
        if f_new <= f + ARMIJO * step * slope {
            return Some(f_new);
        }
        if step <= MIN_STEP {
            return None;
        }
        step *= 0.5;
    }
}

/// L-BFGS's ring of secant pairs s = x₊ − x, y = g₊ − g.
struct History<'a> {
    s: &'a mut [Vec<Vector>],
    y: &'a mut [Vec<Vector>],
    newest: usize,
    filled: usize,
}

impl History<'_> {
    /// The two-loop recursion: `dir` (holding g) becomes H⁻¹ g, `initial(q)` turning
    /// q into H₀⁻¹ q in place.
    fn direction(&self, dir: &mut [Vector], initial: impl FnOnce(&mut [Vector])) {
        let mut alpha = [0.0; HISTORY];
        for k in 0..self.filled {
            let slot = (self.newest + HISTORY - k) % HISTORY;
            alpha[slot] = dot(&self.s[slot], dir) / dot(&self.y[slot], &self.s[slot]);
            axpy(-alpha[slot], &self.y[slot], dir);
        }
        initial(dir);
        for k in (0..self.filled).rev() {
            let slot = (self.newest + HISTORY - k) % HISTORY;
            let b = dot(&self.y[slot], dir) / dot(&self.y[slot], &self.s[slot]);
            axpy(alpha[slot] - b, &self.s[slot], dir);
        }
    }

    /// Keeps the pair of the step from `x` to `next` when its curvature sᵀy is
    /// positive (returned); a pair without is dropped and its slot no longer counted.
    fn push(
        &mut self,
        next: &[Point],
        x: &[Point],
        next_g: &[Vector],
        g: &[Vector],
    ) -> Option<f64> {
        let slot = (self.newest + 1) % HISTORY;
        let (s, y) = (&mut self.s[slot], &mut self.y[slot]);
        s.clear();
        s.extend(next.iter().zip(x).map(|(a, b)| a - b));
        y.clear();
        y.extend(next_g.iter().zip(g).map(|(a, b)| a - b));
        let sy = dot(s, y);
        if sy > 0.0 {
            self.newest = slot;
            self.filled = (self.filled + 1).min(HISTORY);
            Some(sy)
        } else {
            // The slot held the oldest pair, now overwritten.
            self.filled = self.filled.min(HISTORY - 1);
            None
        }
    }
}

/// The frame's targets as the energy reads them.
struct Targets<'a> {
    length: &'a [f64],
    turn: &'a [[f64; 2]],
    volume: Option<f64>,
    /// The solved frame's unit normals, which the refinement must not turn over.
    normals: &'a [Vector],
    /// The strain wall's r_cap.
    edge_cap: f64,
}

/// The shell energy at `x` and its gradient in `g`: Σ_e ρ_ε((l − L)/L) + the strain
/// wall + β Σ_h ρ_ε(θ − Θ) + w ((V − V*)/V*)² + the facing term ([`keep_facing`]).
fn energy(data: &ShellData, t: &Targets, mesh: Mesh, x: &[Point], g: &mut [Vector]) -> f64 {
    let triangles = mesh.0;
    g.iter_mut().for_each(|v| *v = Vector::zeros());
    let mut f = 0.0;
    for (&[i, j], &l) in data.edges.iter().zip(t.length) {
        let (i, j) = (i as usize, j as usize);
        let e = x[j] - x[i];
        let len = e.norm();
        if !(len > 0.0 && l > 0.0) {
            continue;
        }
        let r = (len - l) / l;
        let (fv, root) = charbonnier(r, EPS_EDGE);
        f += fv;
        // ρ'(r), then over L |e|.
        let mut dr = 2.0 * EPS_EDGE * r / root;
        let over = r.abs() - t.edge_cap;
        if over > 0.0 {
            f += CAP_WEIGHT * over * over / (t.edge_cap * t.edge_cap);
            dr += 2.0 * CAP_WEIGHT * over * r.signum() / (t.edge_cap * t.edge_cap);
        }
        let de = e * (dr / (l * len));
        g[j] += de;
        g[i] -= de;
    }
    for (&h, &target) in data.hinges.iter().zip(t.turn) {
        f += hinge(x, h, target, g);
    }
    if let Some(v0) = t.volume {
        f += volume_term(mesh, v0, x, g);
    }
    f + keep_facing(triangles, t.normals, x, g)
}

/// γ Σ_t (c₀ − n_t·m_t)² over the triangles whose unit normal n_t has turned more
/// than arccos c₀ from m_t, their normal in the solved frame ([`KEEP_FACING`],
/// [`FACING`]); its gradient added to `g`. The edge and bending terms are robust, so
/// without it a step may fold a small triangle over to straighten its neighbours.
fn keep_facing(triangles: &[[u32; 3]], m: &[Vector], x: &[Point], g: &mut [Vector]) -> f64 {
    let (gamma, c0) = (KEEP_FACING, FACING);
    let mut f = 0.0;
    for (t, m) in triangles.iter().zip(m) {
        let [a, b, c] = t.map(|v| v as usize);
        let (e1, e2) = (x[b] - x[a], x[c] - x[a]);
        let n = e1.cross(&e2);
        let d = n.dot(m);
        // n̂·m ≥ c₀ without a square root in the common case.
        if d > 0.0 && d * d >= c0 * c0 * n.norm_squared() {
            continue;
        }
        let len = n.norm();
        // A triangle degenerate now or as solved (m = 0) has no facing to keep.
        if len == 0.0 || *m == Vector::zeros() {
            continue;
        }
        let nh = n / len;
        let cos = nh.dot(m);
        let u = c0 - cos;
        f += gamma * u * u;
        // ∂(n̂·m)/∂N = (m − n̂(n̂·m))/|N|, N = e1 × e2.
        let w = (m - nh * cos) * (-2.0 * gamma * u / len);
        let (gb, gc) = (e2.cross(&w), w.cross(&e1));
        g[b] += gb;
        g[c] += gc;
        g[a] -= gb + gc;
    }
    f
}

/// Each triangle's unit normal (zero for a degenerate one).
fn unit_normals(triangles: &[[u32; 3]], x: &[Point], out: &mut Vec<Vector>) {
    out.clear();
    out.extend(triangles.iter().map(|t| {
        let [a, b, c] = t.map(|v| x[v as usize]);
        triangle_normal(&a, &b, &c)
    }));
}

/// One hinge's bending term, its gradient added to `g`. The residual θ − Θ comes
/// from θ's sine and cosine against the target's (`target` = (cos Θ, sin Θ)): one
/// arctangent, already in (−π, π]. ∂θ/∂x_a = −N_A |e| / |N_A|² (N_A face A's unnormalised normal), the
/// edge's corners by the wings' projections onto the edge (Bridson et al. 2003).
#[inline]
fn hinge(x: &[Point], h: [u32; 4], target: [f64; 2], g: &mut [Vector]) -> f64 {
    let [i, j, a, b] = h.map(|v| v as usize);
    let (xi, xj, xa, xb) = (x[i], x[j], x[a], x[b]);
    let e = xj - xi;
    let el = e.norm();
    let na = e.cross(&(xa - xi));
    let nb = (xi - xj).cross(&(xb - xj));
    let (la, lb) = (na.norm_squared(), nb.norm_squared());
    if !(el > 0.0 && la > 0.0 && lb > 0.0) {
        return 0.0;
    }
    let en = e * (1.0 / el);
    // atan2 is blind to a common positive scale: |N_A||N_B| need not be divided out.
    let (sin, cos) = (na.cross(&nb).dot(&en), na.dot(&nb));
    let (s, c) = (
        sin * target[0] - cos * target[1],
        cos * target[0] + sin * target[1],
    );
    let r = angle(s, c);
    let (fv, root) = charbonnier(r, EPS_ANGLE);
    // −β ρ'(r) / (|N_A|² |N_B|²), one division.
    let k = -BENDING * 2.0 * EPS_ANGLE * r / (root * la * lb);
    let (ca, cb) = (na * (k * lb), nb * (k * la));
    g[a] += ca * el;
    g[i] += ca * (xa - xj).dot(&en);
    g[j] += ca * (xi - xa).dot(&en);
    g[b] += cb * el;
    g[j] -= cb * (xb - xi).dot(&en);
    g[i] -= cb * (xj - xb).dot(&en);
    BENDING * fv
}

/// atan2(s, c): near 0 (|s| ≤ c/4, most hinges once solved) by its odd series, to
/// t⁷ for |t| ≤ 1/16 and to t¹⁵ beyond (the rest below 4·10⁻¹² either way), cheaper
/// than the library's.
#[inline]
fn angle(s: f64, c: f64) -> f64 {
    if !(c > 0.0 && s.abs() <= 0.25 * c) {
        return s.atan2(c);
    }
    let t = s / c;
    let u = t * t;
    if u <= 1.0 / 256.0 {
        return t * (1.0 + u * (-1.0 / 3.0 + u * (1.0 / 5.0 - u / 7.0)));
    }
    let series = 1.0 / 13.0 - u / 15.0;
    let series = -1.0 / 11.0 + u * series;
    let series = 1.0 / 9.0 + u * series;
    let series = -1.0 / 7.0 + u * series;
    let series = 1.0 / 5.0 + u * series;
    let series = -1.0 / 3.0 + u * series;
    t * (1.0 + u * series)
}

/// w ((V − V*)/V*)² and its gradient (∂V/∂x_a = (x_b × x_c)/6 per triangle).
fn volume_term((triangles, caps): Mesh, target: f64, x: &[Point], g: &mut [Vector]) -> f64 {
    let v: f64 = (triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|k| x[k as usize].coords);
            a.dot(&b.cross(&c))
        })
        .sum::<f64>()
        + caps.volume6(x))
        / 6.0;
    let r = (v - target) / target;
    let c = VOLUME * 2.0 * r / (6.0 * target);
    for t in triangles {
        let [a, b, cc] = t.map(|k| x[k as usize].coords);
        g[t[0] as usize] += b.cross(&cc) * c;
        g[t[1] as usize] += cc.cross(&a) * c;
        g[t[2] as usize] += a.cross(&b) * c;
    }
    caps.add_gradient6(x, c, g);
    VOLUME * r * r
}

/// sᵀ K_w s = Σ_e w_e |s_i − s_j|² (s is 0 where no step moves).
fn laplacian_form(data: &ShellData, weights: &[f64], s: &[Vector]) -> f64 {
    data.edges
        .iter()
        .zip(weights)
        .map(|(&[i, j], &w)| w * (s[i as usize] - s[j as usize]).norm_squared())
        .sum()
}

/// One Newton step of the frame `out`'s volume towards `volume` (closed meshes) along
/// ∇V itself (each vertex along its area-weighted normal): no solve, for the small
/// changes a blend of refined frames leaves.
pub(super) fn hold_along_normals(
    mesh: Mesh,
    volume: Option<f64>,
    scratch: &mut RefineScratch,
    out: &mut [Point],
) {
    if let Some(v) = volume {
        volume_gradient(mesh, out, &mut scratch.dir);
        hold_volume(mesh, v, &scratch.dir, out);
    }
}

/// ∇V at `x` (times 6): Σ over each vertex's triangles of the opposite edge's cross
/// product, and the caps'.
fn volume_gradient((triangles, caps): Mesh, x: &[Point], grad: &mut Vec<Vector>) {
    grad.clear();
    grad.resize(x.len(), Vector::zeros());
    for t in triangles {
        let [a, b, c] = t.map(|v| x[v as usize].coords);
        grad[t[0] as usize] += b.cross(&c);
        grad[t[1] as usize] += c.cross(&a);
        grad[t[2] as usize] += a.cross(&b);
    }
    caps.add_gradient6(x, 1.0, grad);
}

/// K⁻¹∇V at `x`: the smoothest change of the frame that moves its volume, in the
/// Poisson energy's own metric.
fn volume_direction(
    system: &PoissonSystem,
    mesh: Mesh,
    poisson: &mut PoissonScratch,
    grad: &mut Vec<Vector>,
    step: &mut Vec<Vector>,
    x: &[Point],
) {
    volume_gradient(mesh, x, grad);
    system.solve_vertex_rhs(|v| grad[v as usize], poisson, step);
}

/// One Newton step of the volume towards `target` along `step`: x += λ step with
/// λ = (target − V) / (∇V · step).
fn hold_volume((triangles, caps): Mesh, target: f64, step: &[Vector], x: &mut [Point]) {
    let (mut v, mut along) = (0.0, 0.0);
    for t in triangles {
        let [a, b, c] = t.map(|v| x[v as usize].coords);
        let [da, db, dc] = t.map(|v| step[v as usize]);
        let (bc, ca, ab) = (b.cross(&c), c.cross(&a), a.cross(&b));
        v += a.dot(&bc);
        along += bc.dot(&da) + ca.dot(&db) + ab.dot(&dc);
    }
    // The caps' share: their volume, and their gradient along the step.
    v += caps.volume6(x);
    along += caps.gradient6_along(x, step);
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

fn axpy(a: f64, x: &[Vector], y: &mut [Vector]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += x * a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rotation;

    /// The strip's reduced rows: vertex 0 fixed.
    const ROWS: [Option<u32>; 6] = [None, Some(0), Some(1), Some(2), Some(3), Some(4)];

    /// A bent strip of four triangles around vertex 0 with a hinge at each interior
    /// edge, and a closed tetrahedron for the volume.
    fn strip() -> (Vec<[u32; 3]>, Vec<Point>) {
        let x = vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(1.0, 0.0, 0.1),
            Point::new(0.6, 0.9, -0.2),
            Point::new(-0.5, 0.8, 0.3),
            Point::new(-0.9, -0.3, -0.1),
            Point::new(0.2, -1.0, 0.25),
        ];
        let tris = vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]];
        (tris, x)
    }

    #[test]
    fn the_energys_gradient_is_its_derivative() {
        let (tris, x) = strip();
        let data = ShellData::new(&tris, std::slice::from_ref(&x), (&ROWS, 5));
        assert_eq!(data.hinges.len(), 3, "the strip's interior edges");
        // Targets away from the current shape so every term is off its minimum.
        let length: Vec<f64> = data.lengths[0].iter().map(|l| l * 1.01).collect();
        let turn: Vec<[f64; 2]> = data.angles[0]
            .iter()
            .map(|a| [(a + 0.05).cos(), (a + 0.05).sin()])
            .collect();
        let volume = Some(0.5);
        // Half the triangles' solved normals turned 120° from where they face now, so
        // the facing term acts on them.
        let mut normals = Vec::new();
        unit_normals(&tris, &x, &mut normals);
        let away = Rotation::from_axis_angle(&Vector::x_axis(), 2.1);
        normals.iter_mut().step_by(2).for_each(|n| *n = away * *n);
        let t = Targets {
            length: &length,
            turn: &turn,
            volume,
            normals: &normals,
            // Below the targets' strain of 1 %, so the wall acts too.
            edge_cap: 0.005,
        };
        let caps = Caps::new(&tris, x.len()).unwrap();
        let mesh = (tris.as_slice(), &caps);
        let mut g = vec![Vector::zeros(); x.len()];
        assert!(keep_facing(&tris, &normals, &x, &mut g) > 0.0);
        let mut g = vec![Vector::zeros(); x.len()];
        energy(&data, &t, mesh, &x, &mut g);
        let mut scratch = g.clone();
        for v in 0..x.len() {
            for c in 0..3 {
                let h = 1e-6;
                let (mut up, mut down) = (x.clone(), x.clone());
                up[v][c] += h;
                down[v][c] -= h;
                let fd = (energy(&data, &t, mesh, &up, &mut scratch)
                    - energy(&data, &t, mesh, &down, &mut scratch))
                    / (2.0 * h);
                assert!(
                    (fd - g[v][c]).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "vertex {v}, axis {c}: {} against the difference quotient {fd}",
                    g[v][c]
                );
            }
        }
    }

    #[test]
    fn a_pose_is_the_minimum_of_its_own_shell() {
        let (tris, x) = strip();
        let data = ShellData::new(&tris, std::slice::from_ref(&x), (&ROWS, 5));
        let turn: Vec<[f64; 2]> = data.angles[0].iter().map(|a| [a.cos(), a.sin()]).collect();
        let mut normals = Vec::new();
        unit_normals(&tris, &x, &mut normals);
        let t = Targets {
            length: &data.lengths[0],
            turn: &turn,
            volume: None,
            normals: &normals,
            edge_cap: EPS_EDGE,
        };
        let caps = Caps::default();
        let mut g = vec![Vector::new(1.0, 1.0, 1.0); x.len()];
        assert_eq!(energy(&data, &t, (&tris, &caps), &x, &mut g), 0.0);
        assert!(g.iter().all(|v| v.norm() < 1e-12));
    }

    #[test]
    fn a_sessions_estimate_covers_the_shell_it_builds() {
        use crate::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
        let c = Character::new(
            CharacterKind::Star { arms: 4 },
            &CharacterParams {
                resolution: 20,
                ..Default::default()
            },
        );
        let keys = [
            JointPose::rest(c.part_count()),
            c.random_pose(3, &PoseRange::default()),
        ];
        let set = c.pose_set(&keys).unwrap();
        let topo = set.topology();
        let system = PoissonSystem::new(topo, set.pose(0), &[]).unwrap();
        let data = ShellData::new(topo.triangles(), set.poses(), system.reduced_rows());
        let built = data.heap_bytes();
        let estimate = Shell::heap_bytes(
            topo.triangles().len(),
            set.pose_count(),
            topo.vertex_count(),
            system.factor_len(),
        );
        assert!(
            built <= estimate && estimate <= 2 * built,
            "estimated {estimate} bytes, built {built}"
        );
    }

    #[test]
    fn the_series_arctangent_is_the_librarys() {
        for k in -400..=400 {
            let a = k as f64 * 0.004; // −1.6 … 1.6 rad: both series and the library
            for r in [0.5, 1.0, 3.0] {
                let (s, c) = (r * a.sin(), r * a.cos());
                let e = (angle(s, c) - s.atan2(c)).abs();
                assert!(e < 1e-11, "{a} rad at radius {r}: off by {e:e}");
            }
        }
    }

    #[test]
    fn angles_blend_the_short_way_round() {
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap(-0.25) + 0.25).abs() < 1e-15);
        assert!((wrap(2.0 * std::f64::consts::PI - 0.1) + 0.1).abs() < 1e-12);
    }
}
