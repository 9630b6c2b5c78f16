//! Multi-pose QEM simplification (paper §4.2, DESIGN "QEM hierarchy").
//!
//! All poses are simplified together: one edge-collapse sequence, the error of a
//! collapse is the sum of the poses' quadric errors, and each pose places the new
//! vertex by its own quadric. A collapse is refused when it would flip (or flatten) a
//! triangle in any pose, or break manifoldness (link condition). Every collapse is
//! recorded so it can be undone as a [`VertexSplit`].
//!
//! Triangles keep their original ids at every level: a level is the set of original
//! triangles still alive, with their corners remapped to surviving vertices.

use std::cmp::Ordering;
use std::sync::Arc;

use rayon::prelude::*;

use super::error::ExtractError;
use super::queue::MinQueue;
use super::stop::Stop;

mod lanes;
mod split;
use crate::math::{Point, Vector};
use crate::mesh::Topology;

/// One mesh of the hierarchy: the alive triangles (original ids) with their current
/// corners (original vertex ids), and per pose the positions of every vertex id
/// (meaningful for the vertices the triangles use).
#[derive(Clone, Debug)]
pub struct Level {
    pub triangles: Vec<u32>,
    pub corners: Vec<[u32; 3]>,
    pub positions: Vec<Vec<Point>>,
}

/// The inverse of one edge collapse: vertex `removed` comes back from `kept`, and the
/// triangles it removed are restored. Each restored triangle lay between two
/// triangles (across its edges other than `kept`–`removed`), which become its
/// neighbours again; `None` where there was none (a boundary).
#[derive(Clone, Debug, PartialEq)]
pub struct VertexSplit {
    pub kept: u32,
    pub removed: u32,
    pub restored: Vec<(u32, [Option<u32>; 2])>,
}

/// The simplification hierarchy: `levels[0]` is the coarsest, the last is the input
/// mesh. Going from level i to i+1 undoes `splits[i]` in order (the collapses in
/// reverse).
#[derive(Clone, Debug)]
pub struct MeshHierarchy {
    pub levels: Vec<Arc<Level>>,
    pub splits: Vec<Vec<VertexSplit>>,
}

/// Symmetric 4×4 quadric, upper triangle: a² ab ac ad b² bc bd c² cd d².
#[derive(Clone, Copy, Debug, Default)]
struct Quadric([f64; 10]);

impl Quadric {
    fn plane(n: &Vector, d: f64, w: f64) -> Quadric {
        let (a, b, c) = (n.x, n.y, n.z);
        Quadric([
            a * a * w,
            a * b * w,
            a * c * w,
            a * d * w,
            b * b * w,
            b * c * w,
            b * d * w,
            c * c * w,
            c * d * w,
            d * d * w,
        ])
    }
    /// w‖x − p‖².
    fn point(p: &Point, w: f64) -> Quadric {
        let (x, y, z) = (p.x, p.y, p.z);
        Quadric([
            w,
            0.0,
            0.0,
            -w * x,
            w,
            0.0,
            -w * y,
            w,
            -w * z,
            w * (x * x + y * y + z * z),
        ])
    }
    fn add(&mut self, o: &Quadric) {
        for k in 0..10 {
            self.0[k] += o.0[k];
        }
    }
    #[cfg(test)]
    fn sum(a: &Quadric, b: &Quadric) -> Quadric {
        let mut q = *a;
        q.add(b);
        q
    }
    /// The scalar reference of [`lanes::error`] (tested against it).
    #[cfg(test)]
    fn error(&self, p: &Point) -> f64 {
        let q = &self.0;
        let (x, y, z) = (p.x, p.y, p.z);
        q[0] * x * x
            + 2.0 * q[1] * x * y
            + 2.0 * q[2] * x * z
            + 2.0 * q[3] * x
            + q[4] * y * y
            + 2.0 * q[5] * y * z
            + 2.0 * q[6] * y
            + q[7] * z * z
            + 2.0 * q[8] * z
            + q[9]
    }
    /// The minimizer of Q(x) + μ‖x − m‖², m the edge midpoint, μ = 10⁻³·tr(A)/3: the
    /// scalar reference of [`lanes::optimum`] (tested against it).
    ///
    /// The small pull toward the midpoint keeps the solve well conditioned where the
    /// quadric is nearly singular (along a tube, on a flat patch). Without it the
    /// optimum there is fixed by rounding noise, differently in every pose, and a rigid
    /// part stops moving rigidly at coarse levels. Both terms are invariant under a
    /// rigid motion of the pose, so a rigid part's new vertices move with it exactly.
    #[cfg(test)]
    fn optimum(&self, a: &Point, b: &Point) -> Point {
        let q = &self.0;
        let mid = Point::from((a.coords + b.coords) * 0.5);
        let mu = 1e-3 * (q[0] + q[4] + q[7]) / 3.0;
        if mu.is_nan() || mu <= 0.0 {
            return mid;
        }
        // Symmetric 3×3 solve by cofactors.
        let (sa, sb, sc, sd, se, sf) = (q[0] + mu, q[1], q[2], q[4] + mu, q[5], q[7] + mu);
        let r = [mu * mid.x - q[3], mu * mid.y - q[6], mu * mid.z - q[8]];
        let c00 = sd * sf - se * se;
        let c01 = sc * se - sb * sf;
        let c02 = sb * se - sc * sd;
        let c11 = sa * sf - sc * sc;
        let c12 = sb * sc - sa * se;
        let c22 = sa * sd - sb * sb;
        let det = sa * c00 + sb * c01 + sc * c02;
        if det.is_nan() || det == 0.0 {
            return mid;
        }
        let inv = 1.0 / det;
        let x = Point::new(
            (c00 * r[0] + c01 * r[1] + c02 * r[2]) * inv,
            (c01 * r[0] + c11 * r[1] + c12 * r[2]) * inv,
            (c02 * r[0] + c12 * r[1] + c22 * r[2]) * inv,
        );
        if x.coords.iter().all(|c| c.is_finite()) {
            x
        } else {
            mid
        }
    }
}

