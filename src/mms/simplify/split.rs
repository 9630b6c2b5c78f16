//! A large mesh's finer levels simplified as two halves at once, one per core.
//!
//! The vertices are cut at the median of the reference pose's longest extent. A
//! triangle with corners on both sides is a seam triangle, and its corners are frozen:
//! each half collapses only edges between its own unfrozen vertices, so a collapse
//! reads and writes only its own half's triangles, vertices and quadrics, and the two
//! halves run side by side without sharing anything. Each level's removals are shared
//! between the halves in proportion to their triangles. Near the coarsest level the
//! halves hand over to one queue over the whole mesh, seam included, which collapses
//! the rest as the sequential simplification does. The cut depends on the mesh alone,
//! never on the thread count, so the hierarchy is the same on every machine.

use rayon::prelude::*;

use super::{handed, pose_quadrics, Candidate, Level, MeshHierarchy, Observer, State, VertexSplit};
use crate::math::Point;
use crate::mesh::Topology;
use crate::mms::error::ExtractError;
use crate::mms::queue::MinQueue;
use crate::mms::stop::Stop;

/// Meshes of at least this many triangles are simplified in halves.
pub(super) const SPLIT_FROM: usize = 100_000;

/// The halves hand over to the whole mesh at this many times the coarsest level's
/// triangles (or the seam's, if more), so the seam is simplified with the rest.
const HANDOVER: usize = 4;

/// One side of the cut: its triangles and vertices with local ids.
struct Half {
    state: State,
    /// Global id of each local vertex, and of each local triangle.
    verts: Vec<u32>,
    tris: Vec<u32>,
    heap: MinQueue<Candidate>,
    popped: u32,
}

impl Half {
    /// A part of the mesh with its global ids, queued over `edges` (local ids; those
    /// touching a frozen vertex are left out).
    fn new(state: State, verts: Vec<u32>, tris: Vec<u32>, edges: &[[u32; 2]]) -> Half {
        Half {
            heap: state.queue(edges),
            state,
            verts,
            tris,
            popped: 0,
        }
    }

    /// Collapses until `target` of its triangles are left; the splits in collapse
    /// order, in global ids.
    fn collapse_to(
        &mut self,
        target: usize,
        stop: &Stop,
    ) -> Result<Vec<VertexSplit>, ExtractError> {
        let local = self
            .state
            .collapse_to(target, &mut self.heap, &mut self.popped, stop)?;
        let (verts, tris) = (&self.verts, &self.tris);
        Ok(local
            .into_iter()
            .map(|s| VertexSplit {
                kept: verts[s.kept as usize],
                removed: verts[s.removed as usize],
                restored: s
                    .restored
                    .into_iter()
                    .map(|(t, across)| {
                        (
                            tris[t as usize],
                            across.map(|a| a.map(|a| tris[a as usize])),
                        )
                    })
                    .collect(),
            })
            .collect())
    }

    /// The level this part has reached, in global ids: its positions written over
    /// `positions` (every vertex's, pose-major).
    fn level(&self, mut positions: Vec<Vec<Point>>) -> Level {
        let st = &self.state;
        let np = st.poses;
        for (lv, &v) in self.verts.iter().enumerate() {
            for (p, pos) in positions.iter_mut().enumerate() {
                pos[v as usize] = st.vpos[lv * np + p];
            }
        }
        let alive: Vec<usize> = (0..st.corners.len()).filter(|&t| st.alive[t]).collect();
        Level {
            triangles: alive.iter().map(|&t| self.tris[t]).collect(),
            corners: alive
                .iter()
                .map(|&t| st.corners[t].map(|v| self.verts[v as usize]))
                .collect(),
            positions,
        }
    }
}

