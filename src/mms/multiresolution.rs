//! The MMS loop (paper §4.2): mean shift per level on flexible triangles and virtual
//! flexible triangles, clustering conditions #1–#3, then vertex splits to the next
//! level with the assignment rules of Fig. 8 and eq. (2).

use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use rayon::prelude::*;

use super::clusters::{absorb_near, connected_subsets, grow_and_merge, FREE};
use super::error::ExtractError;
use super::meanshift::{mean_shift_seeded, MeanShiftParams, MeanShiftResult};
use super::params::ExtractParams;
use super::rotation_sequence::{
    l1_within, similarity_distance, triangle_deformation_reusing, Gradients, RotationSequences,
    TriangleDeformation,
};
use super::simplify::{Level, MeshHierarchy};
use super::stats::LevelStats;
use super::stop::Stop;
use crate::geom::rigid_fit;
use crate::math::{Matrix3, Point};
use crate::mesh::Topology;

/// A patch of flexible triangles ([`patches`]) spans at most this × h (L1) from its
/// first triangle: well inside the kernel, so a window holds a patch or leaves it
/// nearly whole.
const PATCH: f32 = 0.1;

/// One level prepared for clustering: its topology (local triangle indices) and the
/// maps between local indices and original triangle ids.
pub(crate) struct LevelMesh<'a> {
    pub level: &'a Level,
    pub topo: Topology,
    /// local index → original triangle id is `level.triangles[local]`.
    pub local_of: Vec<u32>,
}

impl<'a> LevelMesh<'a> {
    pub fn new(level: &'a Level, vertex_count: usize, triangle_count: usize) -> Self {
        let mut local_of = vec![u32::MAX; triangle_count];
        for (k, &t) in level.triangles.iter().enumerate() {
            local_of[t as usize] = k as u32;
        }
        LevelMesh {
            level,
            topo: Topology::new(vertex_count, level.corners.clone()),
            local_of,
        }
    }
}

/// The distinct corners of `members`, sorted.
fn cluster_vertices(corners: &[[u32; 3]], members: &[u32]) -> Vec<u32> {
    let mut verts: Vec<u32> = members.iter().flat_map(|&t| corners[t as usize]).collect();
    verts.sort_unstable();
    verts.dedup();
    verts
}

/// The rotation of the rigid fit of `verts` from `x_ref` to `pose`.
fn fitted_rotation(verts: &[u32], x_ref: &[Point], pose: &[Point]) -> Matrix3 {
    let fit = rigid_fit(
        verts
            .iter()
            .map(|&v| (x_ref[v as usize], pose[v as usize], 1.0)),
    );
    fit.rotation.to_rotation_matrix().into_inner()
}

/// The rotation sequences of rigid clusters (members index `corners`): the rotations
/// of each one's least-squares rigid fit (eq. 1) from the reference pose to every
/// pose, the (cluster, pose) fits in parallel (one cluster, the torso, often holds
/// most of the vertices).
pub(crate) fn cluster_sequences(
    corners: &[[u32; 3]],
    positions: &[Vec<Point>],
    clusters: &[Vec<u32>],
    reference: usize,
) -> RotationSequences {
    let dim = 9 * positions.len();
    let verts: Vec<Vec<u32>> = clusters
        .par_iter()
        .map(|c| cluster_vertices(corners, c))
        .collect();
    let np = positions.len();
    let rotations: Vec<Matrix3> = (0..clusters.len() * np)
        .into_par_iter()
        .map(|i| fitted_rotation(&verts[i / np], &positions[reference], &positions[i % np]))
        .collect();
    let mut out = RotationSequences {
        dim,
        data: Vec::with_capacity(clusters.len() * dim),
    };
    out.push_rotations(rotations.into_iter());
    out
}

/// Labels by original triangle id from `clusters` (local to `level`); every other
/// triangle becomes flexible, so no label survives from an earlier level.
fn write_labels(labels: &mut [Option<u32>], level: &Level, clusters: &[Vec<u32>]) {
    labels.iter_mut().for_each(|l| *l = None);
    for (k, c) in clusters.iter().enumerate() {
        for &t in c {
            labels[level.triangles[t as usize] as usize] = Some(k as u32);
        }
    }
}

fn area_of(members: &[u32], deform: &TriangleDeformation) -> f64 {
    members.iter().map(|&t| deform.areas[t as usize]).sum()
}