/// Weight of the per-vertex point quadric relative to the plane quadrics (per unit area).
const POINT_WEIGHT: f64 = 0.05;

/// Weight of the plane through a boundary edge, perpendicular to its triangle, against
/// a triangle's own plane (Garland & Heckbert's open-boundary penalty, scaled by the
/// edge's squared length): large, so open boundaries collapse last and keep their shape.
const BOUNDARY_WEIGHT: f64 = 100.0;

/// Every vertex's quadric in every pose (`pose_major[p · nv + v]`): area-weighted plane
/// quadrics plus a point quadric per vertex, and boundary-preserving planes.
fn pose_quadrics(topo: &Topology, poses: &[Vec<Point>]) -> Vec<Quadric> {
    let nv = topo.vertex_count();
    let tris = topo.triangles();
    let mut pose_major = vec![Quadric::default(); poses.len() * nv];
    // Per pose in parallel.
    pose_major
        .par_chunks_mut(nv)
        .enumerate()
        .for_each(|(p, qs)| {
            let x = &poses[p];
            for t in tris {
                let [a, b, c] = t.map(|v| x[v as usize]);
                let n = (b - a).cross(&(c - a));
                let len = n.norm();
                if len <= 0.0 {
                    continue;
                }
                let unit = n / len;
                let q = Quadric::plane(&unit, -unit.dot(&a.coords), len * 0.5);
                for &v in t {
                    qs[v as usize].add(&q);
                    // A point quadric at the vertex: where the planes leave a direction free
                    // (along a tube, across a flat patch) moving far still costs, so QEM
                    // does not make slivers spanning a whole part and its joints.
                    qs[v as usize].add(&Quadric::point(
                        &x[v as usize],
                        POINT_WEIGHT * len * 0.5 / 3.0,
                    ));
                }
            }
            for e in 0..topo.edges().len() {
                let et = topo.edge_triangles(e);
                if et.len() != 1 {
                    continue;
                }
                let [a, b] = topo.edges()[e];
                let t = tris[et[0] as usize];
                let [p0, p1, p2] = t.map(|v| x[v as usize]);
                let n = (p1 - p0).cross(&(p2 - p0));
                let edge = x[b as usize] - x[a as usize];
                let side = edge.cross(&n);
                let len = side.norm();
                if len > 0.0 {
                    let unit = side / len;
                    let w = BOUNDARY_WEIGHT * edge.norm_squared();
                    let q = Quadric::plane(&unit, -unit.dot(&x[a as usize].coords), w);
                    qs[a as usize].add(&q);
                    qs[b as usize].add(&q);
                }
            }
        });
    pose_major
}