/// The hierarchy of `simplify`, the finer levels in two halves at once (`targets`:
/// at least three, coarsest first, the last the input's triangle count).
pub(super) fn simplify_split(
    topo: &Topology,
    poses: &[Vec<Point>],
    targets: &[usize],
    stop: &Stop,
    observe: Observer,
) -> Result<MeshHierarchy, ExtractError> {
    let n = topo.triangles().len();
    let side = cut(&poses[0]);
    let (mut halves, seam) = halves(topo, poses, &side);
    let sizes = [halves[0].tris.len(), halves[1].tris.len()];
    let shared = (sizes[0] + sizes[1]).max(1);

    let mut levels_rev = vec![handed(input_level(topo, poses), observe)];
    let mut splits_rev = Vec::new();
    let handover = (HANDOVER * targets[0]).max(HANDOVER * seam.len());
    // The levels the halves reach, then (not a level) where they hand over.
    let mut stops: Vec<(usize, bool)> = targets[1..targets.len() - 1]
        .iter()
        .rev()
        .map(|&t| (t, true))
        .collect();
    if handover < targets[1] {
        stops.push((handover, false));
    }
    let mut carried = Vec::new();
    for (total, is_level) in stops {
        let removal = n.saturating_sub(total);
        let [a, b] = halves.each_mut();
        let share = |h: usize| sizes[h] - removal * sizes[h] / shared;
        let (sa, sb) = rayon::join(
            || a.collapse_to(share(0), stop),
            || b.collapse_to(share(1), stop),
        );
        let mut splits = sa?;
        splits.extend(sb?);
        if is_level {
            splits.reverse();
            splits_rev.push(splits);
            levels_rev.push(handed(level(&halves, topo, poses.len()), observe));
        } else {
            carried = splits;
        }
    }

    let (mut whole, positions) = whole(halves, topo, poses.len());
    let mut splits = carried;
    splits.extend(whole.collapse_to(targets[0], stop)?);
    splits.reverse();
    splits_rev.push(splits);
    levels_rev.push(handed(whole.level(positions), observe));
    Ok(MeshHierarchy::from_reversed(
        levels_rev,
        splits_rev,
        targets.len(),
    ))
}