/// What a level hands the next, in the next level's local indices: its clusters as
/// the splits carried them down, and which triangles are settled
/// ([`settled_flexible`]; empty at the coarsest level: none).
#[derive(Default)]
pub(crate) struct Carried {
    pub clusters: Vec<Vec<u32>>,
    pub settled: Vec<bool>,
}

/// Step 1 at one level: mean shift on the flexible triangles plus one virtual
/// flexible triangle per rigid cluster, then conditions #1–#3, over what the last
/// level `carried` (local indices); returns the new clusters (local) and fills `stats`.
pub(crate) fn cluster_level(
    mesh: &LevelMesh,
    deform: &TriangleDeformation,
    carried: &Carried,
    reference: usize,
    params: &ExtractParams,
    stats: &mut LevelStats,
    stop: &Stop,
) -> Result<Vec<Vec<u32>>, ExtractError> {
    let nt = mesh.level.triangles.len();
    let n_poses = mesh.level.positions.len();
    let h = params.bandwidth(n_poses);
    let clusters = absorbed(mesh, deform, &carried.clusters, reference, h);
    let clusters = &clusters[..];
    let input = MeanShiftInput::of(mesh, deform, clusters, reference, PATCH * h as f32);
    let seeds = input.seeds(&carried.settled);
    let ms = mean_shift_seeded(
        &input.points,
        &input.weights,
        &input.counts,
        seeds.as_deref(),
        &MeanShiftParams {
            bandwidth: params.bandwidth(n_poses),
            min_mode_count: params.min_mode_count(nt),
            core_radius: params.core_radius,
            max_iterations: params.max_iterations,
        },
        stop,
    )?;
    stats.ms_points = input.points.len();
    stats.modes = ms.all_modes;
    stats.significant_modes = ms.modes.len();
    let ms = MeanShiftResult {
        assignment: input.per_triangle(&ms.assignment),
        ..ms
    };
    let out = apply_conditions(mesh, deform, clusters, &input.flexible, &ms);
    stats.rigid_clusters = out.len();
    stats.flexible_triangles = nt - out.iter().map(Vec::len).sum::<usize>();
    Ok(out)
}

/// `clusters` grown over the adjacent flexible triangles within `h` of their rotation
/// sequence ([`absorb_near`]), before the level's mean shift.
fn absorbed(
    mesh: &LevelMesh,
    deform: &TriangleDeformation,
    clusters: &[Vec<u32>],
    reference: usize,
    h: f64,
) -> Vec<Vec<u32>> {
    let mut grown = clusters.to_vec();
    if grown.is_empty() {
        return grown;
    }
    let seqs = cluster_sequences(
        &mesh.level.corners,
        &mesh.level.positions,
        clusters,
        reference,
    );
    let mut owner = vec![FREE; mesh.level.triangles.len()];
    for (k, c) in clusters.iter().enumerate() {
        for &t in c {
            owner[t as usize] = k as u32;
        }
    }
    absorb_near(
        &mesh.topo,
        &mut grown,
        &seqs,
        |t| deform.sequences.get(t),
        h as f32,
        &mut owner,
    );
    grown
}

/// The points of a level's mean shift: its flexible triangles' rotation sequences,
/// one point per [`patches`] patch (the first triangle's sequence, the patch's area
/// and triangle count), then one virtual flexible triangle per rigid cluster (the
/// cluster's sequence, its area, its triangle count).
struct MeanShiftInput {
    flexible: Vec<u32>,
    /// Per flexible triangle (in `flexible`'s order): its patch, the point it is.
    patch_of: Vec<u32>,
    patches: usize,
    points: RotationSequences,
    weights: Vec<f64>,
    counts: Vec<f64>,
}

impl MeanShiftInput {
    fn of(
        mesh: &LevelMesh,
        deform: &TriangleDeformation,
        clusters: &[Vec<u32>],
        reference: usize,
        patch_radius: f32,
    ) -> MeanShiftInput {
        let nt = mesh.level.triangles.len();
        let mut in_cluster = vec![false; nt];
        for c in clusters {
            for &t in c {
                in_cluster[t as usize] = true;
            }
        }
        let flexible: Vec<u32> = (0..nt as u32)
            .filter(|&t| !in_cluster[t as usize])
            .collect();
        let (patch_of, firsts) = patches(&mesh.topo, deform, &flexible, patch_radius);
        let dim = 9 * mesh.level.positions.len();
        let n = firsts.len() + clusters.len();
        let mut input = MeanShiftInput {
            points: RotationSequences {
                dim,
                data: Vec::with_capacity(n * dim),
            },
            weights: vec![0.0; firsts.len()],
            counts: vec![0.0; firsts.len()],
            patches: firsts.len(),
            patch_of,
            flexible,
        };
        for &t in &firsts {
            input
                .points
                .data
                .extend_from_slice(deform.sequences.get(t as usize));
        }
        for (&t, &p) in input.flexible.iter().zip(&input.patch_of) {
            input.weights[p as usize] += deform.areas[t as usize];
            input.counts[p as usize] += 1.0;
        }
        let virtual_seqs = cluster_sequences(
            &mesh.level.corners,
            &mesh.level.positions,
            clusters,
            reference,
        );
        for (k, c) in clusters.iter().enumerate() {
            input.points.data.extend_from_slice(virtual_seqs.get(k));
            input.weights.push(area_of(c, deform));
            input.counts.push(c.len() as f64);
        }
        input
    }