/// A collapse that turns a surviving triangle's normal past this cosine (~87°) would
/// fold the surface and is refused.
const MIN_NORMAL_COS: f64 = 0.05;

/// A queued edge u–v (u < v) and its cost when it was queued, after `made` collapses.
/// Packed to 20 bytes: the queue of a large mesh holds millions of them, and a pop's
/// cost is its cache misses.
#[derive(Clone, Copy, Debug)]
#[repr(C, packed(4))]
struct Candidate {
    cost: f64,
    u: u32,
    v: u32,
    made: u32,
}
impl PartialEq for Candidate {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Candidate {
    // The cheapest first; ties broken by ids so the sequence is deterministic.
    fn cmp(&self, o: &Self) -> Ordering {
        // Fields by value: a packed field has no aligned reference.
        let (a, b) = (self.cost, o.cost);
        a.total_cmp(&b)
            .then({ self.u }.cmp(&{ o.u }))
            .then({ self.v }.cmp(&{ o.v }))
    }
}

struct State {
    poses: usize,
    verts: usize,
    corners: Vec<[u32; 3]>,
    alive: Vec<bool>,
    alive_count: usize,
    vert_tris: Vec<Vec<u32>>,
    /// Vertex-major positions, vpos[v * poses + p]: a collapse reads all poses of two
    /// vertices, so they sit together in memory.
    vpos: Vec<Point>,
    /// Vertex-major quadrics, quadrics[v * poses + p].
    quadrics: Vec<Quadric>,
    /// Collapses made so far, and per vertex how many had been made when it last
    /// changed: a candidate queued before a change of its ends is stale.
    collapses: u32,
    changed: Vec<u32>,
    vert_alive: Vec<bool>,
    /// Vertices no collapse may move (a half's seam corners, `split`); empty for none.
    frozen: Vec<bool>,
    /// Smallest allowed cos between a triangle's normal before and after a collapse.
    min_normal_cos: f64,
    /// Whether the per-pose solves run as AVX2 lanes ([`lanes`]).
    avx2: bool,
    scratch: Scratch,
}

/// Triangle counts of the levels (coarsest first), paper §6: level i has
/// `coarsest + (n_f − coarsest)/(l − 1)·(i − 1)` triangles; a mesh with at most
/// `coarsest` triangles has one level.
pub fn level_targets(triangles: usize, levels: usize, coarsest: usize) -> Vec<usize> {
    if triangles <= coarsest || levels <= 1 {
        return vec![triangles];
    }
    (1..=levels)
        .map(|i| coarsest + (triangles - coarsest) * (i - 1) / (levels - 1))
        .collect()
}

/// Called with each level as the simplification makes it, the input's first, then
/// finer to coarser, so a caller can start on a level while the coarser ones are made.
pub(crate) type Observer<'a> = Option<&'a (dyn Fn(&Arc<Level>) + Sync)>;

/// `level` shared, handed to `observe` first if there is one.
fn handed(level: Level, observe: Observer) -> Arc<Level> {
    let level = Arc::new(level);
    if let Some(observe) = observe {
        observe(&level);
    }
    level
}

/// Whether a mesh of `triangles` is simplified as two halves at once, which keeps
/// both cores busy.
pub(crate) fn splits(triangles: usize, targets: &[usize]) -> bool {
    in_halves(triangles, targets, split::SPLIT_FROM)
}

/// Whether a mesh of `triangles` is simplified in halves when that starts at `split_from`.
fn in_halves(triangles: usize, targets: &[usize], split_from: usize) -> bool {
    triangles >= split_from && targets.len() >= 3
}

/// Builds the hierarchy for `targets` (triangle counts, coarsest first, the last the
/// input count). Stops early, with a coarser level holding more triangles than asked,
/// if no valid collapse is left.
/// Gives up when `stop` says so (checked every few thousand collapses).
pub fn simplify(
    topo: &Topology,
    poses: &[Vec<Point>],
    targets: &[usize],
    stop: &Stop,
) -> Result<MeshHierarchy, ExtractError> {
    simplify_observed(topo, poses, targets, stop, None)
}

/// [`simplify`], handing each level to `observe` (if any) as it is made.
pub(crate) fn simplify_observed(
    topo: &Topology,
    poses: &[Vec<Point>],
    targets: &[usize],
    stop: &Stop,
    observe: Observer,
) -> Result<MeshHierarchy, ExtractError> {
    simplify_with(topo, poses, targets, stop, split::SPLIT_FROM, observe)
}

/// [`simplify`], the finer levels in two halves at once from `split_from` triangles.
pub(crate) fn simplify_with(
    topo: &Topology,
    poses: &[Vec<Point>],
    targets: &[usize],
    stop: &Stop,
    split_from: usize,
    observe: Observer,
) -> Result<MeshHierarchy, ExtractError> {
    stop.check()?;
    if in_halves(topo.triangles().len(), targets, split_from) {
        return split::simplify_split(topo, poses, targets, stop, observe);
    }
    let mut st = State::new(topo, poses);
    let mut heap = st.queue(topo.edges());
    let input = handed(st.snapshot(), observe);
    st.collapse_levels(
        targets.iter().rev().skip(1),
        &mut heap,
        Vec::new(),
        (vec![input], Vec::new()),
        (targets.len(), observe),
        stop,
    )
}

impl MeshHierarchy {
    /// The hierarchy from its levels finest first (and the splits between them),
    /// padded to `levels` with the coarsest when the simplification ran out of collapses.
    fn from_reversed(
        mut levels_rev: Vec<Arc<Level>>,
        mut splits_rev: Vec<Vec<VertexSplit>>,
        levels: usize,
    ) -> MeshHierarchy {
        while levels_rev.len() < levels {
            splits_rev.push(Vec::new());
            levels_rev.push(levels_rev.last().expect("the input level").clone());
        }
        levels_rev.reverse();
        splits_rev.reverse();
        MeshHierarchy {
            levels: levels_rev,
            splits: splits_rev,
        }
    }
}

impl State {
    /// The input mesh, every vertex with its quadrics (vertex-major: `v · poses + p`).
    fn new(topo: &Topology, poses: &[Vec<Point>]) -> State {
        let nv = topo.vertex_count();
        let np = poses.len();
        let pose_major = pose_quadrics(topo, poses);
        State::from_parts(
            np,
            topo.triangles().to_vec(),
            vec![true; topo.triangles().len()],
            (0..nv * np).map(|i| poses[i % np][i / np]).collect(),
            (0..nv * np)
                .map(|i| pose_major[(i % np) * nv + i / np])
                .collect(),
            vec![true; nv],
            Vec::new(),
        )
    }

