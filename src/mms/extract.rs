//! [`extract`]: poses in, pose configuration out (paper §4 end to end).

use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};
use std::time::Instant;

use rayon::prelude::*;

use super::baseline::plain_mean_shift;
use super::config::{PoseConfiguration, TransformRecord};
use super::erode::{erode, erode_by};
use super::error::ExtractError;
use super::hierarchy::build_hierarchy;
use super::multiresolution::cluster_sequences;
use super::multiresolution::{multiresolution, EarlyDeformations};
use super::params::{ErosionPriority, ExtractParams, Method};
use super::rotation_sequence::{
    similarity_distance, triangle_deformation_with, Gradients, RotationSequences,
    TriangleDeformation,
};
use super::simplify::{level_targets, simplify_observed, splits, Level, MeshHierarchy};
use super::stats::LevelStats;
use super::stop::Stop;
use crate::geom::rigid_fit;
use crate::mesh::PoseSet;

/// Most levels of the mesh hierarchy extraction accepts (each halves the triangles, so
/// past ~20 there is nothing left to simplify; the service caps it lower, at
/// `service::limits::MAX_LEVELS`, for time).
pub const MAX_LEVELS: usize = 64;

/// Refuses parameters extraction cannot run with (also used by the service to answer
/// an upload at once).
pub fn check(params: &ExtractParams) -> Result<(), ExtractError> {
    let bad = |name, value, why: &str| {
        Err(ExtractError::Params {
            name,
            value,
            why: why.to_string(),
        })
    };
    if !(params.epsilon.is_finite() && params.epsilon > 0.0) {
        return bad("epsilon", params.epsilon, "must be a positive number");
    }
    if params.levels == 0 || params.levels > MAX_LEVELS {
        return bad(
            "levels",
            params.levels as f64,
            &format!("must be between 1 and {MAX_LEVELS}"),
        );
    }
    if params.coarsest < 4 {
        return bad(
            "coarsest",
            params.coarsest as f64,
            "must be at least 4 triangles",
        );
    }
    if !(params.min_part_fraction.is_finite() && (0.0..1.0).contains(&params.min_part_fraction)) {
        return bad(
            "min_part_fraction",
            params.min_part_fraction,
            "must be in [0, 1)",
        );
    }
    if !(params.min_part_triangles.is_finite() && params.min_part_triangles >= 1.0) {
        return bad(
            "min_part_triangles",
            params.min_part_triangles,
            "must be at least 1",
        );
    }
    if !(params.core_radius.is_finite() && params.core_radius > 0.0) {
        return bad(
            "core_radius",
            params.core_radius,
            "must be a positive number",
        );
    }
    if params.max_iterations == 0 || params.ms_rounds == 0 {
        return bad("max_iterations/ms_rounds", 0.0, "must be at least 1");
    }
    Ok(())
}

/// Extracts the pose configuration of `set` relative to its reference pose.
/// `progress(stage, fraction)` is called as work proceeds (fraction in [0, 1]).
pub fn extract(
    set: &PoseSet,
    params: &ExtractParams,
    progress: &(dyn Fn(&str, f64) + Sync),
) -> Result<PoseConfiguration, ExtractError> {
    extract_until(set, params, progress, &Stop::never())
}