    /// Which points start climbs of their own: a patch with a triangle not `settled`
    /// (new or changed at this level, or not flexible at the last), every virtual
    /// triangle; `None` when all do.
    fn seeds(&self, settled: &[bool]) -> Option<Vec<bool>> {
        if settled.is_empty() {
            return None;
        }
        let mut seeds = vec![false; self.points.len()];
        for (&t, &p) in self.flexible.iter().zip(&self.patch_of) {
            seeds[p as usize] |= !settled[t as usize];
        }
        seeds[self.patches..].fill(true);
        Some(seeds)
    }

    /// The mean-shift assignment per flexible triangle, then per virtual triangle.
    fn per_triangle(&self, assignment: &[Option<u32>]) -> Vec<Option<u32>> {
        let mut out: Vec<Option<u32>> = self
            .patch_of
            .iter()
            .map(|&p| assignment[p as usize])
            .collect();
        out.extend_from_slice(&assignment[self.patches..]);
        out
    }
}

/// Flexible triangles as patches: edge-connected runs whose rotation sequences lie
/// within L1 `radius` of their patch's first triangle (breadth first from the lowest
/// unpatched triangle). A mesh finer than its motion has many neighbours that rotate
/// nearly alike, and every window of the mean shift would hold each of them: its
/// points grow with the triangle count, its windows too, the work with their product.
/// A patch is one point of its summed area (the flat kernel's sums move by at most
/// `radius` per triangle), so the work follows how the motion varies, not how finely
/// the surface is cut. Returns each flexible triangle's patch and each patch's first
/// triangle.
fn patches(
    topo: &Topology,
    deform: &TriangleDeformation,
    flexible: &[u32],
    radius: f32,
) -> (Vec<u32>, Vec<u32>) {
    const UNSET: u32 = u32::MAX;
    const OTHER: u32 = u32::MAX - 1;
    // Per local triangle: its index in `flexible`'s patch_of, or OTHER (not flexible).
    let nt = deform.areas.len();
    let mut slot = vec![OTHER; nt];
    for (i, &t) in flexible.iter().enumerate() {
        slot[t as usize] = i as u32;
    }
    let mut patch_of = vec![UNSET; flexible.len()];
    let mut firsts = Vec::new();
    let mut queue = std::collections::VecDeque::new();
    for (i, &seed) in flexible.iter().enumerate() {
        if patch_of[i] != UNSET {
            continue;
        }
        let p = firsts.len() as u32;
        firsts.push(seed);
        patch_of[i] = p;
        let centre = deform.sequences.get(seed as usize);
        queue.push_back(seed);
        while let Some(t) = queue.pop_front() {
            for nb in topo.triangle_neighbors(t as usize) {
                let k = slot[nb as usize];
                if k != OTHER
                    && patch_of[k as usize] == UNSET
                    && l1_within(deform.sequences.get(nb as usize), centre, radius).is_some()
                {
                    patch_of[k as usize] = p;
                    queue.push_back(nb);
                }
            }
        }
    }
    (patch_of, firsts)
}