/// Per vertex, whether it lies past the median of the pose's longest extent (ties by id).
fn cut(pose: &[Point]) -> Vec<bool> {
    let mut lo = Point::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for p in pose {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let ext = hi - lo;
    let axis = (0..3)
        .max_by(|&i, &j| ext[i].total_cmp(&ext[j]))
        .unwrap_or(0);
    let mut keys: Vec<(f64, u32)> = pose
        .iter()
        .enumerate()
        .map(|(i, p)| (p[axis], i as u32))
        .collect();
    let mut side = vec![false; pose.len()];
    if keys.is_empty() {
        return side;
    }
    let mid = keys.len() / 2;
    let by_key = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    let (_, &mut median, _) = keys.select_nth_unstable_by(mid, by_key);
    for (i, p) in pose.iter().enumerate() {
        side[i] = by_key(&(p[axis], i as u32), &median).is_ge();
    }
    side
}

/// The two halves of the cut `side`, and the seam triangles (global ids).
fn halves(topo: &Topology, poses: &[Vec<Point>], side: &[bool]) -> ([Half; 2], Vec<u32>) {
    let nv = topo.vertex_count();
    let np = poses.len();
    let tris = topo.triangles();
    let pose_major = pose_quadrics(topo, poses);
    // Each vertex is on one side; `local[v]` is its id there.
    let mut local = vec![0u32; nv];
    let mut verts: [Vec<u32>; 2] = [Vec::new(), Vec::new()];
    for v in 0..nv {
        let s = side[v] as usize;
        local[v] = verts[s].len() as u32;
        verts[s].push(v as u32);
    }
    let mut own: [Vec<u32>; 2] = [Vec::new(), Vec::new()];
    let mut seam = Vec::new();
    let mut frozen = [vec![false; verts[0].len()], vec![false; verts[1].len()]];
    for (t, c) in tris.iter().enumerate() {
        let s = c.map(|v| side[v as usize] as usize);
        if s[0] == s[1] && s[1] == s[2] {
            own[s[0]].push(t as u32);
        } else {
            seam.push(t as u32);
            for (&v, &sv) in c.iter().zip(&s) {
                frozen[sv][local[v as usize] as usize] = true;
            }
        }
    }
    let [f0, f1] = frozen;
    let [v0, v1] = verts;
    let [o0, o1] = own;
    let build = |h: usize, verts: Vec<u32>, tris_h: Vec<u32>, frozen: Vec<bool>| {
        let corners: Vec<[u32; 3]> = tris_h
            .iter()
            .map(|&t| tris[t as usize].map(|v| local[v as usize]))
            .collect();
        let m = verts.len();
        let state = State::from_parts(
            np,
            corners,
            vec![true; tris_h.len()],
            (0..m * np)
                .map(|i| poses[i % np][verts[i / np] as usize])
                .collect(),
            (0..m * np)
                .map(|i| pose_major[(i % np) * nv + verts[i / np] as usize])
                .collect(),
            vec![true; m],
            frozen,
        );
        let edges = side_edges(topo, side, &local, h == 1);
        Half::new(state, verts, tris_h, &edges)
    };
    let (h0, h1) = rayon::join(|| build(0, v0, o0, f0), || build(1, v1, o1, f1));
    ([h0, h1], seam)
}

/// The edges with both ends on side `on` of the cut, in local ids, sorted: the half's
/// own triangles' edges, and edges of seam triangles only, whose ends are all frozen
/// and which its queue leaves out (as it does every edge with a frozen end). So the
/// queue is that of [`alive_edges`] on the half, without sorting every triangle's
/// three edges.
fn side_edges(topo: &Topology, side: &[bool], local: &[u32], on: bool) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = topo
        .edges()
        .par_iter()
        .filter(|&&[a, b]| side[a as usize] == on && side[b as usize] == on)
        .map(|&[a, b]| {
            let (a, b) = (local[a as usize], local[b as usize]);
            [a.min(b), a.max(b)]
        })
        .collect();
    edges.par_sort_unstable();
    edges
}

/// The distinct edges of a state's alive triangles, each once (`[u, v]`, u < v).
fn alive_edges(st: &State) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = st
        .corners
        .par_iter()
        .zip(&st.alive)
        .filter(|(_, &a)| a)
        .flat_map_iter(|(c, _)| {
            (0..3).map(move |k| {
                let (a, b) = (c[k], c[(k + 1) % 3]);
                [a.min(b), a.max(b)]
            })
        })
        .collect();
    edges.par_sort_unstable();
    edges.dedup();
    edges
}

/// The input mesh as the finest level.
fn input_level(topo: &Topology, poses: &[Vec<Point>]) -> Level {
    Level {
        triangles: (0..topo.triangles().len() as u32).collect(),
        corners: topo.triangles().to_vec(),
        positions: poses.to_vec(),
    }
}

/// Every triangle's current corners, whether it is alive, and every vertex's
/// positions (pose-major), from the halves and the untouched seam.
struct Gathered {
    corners: Vec<[u32; 3]>,
    alive: Vec<bool>,
    positions: Vec<Vec<Point>>,
}

fn gather(halves: &[Half; 2], topo: &Topology, np: usize) -> Gathered {
    let nv = topo.vertex_count();
    let mut corners = topo.triangles().to_vec();
    let mut alive = vec![true; corners.len()];
    for h in halves {
        for (lt, &t) in h.tris.iter().enumerate() {
            corners[t as usize] = h.state.corners[lt].map(|v| h.verts[v as usize]);
            alive[t as usize] = h.state.alive[lt];
        }
    }
    // Pose by pose in parallel: the halves' positions are vertex-major.
    let positions = (0..np)
        .into_par_iter()
        .map(|p| {
            let mut pos = vec![Point::origin(); nv];
            for h in halves {
                for (lv, &v) in h.verts.iter().enumerate() {
                    pos[v as usize] = h.state.vpos[lv * np + p];
                }
            }
            pos
        })
        .collect();
    Gathered {
        corners,
        alive,
        positions,
    }
}