/// [`extract`], giving up with an error when `stop` says so. The stages: rigid
/// clusters (MMS over the QEM hierarchy, or plain mean shift), erosion of the flexible
/// triangles into components, the hierarchy, and each component's rigid motion per pose.
pub fn extract_until(
    set: &PoseSet,
    params: &ExtractParams,
    progress: &(dyn Fn(&str, f64) + Sync),
    stop: &Stop,
) -> Result<PoseConfiguration, ExtractError> {
    check(params)?;
    if set.pose_count() < 2 {
        return Err(ExtractError::TooFewPoses(set.pose_count()));
    }
    let start = Instant::now();
    let mut timings = BTreeMap::new();
    let topo = set.topology();
    let reference = set.reference();

    let (labels, levels, deform) = rigid_clusters(set, params, progress, stop, &mut timings)?;
    let rigid_clusters = {
        let mut l: Vec<u32> = labels.iter().flatten().copied().collect();
        l.sort_unstable();
        l.dedup();
        l.len()
    };

    stop.check()?;
    let t = Instant::now();
    progress("erosion", 0.85);
    let erosion = match params.erosion {
        ErosionPriority::EdgeRigidity => erode(topo, &labels, &deform.gradients, set.pose_count()),
        ErosionPriority::ClusterSimilarity => {
            let seqs = cluster_sequences_of(set, &labels, rigid_clusters);
            erode_by(topo, &labels, |_, l, f| {
                similarity_distance(deform.sequences.get(f), seqs.get(l as usize)) as f64
            })
        }
    };
    let (labels, components) = canonical_numbering(&erosion.labels);
    lap(&mut timings, "erosion", t);

    let t = Instant::now();
    progress("hierarchy", 0.9);
    let hierarchy = build_hierarchy(topo, set.pose(reference), &labels, components);
    lap(&mut timings, "hierarchy", t);

    let t = Instant::now();
    progress("rigid fits", 0.95);
    let transforms = component_motions(set, &labels, components);
    lap(&mut timings, "rigid_fits", t);
    timings.insert("total".to_string(), start.elapsed().as_secs_f64() * 1e3);
    progress("done", 1.0);

    Ok(PoseConfiguration {
        method: params.method,
        triangles: topo.triangles().len(),
        vertices: topo.vertex_count(),
        poses: set.pose_count(),
        reference,
        components,
        labels,
        parents: hierarchy.parents,
        roots: hierarchy.roots,
        joint_centres: hierarchy
            .joint_centres
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect(),
        transforms,
        rigid_clusters,
        flexible_clusters: erosion.flexible_clusters,
        levels,
        params: *params,
        timings_ms: timings,
    })
}

fn lap(timings: &mut BTreeMap<String, f64>, name: &str, t: Instant) {
    timings.insert(name.to_string(), t.elapsed().as_secs_f64() * 1e3);
}

/// The rigid clusters (a label per triangle, `None` = flexible), the per-level
/// statistics and the input's triangle deformation.
type Clusters = (Vec<Option<u32>>, Vec<LevelStats>, TriangleDeformation);

/// [`Clusters`] by MMS or plain mean shift.
fn rigid_clusters(
    set: &PoseSet,
    params: &ExtractParams,
    progress: &(dyn Fn(&str, f64) + Sync),
    stop: &Stop,
    timings: &mut BTreeMap<String, f64>,
) -> Result<Clusters, ExtractError> {
    let topo = set.topology();
    let reference = set.reference();
    let start = Instant::now();
    let grads = match params.erosion {
        ErosionPriority::EdgeRigidity => Gradients::Keep,
        ErosionPriority::ClusterSimilarity => Gradients::Drop,
    };
    match params.method {
        Method::Mms => {
            progress("simplify", 0.0);
            let targets = level_targets(topo.triangles().len(), params.levels, params.coarsest);
            let made = simplify_beside_sequences(set, &targets, grads, stop);
            let hier = made.hier?;
            let stages = ["simplify", "rotation_sequences", "level_sequences"];
            for (stage, end) in stages.into_iter().zip(made.ends) {
                if let Some(end) = end {
                    timings.insert(stage.into(), ms_between(start, end));
                }
            }
            let t = Instant::now();
            let deform = (made.deform, made.early);
            let out = multiresolution(&hier, deform, reference, params, progress, stop)?;
            lap(timings, "clustering", t);
            Ok(out)
        }
        Method::Ms => {
            progress("rotation sequences", 0.0);
            let deform = triangle_deformation_with(topo.triangles(), set.poses(), reference, grads);
            lap(timings, "rotation_sequences", start);
            let t = Instant::now();
            progress("mean shift", 0.1);
            let poses = set.pose_count();
            let (labels, stats) = plain_mean_shift(topo, &deform, params, poses, stop)?;
            lap(timings, "clustering", t);
            Ok((labels, stats, deform))
        }
    }
}