/// The level's rigid clusters from the modes (§4.2, conditions #1–#3): a mode of real
/// triangles only keeps its connected part of largest area; the clusters of a mode
/// with virtual triangles grow over its triangles and merge; a cluster whose virtual
/// triangle fell in no significant mode stays as it was.
fn apply_conditions(
    mesh: &LevelMesh,
    deform: &TriangleDeformation,
    clusters: &[Vec<u32>],
    flexible: &[u32],
    ms: &MeanShiftResult,
) -> Vec<Vec<u32>> {
    let nt = mesh.level.triangles.len();
    let mut real: Vec<Vec<u32>> = vec![Vec::new(); ms.modes.len()];
    let mut virt: Vec<Vec<usize>> = vec![Vec::new(); ms.modes.len()];
    let mut restored: Vec<usize> = Vec::new();
    for (i, a) in ms.assignment.iter().enumerate() {
        match (a, i < flexible.len()) {
            (Some(m), true) => real[*m as usize].push(flexible[i]),
            (Some(m), false) => virt[*m as usize].push(i - flexible.len()),
            (None, true) => {}
            // Condition #3: a virtual triangle left flexible keeps its cluster as it was.
            (None, false) => restored.push(i - flexible.len()),
        }
    }
    let mut out: Vec<Vec<u32>> = Vec::new();
    let mut mark = vec![0u32; nt];
    let mut owner = vec![u32::MAX; nt];
    for m in 0..ms.modes.len() {
        if virt[m].is_empty() {
            // Condition #1: keep the connected sub-cluster of largest area.
            if real[m].is_empty() {
                continue;
            }
            let subs = connected_subsets(&mesh.topo, &real[m], &mut mark, 2 * m as u32 + 1);
            if let Some(best) = subs
                .into_iter()
                .max_by(|a, b| area_of(a, deform).total_cmp(&area_of(b, deform)))
            {
                out.push(best);
            }
        } else {
            // Condition #2: the clusters of this mode grow over its connected triangles
            // and merge where they meet; unreached triangles stay flexible.
            let seeds: Vec<Vec<u32>> = virt[m].iter().map(|&c| clusters[c].clone()).collect();
            let (grown, _) = grow_and_merge(&mesh.topo, &seeds, &real[m], &mut owner);
            out.extend(grown);
        }
    }
    out.extend(restored.into_iter().map(|c| clusters[c].clone()));
    out
}

/// Step 2: undo the collapses between `coarse` and the next level, assigning every
/// restored triangle by the rules of Fig. 8 (eq. 2 between two clusters). `labels`
/// is per original triangle id; `cluster_seqs[c]` is cluster c's rotation sequence;
/// `fine_deform` the deformation of the next level (local indices `fine_local`).
pub(crate) fn split_to_next_level(
    splits: &[super::simplify::VertexSplit],
    labels: &mut [Option<u32>],
    cluster_seqs: &RotationSequences,
    fine_deform: &TriangleDeformation,
    fine_local: &[u32],
) {
    for s in splits {
        for &(t, [a, b]) in &s.restored {
            let la = a.and_then(|a| labels[a as usize]);
            let lb = b.and_then(|b| labels[b as usize]);
            labels[t as usize] = match (la, lb) {
                (Some(x), Some(y)) if x == y => Some(x),
                (Some(x), Some(y)) => {
                    let seq = fine_deform.sequences.get(fine_local[t as usize] as usize);
                    let dx = similarity_distance(seq, cluster_seqs.get(x as usize));
                    let dy = similarity_distance(seq, cluster_seqs.get(y as usize));
                    Some(if dy < dx { y } else { x })
                }
                _ => None,
            };
        }
    }
}

/// Labels of the input mesh's triangles (`None` = flexible), per-level statistics, and
/// the input's triangle deformation.
pub(crate) type Clustered = (Vec<Option<u32>>, Vec<LevelStats>, TriangleDeformation);