/// The level the halves have reached, seam included.
fn level(halves: &[Half; 2], topo: &Topology, np: usize) -> Level {
    let g = gather(halves, topo, np);
    let triangles: Vec<u32> = (0..g.corners.len() as u32)
        .filter(|&t| g.alive[t as usize])
        .collect();
    Level {
        corners: triangles.iter().map(|&t| g.corners[t as usize]).collect(),
        triangles,
        positions: g.positions,
    }
}

/// The whole mesh where the halves left it, nothing frozen, for the coarse levels:
/// its alive vertices and triangles with local ids (in the order of their global
/// ones, so the queue's ties break as over global ids), and every vertex's positions.
fn whole(halves: [Half; 2], topo: &Topology, np: usize) -> (Half, Vec<Vec<Point>>) {
    let nv = topo.vertex_count();
    let g = gather(&halves, topo, np);
    // Where each global vertex lives: its half and its id there.
    let mut home = vec![(0u8, 0u32, false); nv];
    for (hi, h) in halves.iter().enumerate() {
        for (lv, &v) in h.verts.iter().enumerate() {
            home[v as usize] = (hi as u8, lv as u32, h.state.vert_alive[lv]);
        }
    }
    let verts: Vec<u32> = (0..nv as u32).filter(|&v| home[v as usize].2).collect();
    let mut local = vec![u32::MAX; nv];
    for (lv, &v) in verts.iter().enumerate() {
        local[v as usize] = lv as u32;
    }
    let tris: Vec<u32> = (0..g.corners.len() as u32)
        .filter(|&t| g.alive[t as usize])
        .collect();
    let corners = tris
        .iter()
        .map(|&t| g.corners[t as usize].map(|v| local[v as usize]))
        .collect();
    let mut quadrics = Vec::with_capacity(verts.len() * np);
    let mut vpos = Vec::with_capacity(verts.len() * np);
    for &v in &verts {
        let (hi, lv, _) = home[v as usize];
        let (st, at) = (
            &halves[hi as usize].state,
            lv as usize * np..(lv as usize + 1) * np,
        );
        quadrics.extend_from_slice(&st.quadrics[at.clone()]);
        vpos.extend_from_slice(&st.vpos[at]);
    }
    // Freeing the halves' ~100 K small lists takes a while; the other core is idle.
    rayon::spawn(move || drop(halves));
    let m = verts.len();
    let state = State::from_parts(
        np,
        corners,
        vec![true; tris.len()],
        vpos,
        quadrics,
        vec![true; m],
        Vec::new(),
    );
    let edges = alive_edges(&state);
    (Half::new(state, verts, tris, &edges), g.positions)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A half's queue over the edges of its side is the queue over its own triangles'
    /// edges: the same edges in the same order once frozen ends are left out.
    #[test]
    fn a_half_queues_the_edges_of_its_own_triangles() {
        let (_, poses, topo) = super::super::tests::star();
        let side = cut(&poses[0]);
        let (halves, seam) = halves(&topo, &poses, &side);
        assert!(!seam.is_empty());
        let mut local = vec![0u32; topo.vertex_count()];
        for h in &halves {
            for (lv, &v) in h.verts.iter().enumerate() {
                local[v as usize] = lv as u32;
            }
        }
        for (i, h) in halves.iter().enumerate() {
            let free = |e: &&[u32; 2]| !h.state.is_frozen(e[0]) && !h.state.is_frozen(e[1]);
            let own: Vec<_> = alive_edges(&h.state).iter().filter(free).copied().collect();
            let sided = side_edges(&topo, &side, &local, i == 1);
            let queued: Vec<_> = sided.iter().filter(free).copied().collect();
            assert!(own.len() > 100 && sided.len() > own.len(), "half {i}");
            assert_eq!(queued, own, "half {i}");
        }
    }
}