/// The QEM hierarchy, the input's triangle deformation made beside it, and the levels'
/// made while it ran.
struct Simplified {
    hier: Result<MeshHierarchy, ExtractError>,
    deform: TriangleDeformation,
    early: Vec<(Arc<Level>, TriangleDeformation)>,
    /// When the QEM, the input's sequences and (on one core) the levels' were done.
    ends: [Option<Instant>; 3],
}

/// The one-core QEM's collapses are sequential: the input mesh's rotation sequences
/// are computed beside them, then each level's as the QEM hands it over (FIFO: the
/// input's first, whose sequences the levels reuse). A QEM in halves keeps both cores
/// busy, and tasks beside it would only delay its halves (1M × 3: simplify 3.8 → 5.0
/// s), so there the levels' wait for the clustering.
fn simplify_beside_sequences(
    set: &PoseSet,
    targets: &[usize],
    grads: Gradients,
    stop: &Stop,
) -> Simplified {
    let (topo, reference) = (set.topology(), set.reference());
    let observed = !splits(topo.triangles().len(), targets);
    let early = EarlyDeformations::default();
    let input = OnceLock::new();
    let (hier, t_simplify) = rayon::scope_fifo(|s| {
        s.spawn_fifo(|_| {
            let d = triangle_deformation_with(topo.triangles(), set.poses(), reference, grads);
            let _ = input.set((d, Instant::now()));
        });
        let handed = |level: &Arc<Level>| {
            if early.hand(level) {
                let level = Arc::clone(level);
                let (early, input) = (&early, &input);
                s.spawn_fifo(move |_| early.make(level, input.get().map(|(d, _)| d), reference));
            }
        };
        let observe = observed.then_some(&handed as &(dyn Fn(&Arc<Level>) + Sync));
        let hier = simplify_observed(topo, set.poses(), targets, stop, observe);
        (hier, Instant::now())
    });
    let t_levels = observed.then(Instant::now);
    let (deform, t_sequences) = input
        .into_inner()
        .expect("the scope ran the input's sequences");
    Simplified {
        hier,
        deform,
        early: early.into_made(),
        ends: [Some(t_simplify), Some(t_sequences), t_levels],
    }
}

/// Components numbered in order of their first triangle; and how many there are.
fn canonical_numbering(labels: &[u32]) -> (Vec<u32>, usize) {
    let mut renumber: Vec<Option<u32>> = vec![None; labels.len() + 1];
    let mut components = 0u32;
    let labels = labels
        .iter()
        .map(|&l| {
            *renumber[l as usize].get_or_insert_with(|| {
                components += 1;
                components - 1
            })
        })
        .collect();
    (labels, components as usize)
}

/// transforms[pose][component]: the rigid fit of the component's vertices from the
/// reference pose to the pose.
fn component_motions(
    set: &PoseSet,
    labels: &[u32],
    components: usize,
) -> Vec<Vec<TransformRecord>> {
    let mut verts_of: Vec<Vec<u32>> = vec![Vec::new(); components];
    for (t, c) in set.topology().triangles().iter().enumerate() {
        verts_of[labels[t] as usize].extend_from_slice(c);
    }
    for v in &mut verts_of {
        v.sort_unstable();
        v.dedup();
    }
    let x_ref = set.pose(set.reference());
    set.poses()
        .par_iter()
        .map(|pose| {
            verts_of
                .iter()
                .map(|vs| {
                    TransformRecord::from(&rigid_fit(
                        vs.iter()
                            .map(|&v| (x_ref[v as usize], pose[v as usize], 1.0)),
                    ))
                })
                .collect()
        })
        .collect()
}

fn ms_between(from: Instant, to: Instant) -> f64 {
    to.duration_since(from).as_secs_f64() * 1e3
}

/// Rotation sequence (eq. 1 fit) of each rigid cluster `0..count` of the input mesh.
fn cluster_sequences_of(set: &PoseSet, labels: &[Option<u32>], count: usize) -> RotationSequences {
    let topo = set.topology();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); count];
    for (t, l) in labels.iter().enumerate() {
        if let Some(l) = l {
            members[*l as usize].push(t as u32);
        }
    }
    cluster_sequences(topo.triangles(), set.poses(), &members, set.reference())
}