    /// A mesh part way through (or at the start of) its simplification: the alive
    /// triangles' corners, the vertices' positions and quadrics (vertex-major), and
    /// the vertices no collapse may touch (`frozen`, empty for none).
    fn from_parts(
        poses: usize,
        corners: Vec<[u32; 3]>,
        alive: Vec<bool>,
        vpos: Vec<Point>,
        quadrics: Vec<Quadric>,
        vert_alive: Vec<bool>,
        frozen: Vec<bool>,
    ) -> State {
        let nv = vert_alive.len();
        let mut vert_tris = vec![Vec::new(); nv];
        for (t, c) in corners.iter().enumerate() {
            if alive[t] {
                for &v in c {
                    vert_tris[v as usize].push(t as u32);
                }
            }
        }
        State {
            poses,
            verts: nv,
            alive_count: alive.iter().filter(|&&a| a).count(),
            corners,
            alive,
            vert_tris,
            vpos,
            quadrics,
            collapses: 0,
            changed: vec![0; nv],
            vert_alive,
            frozen,
            min_normal_cos: MIN_NORMAL_COS,
            avx2: lanes::has_avx2(),
            scratch: Scratch::default(),
        }
    }

    /// The queue of `edges` (costed in parallel), those touching a frozen vertex left out.
    fn queue(&self, edges: &[[u32; 2]]) -> MinQueue<Candidate> {
        MinQueue::from_vec(
            edges
                .par_iter()
                .filter(|&&[u, v]| !self.is_frozen(u) && !self.is_frozen(v))
                .map(|&[u, v]| self.candidate(u, v))
                .collect(),
        )
    }