/// Runs the whole MMS loop over the hierarchy, given the input mesh's triangle
/// deformation (`full_deform`, in the input's triangle order) and the levels'
/// deformations made while the QEM ran (`early`, any subset); returns the label of
/// every triangle of the input mesh (`None` = flexible), per-level statistics with
/// timings, and that deformation back (for erosion).
pub(crate) fn multiresolution(
    hier: &MeshHierarchy,
    (full_deform, early): (TriangleDeformation, Vec<(Arc<Level>, TriangleDeformation)>),
    reference: usize,
    params: &ExtractParams,
    progress: &(dyn Fn(&str, f64) + Sync),
    stop: &Stop,
) -> Result<Clustered, ExtractError> {
    let n_levels = hier.levels.len();
    let full = &hier.levels[n_levels - 1];
    let nt_full = full.triangles.len();
    let vertex_count = full.positions[0].len();
    let mut labels: Vec<Option<u32>> = vec![None; nt_full];
    let mut stats = Vec::with_capacity(n_levels);
    let mut deformations = LevelDeformations::new(full, full_deform, early, reference);
    let mut mesh = LevelMesh::new(&hier.levels[0], vertex_count, nt_full);
    let mut deform = deformations.of(mesh.level);
    let mut carried = Carried::default();
    for i in 0..n_levels {
        progress("mean shift", i as f64 / n_levels as f64);
        stop.check()?;
        let t0 = Instant::now();
        let mut st = LevelStats {
            level: i + 1,
            triangles: mesh.level.triangles.len(),
            ..Default::default()
        };
        // The next level's mesh and deformation need nothing of this level's
        // clustering: they are built beside its mean shift, on whatever the mean
        // shift's batches leave of the cores.
        let (clustered, prepared) = rayon::join(
            || {
                let c = cluster_level(&mesh, &deform, &carried, reference, params, &mut st, stop);
                (c, t0.elapsed().as_secs_f64() * 1e3)
            },
            || {
                (i + 1 < n_levels).then(|| {
                    let next = LevelMesh::new(&hier.levels[i + 1], vertex_count, nt_full);
                    let next_deform = deformations.of(next.level);
                    (next, next_deform)
                })
            },
        );
        let (clusters, mean_shift_ms) = clustered;
        let mut clusters = clusters?;
        st.mean_shift_ms = mean_shift_ms;
        let t1 = Instant::now();
        let Some((next, next_deform)) = prepared else {
            clusters = largest_pieces(&mesh, &clusters, &deform);
            write_labels(&mut labels, mesh.level, &clusters);
            st.rigid_clusters = clusters.len();
            stats.push(st);
            break;
        };
        // Labels by original id, cluster sequences at this level, then the splits.
        write_labels(&mut labels, mesh.level, &clusters);
        let cluster_seqs = cluster_sequences(
            &mesh.level.corners,
            &mesh.level.positions,
            &clusters,
            reference,
        );
        split_to_next_level(
            &hier.splits[i],
            &mut labels,
            &cluster_seqs,
            &next_deform,
            &next.local_of,
        );
        carried = Carried {
            clusters: regrouped(&next, &labels, clusters.len()),
            settled: settled_flexible(&mesh, &clusters, &next),
        };
        st.split_ms = t1.elapsed().as_secs_f64() * 1e3;
        stats.push(st);
        mesh = next;
        deform = next_deform;
    }
    Ok((labels, stats, deform))
}

/// The triangle deformation of each level, computed once per level: the input level's
/// is given, those computed while the QEM ran ([`early_deformations`]) are taken, and
/// the rest are computed here.
struct LevelDeformations<'a> {
    full: &'a Level,
    full_deform: Option<TriangleDeformation>,
    early: Vec<(Arc<Level>, TriangleDeformation)>,
    /// Each input triangle's index in the input level (by original id).
    full_local: Vec<u32>,
    reference: usize,
}

impl<'a> LevelDeformations<'a> {
    fn new(
        full: &'a Level,
        full_deform: TriangleDeformation,
        early: Vec<(Arc<Level>, TriangleDeformation)>,
        reference: usize,
    ) -> Self {
        LevelDeformations {
            full,
            full_deform: Some(full_deform),
            early,
            full_local: local_ids(full),
            reference,
        }
    }

    /// `level`'s deformation (the input level's is handed over, once).
    fn of(&mut self, level: &Level) -> TriangleDeformation {
        if std::ptr::eq(level, self.full) {
            if let Some(d) = self.full_deform.take() {
                return d;
            }
        }
        if let Some(k) = self
            .early
            .iter()
            .position(|(l, _)| std::ptr::eq(&**l, level))
        {
            return self.early.swap_remove(k).1;
        }
        let known = self.full_deform.as_ref();
        level_deformation(self.full, &self.full_local, known, level, self.reference)
    }
}

/// Each input triangle's index in the input level `full` (by original id).
fn local_ids(full: &Level) -> Vec<u32> {
    let mut full_local = vec![u32::MAX; full.triangles.len()];
    for (k, &t) in full.triangles.iter().enumerate() {
        full_local[t as usize] = k as u32;
    }
    full_local
}

/// `level`'s triangle deformation: a triangle whose corners kept their input positions
/// in every pose has the input's (`known`, by `full_local`).
fn level_deformation(
    full: &Level,
    full_local: &[u32],
    known: Option<&TriangleDeformation>,
    level: &Level,
    reference: usize,
) -> TriangleDeformation {
    triangle_deformation_reusing(
        &level.corners,
        &level.positions,
        reference,
        known,
        |t| {
            let k = full_local[level.triangles[t] as usize];
            let c = level.corners[t];
            let unchanged = c == full.corners[k as usize]
                && level
                    .positions
                    .iter()
                    .zip(&full.positions)
                    .all(|(lp, fp)| c.iter().all(|&v| lp[v as usize] == fp[v as usize]));
            unchanged.then_some(k as usize)
        },
        // A coarse level's gradients are never read (erosion runs on the input's).
        Gradients::Drop,
    )
}