    fn is_frozen(&self, v: u32) -> bool {
        self.frozen.get(v as usize).copied().unwrap_or(false)
    }

    /// Collapses to each of `targets` (descending) in turn, pushing each level reached
    /// and the splits leading from it to the level before onto `done` (finest first),
    /// and returns the hierarchy of `levels` levels. `carried` are collapses already
    /// made towards the first target (in collapse order).
    fn collapse_levels<'t>(
        &mut self,
        targets: impl Iterator<Item = &'t usize>,
        heap: &mut MinQueue<Candidate>,
        mut carried: Vec<VertexSplit>,
        done: (Vec<Arc<Level>>, Vec<Vec<VertexSplit>>),
        (levels, observe): (usize, Observer),
        stop: &Stop,
    ) -> Result<MeshHierarchy, ExtractError> {
        let (mut levels_rev, mut splits_rev) = done;
        let mut popped = 0u32;
        for &target in targets {
            let mut splits = std::mem::take(&mut carried);
            splits.extend(self.collapse_to(target, heap, &mut popped, stop)?);
            // Undoing goes in reverse collapse order.
            splits.reverse();
            splits_rev.push(splits);
            levels_rev.push(handed(self.snapshot(), observe));
            if heap.is_empty() {
                break; // nothing left to collapse: the coarser levels are all this one
            }
        }
        Ok(MeshHierarchy::from_reversed(levels_rev, splits_rev, levels))
    }

    /// Collapses the cheapest valid edges until `target` triangles are left (or none
    /// is); returns the splits in collapse order. `popped` counts heap pops across
    /// levels, for the stop checks.
    fn collapse_to(
        &mut self,
        target: usize,
        heap: &mut MinQueue<Candidate>,
        popped: &mut u32,
        stop: &Stop,
    ) -> Result<Vec<VertexSplit>, ExtractError> {
        let mut splits = Vec::new();
        // A re-costed edge still cheaper than the queue's top: next without a round trip
        // through the queue (the same order as pushing and popping it).
        let mut next: Option<Candidate> = None;
        while self.alive_count > target {
            *popped = popped.wrapping_add(1);
            if *popped % 4096 == 0 {
                stop.check()?;
            }
            let Some(c) = next.take().or_else(|| heap.pop()) else {
                break;
            };
            if !self.vert_alive[c.u as usize] || !self.vert_alive[c.v as usize] {
                continue;
            }
            if self.changed[c.u as usize] > c.made || self.changed[c.v as usize] > c.made {
                // Summed quadrics only grow, so a stale cost is a lower bound of the
                // current one: re-cost the edge only now that it reached the top.
                let fresh = self.candidate(c.u, c.v);
                if heap.peek().is_none_or(|top| fresh <= *top) {
                    next = Some(fresh);
                } else {
                    heap.push(fresh);
                }
                continue;
            }
            if let Some(split) = self.try_collapse(c.u, c.v) {
                splits.push(split);
                // Edges u–w that were v–w are new; u's old edges wait, stale, in the heap.
                for i in 0..self.scratch.inherited.len() {
                    let w = self.scratch.inherited[i];
                    if !self.is_frozen(w) {
                        heap.push(self.candidate(c.u, w));
                    }
                }
            }
        }
        Ok(splits)
    }
}

impl State {
    fn snapshot(&self) -> Level {
        let triangles: Vec<u32> = (0..self.corners.len() as u32)
            .filter(|&t| self.alive[t as usize])
            .collect();
        let corners = triangles
            .iter()
            .map(|&t| self.corners[t as usize])
            .collect();
        Level {
            triangles,
            corners,
            positions: (0..self.poses)
                .map(|p| {
                    (0..self.verts)
                        .map(|v| self.vpos[v * self.poses + p])
                        .collect()
                })
                .collect(),
        }
    }

    fn candidate(&self, a: u32, b: u32) -> Candidate {
        let (u, v) = (a.min(b), a.max(b));
        Candidate {
            cost: self.cost(u, v),
            u,
            v,
            made: self.collapses,
        }
    }

    /// The collapse's error: the sum over poses of each pose's summed quadric at its
    /// optimum ([`lanes::cost`], four poses at a time).
    fn cost(&self, u: u32, v: u32) -> f64 {
        lanes::cost(self.avx2, &self.ends(u, v))
    }

    /// The quadrics and positions of edge u–v's ends in every pose.
    fn ends(&self, u: u32, v: u32) -> lanes::Ends<'_> {
        let (ui, vi, np) = (u as usize * self.poses, v as usize * self.poses, self.poses);
        lanes::Ends {
            qu: &self.quadrics[ui..ui + np],
            qv: &self.quadrics[vi..vi + np],
            pu: &self.vpos[ui..ui + np],
            pv: &self.vpos[vi..vi + np],
        }
    }

    /// The sorted distinct neighbours of `u` into `out`.
    fn neighbors(&self, u: u32, out: &mut Vec<u32>) {
        out.clear();
        for &t in &self.vert_tris[u as usize] {
            out.extend(self.corners[t as usize].into_iter().filter(|&w| w != u));
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Collapses v into u when valid; returns the split that undoes it, and leaves the
    /// neighbours u inherits from v (its new edges) in `scratch.inherited`. Valid: a
    /// manifold edge meeting the link condition, no triangle flipped or degenerate in
    /// any pose at the new positions, no duplicate triangle.
    fn try_collapse(&mut self, u: u32, v: u32) -> Option<VertexSplit> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let split = self.try_collapse_with(u, v, &mut scratch);
        self.scratch = scratch;
        split
    }

    fn try_collapse_with(&mut self, u: u32, v: u32, sc: &mut Scratch) -> Option<VertexSplit> {
        sc.inherited.clear();
        let edge = self.collapsible_edge(u, v, sc)?;
        self.optimal_positions(u, v, &mut sc.positions);
        if self.collapse_folds(u, v, edge.shared(), &sc.positions)
            || self.collapse_duplicates(u, v, edge.shared())
        {
            return None;
        }
        let restored = edge
            .shared()
            .iter()
            .zip(edge.opposite())
            .map(|(&t, &a)| (t, [u, v].map(|x| self.across(t, a, x))))
            .collect();
        self.collapse(u, v, &edge, sc);
        sc.inherited.extend(
            sc.nv
                .iter()
                .copied()
                .filter(|&w| w != u && sc.nu.binary_search(&w).is_err()),
        );
        Some(VertexSplit {
            kept: u,
            removed: v,
            restored,
        })
    }

    /// The edge (u, v) if its collapse keeps the surface a manifold: at most two
    /// triangles on it, the link condition, and not the last tetrahedron of a piece.
    /// Leaves the sorted neighbours of u and v in `sc.nu`, `sc.nv`.
    fn collapsible_edge(&self, u: u32, v: u32, sc: &mut Scratch) -> Option<CollapsedEdge> {
        let mut edge = CollapsedEdge {
            shared: [0; 2],
            opposite: [0; 2],
            len: 0,
        };
        for &t in &self.vert_tris[u as usize] {
            let c = self.corners[t as usize];
            if !c.contains(&v) {
                continue;
            }
            if edge.len == 2 {
                return None; // a non-manifold edge
            }
            edge.shared[edge.len] = t;
            edge.opposite[edge.len] = c.into_iter().find(|&w| w != u && w != v).unwrap_or(u);
            edge.len += 1;
        }
        if edge.len == 0 {
            return None; // not an edge any more
        }
        // Link condition: the common neighbours of u and v are exactly the opposite corners.
        self.neighbors(u, &mut sc.nu);
        self.neighbors(v, &mut sc.nv);
        let common = sc
            .nu
            .iter()
            .filter(|w| sc.nv.binary_search(w).is_ok())
            .count();
        if common != edge.len {
            return None;
        }
        // A closed piece of four vertices (tetrahedron) must not collapse further.
        if sc.nu.len() + sc.nv.len() <= 6 {
            return None;
        }
        Some(edge)
    }

    /// The merged vertex's position in every pose, the optimum of the summed quadrics,
    /// into `out`.
    fn optimal_positions(&self, u: u32, v: u32, out: &mut Vec<Point>) {
        lanes::optima(self.avx2, &self.ends(u, v), out);
    }

    /// Whether a triangle that moves (around u or v, not on the edge) would flip or
    /// degenerate in some pose.
    fn collapse_folds(&self, u: u32, v: u32, shared: &[u32], new_pos: &[Point]) -> bool {
        for &w in [u, v].iter() {
            for &t in &self.vert_tris[w as usize] {
                if shared.contains(&t) {
                    continue;
                }
                let c = self.corners[t as usize];
                for (p, np) in new_pos.iter().enumerate() {
                    let before = c.map(|k| self.vpos[k as usize * self.poses + p]);
                    let after = c.map(|k| {
                        if k == u || k == v {
                            *np
                        } else {
                            self.vpos[k as usize * self.poses + p]
                        }
                    });
                    let n0 = (before[1] - before[0]).cross(&(before[2] - before[0]));
                    let n1 = (after[1] - after[0]).cross(&(after[2] - after[0]));
                    let (l0, l1) = (n0.norm(), n1.norm());
                    if l1 <= 1e-14 * (after[1] - after[0]).norm_squared().max(1e-300)
                        || n0.dot(&n1) < self.min_normal_cos * l0 * l1
                    {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Whether the collapse would make two triangles on the same three vertices.
    fn collapse_duplicates(&self, u: u32, v: u32, shared: &[u32]) -> bool {
        for &t in &self.vert_tris[v as usize] {
            if shared.contains(&t) {
                continue;
            }
            let mut c = self.corners[t as usize].map(|k| if k == v { u } else { k });
            c.sort_unstable();
            for &s in &self.vert_tris[u as usize] {
                if shared.contains(&s) {
                    continue;
                }
                let mut d = self.corners[s as usize];
                d.sort_unstable();
                if c == d {
                    return true;
                }
            }
        }
        false
    }

    /// The neighbour of triangle t (corners x, a, …) across its edge (x, a).
    fn across(&self, t: u32, a: u32, x: u32) -> Option<u32> {
        self.vert_tris[x as usize].iter().copied().find(|&s| {
            s != t && self.corners[s as usize].contains(&a) && self.corners[s as usize].contains(&x)
        })
    }

    /// Removes the edge's triangles, moves v's others to u, and gives u the new
    /// positions (`sc.positions`) and v's quadrics.
    fn collapse(&mut self, u: u32, v: u32, edge: &CollapsedEdge, sc: &mut Scratch) {
        let (ui, vi) = (u as usize, v as usize);
        let shared = edge.shared();
        for &t in shared {
            self.alive[t as usize] = false;
            self.alive_count -= 1;
        }
        sc.moved.clear();
        sc.moved.extend(
            self.vert_tris[vi]
                .iter()
                .copied()
                .filter(|t| !shared.contains(t)),
        );
        for &t in &sc.moved {
            for k in self.corners[t as usize].iter_mut() {
                if *k == v {
                    *k = u;
                }
            }
        }
        for &a in edge.opposite() {
            self.vert_tris[a as usize].retain(|t| !shared.contains(t));
        }
        self.vert_tris[ui].retain(|t| !shared.contains(t));
        self.vert_tris[ui].extend_from_slice(&sc.moved);
        self.vert_tris[vi].clear();
        self.vert_alive[vi] = false;
        for (p, &np) in sc.positions.iter().enumerate() {
            self.vpos[ui * self.poses + p] = np;
            let qv = self.quadrics[vi * self.poses + p];
            self.quadrics[ui * self.poses + p].add(&qv);
        }
        self.collapses += 1;
        self.changed[ui] = self.collapses;
    }
}

/// An edge that may collapse: its one or two triangles and their corners opposite it.
struct CollapsedEdge {
    shared: [u32; 2],
    opposite: [u32; 2],
    len: usize,
}

impl CollapsedEdge {
    fn shared(&self) -> &[u32] {
        &self.shared[..self.len]
    }
    fn opposite(&self) -> &[u32] {
        &self.opposite[..self.len]
    }
}

/// Buffers a collapse reuses (the simplification's loop allocates nothing per pop but
/// the splits it records).
#[derive(Default)]
struct Scratch {
    /// The sorted neighbours of the edge's ends.
    nu: Vec<u32>,
    nv: Vec<u32>,
    /// The merged vertex's position in each pose.
    positions: Vec<Point>,
    /// v's triangles that move to u.
    moved: Vec<u32>,
    /// The neighbours u took from v: its new edges.
    inherited: Vec<u32>,
}

#[cfg(test)]
mod tests;