/// The levels' deformations made while the QEM runs: each level is handed over as it
/// is made (the input's first) and its rotation sequences computed beside the
/// collapses, on a core the QEM leaves idle, so the clustering finds them made.
#[derive(Default)]
pub(crate) struct EarlyDeformations {
    /// The input level and its triangles' local ids (by original id).
    full: OnceLock<(Arc<Level>, Vec<u32>)>,
    made: Mutex<Vec<(Arc<Level>, TriangleDeformation)>>,
}

impl EarlyDeformations {
    /// Takes `level` as handed over; true when its deformation is still to be made
    /// (the first level handed over is the input's, which has its own).
    pub fn hand(&self, level: &Arc<Level>) -> bool {
        if self.full.get().is_some() {
            return true;
        }
        let _ = self.full.set((Arc::clone(level), local_ids(level)));
        false
    }

    /// Makes `level`'s deformation, reusing the input's (`known`) where it has one.
    pub fn make(&self, level: Arc<Level>, known: Option<&TriangleDeformation>, reference: usize) {
        let Some((full, full_local)) = self.full.get() else {
            return;
        };
        let d = level_deformation(full, full_local, known, &level, reference);
        self.made
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((level, d));
    }

    pub fn into_made(self) -> Vec<(Arc<Level>, TriangleDeformation)> {
        self.made.into_inner().unwrap_or_else(|e| e.into_inner())
    }
}

/// Per triangle of `next`: whether it was flexible at `mesh`'s level (outside every
/// one of `clusters`) with the same corners at the same positions in every pose. Such
/// a triangle has the same rotation sequence as before, and its climb there ended
/// outside every significant mode; at the next level it still weighs in every window
/// and joins a mode that claims it, but starts no climb of its own. A fine level's
/// splits undo the first, cheapest collapses — flat and rigid regions — so a joint
/// band, flexible at every level, is mostly unchanged between fine levels, and its
/// points, whose windows grow denser as the mesh refines, would otherwise all climb
/// again at every level.
fn settled_flexible(mesh: &LevelMesh, clusters: &[Vec<u32>], next: &LevelMesh) -> Vec<bool> {
    let level = mesh.level;
    let mut flexible = vec![true; level.triangles.len()];
    for c in clusters {
        for &t in c {
            flexible[t as usize] = false;
        }
    }
    next.level
        .triangles
        .iter()
        .zip(&next.level.corners)
        .map(|(&orig, corners)| {
            let k = mesh.local_of[orig as usize];
            k != u32::MAX
                && flexible[k as usize]
                && level.corners[k as usize] == *corners
                && level
                    .positions
                    .iter()
                    .zip(&next.level.positions)
                    .all(|(a, b)| corners.iter().all(|&v| a[v as usize] == b[v as usize]))
        })
        .collect()
}

/// Each cluster kept edge-connected at the end: its largest piece (by area) stays.
fn largest_pieces(
    mesh: &LevelMesh,
    clusters: &[Vec<u32>],
    deform: &TriangleDeformation,
) -> Vec<Vec<u32>> {
    let mut mark = vec![0u32; mesh.level.triangles.len()];
    clusters
        .iter()
        .enumerate()
        .filter_map(|(k, c)| {
            connected_subsets(&mesh.topo, c, &mut mark, 2 * k as u32 + 1)
                .into_iter()
                .max_by(|a, b| area_of(a, deform).total_cmp(&area_of(b, deform)))
        })
        .collect()
}

/// The next level's clusters in its local indices, from the labels the splits carried
/// down (clusters left empty dropped).
fn regrouped(next: &LevelMesh, labels: &[Option<u32>], clusters: usize) -> Vec<Vec<u32>> {
    let mut regrouped: Vec<Vec<u32>> = vec![Vec::new(); clusters];
    for (local, &t) in next.level.triangles.iter().enumerate() {
        if let Some(c) = labels[t as usize] {
            regrouped[c as usize].push(local as u32);
        }
    }
    regrouped.into_iter().filter(|c| !c.is_empty()).collect()
}
