//! The pose configuration as a skinned rig (`shapeshift rig`, `/rig`): one joint per
//! near-rigid component at its joint centre, parented by the part hierarchy. A key per
//! key pose holds each joint's local motion of §5.1 (rotation about the joint centre,
//! residual translation), so a player's LINEAR keys — slerp of rotations, lerp of
//! translations — reproduce the hierarchical pose interpolation between key poses.
//! Skin weights are 1 inside a component; in the bands between components they are
//! fitted (non-negative, summing to 1, the weight step of SSDR) to the input poses and
//! to the product's own in-betweens. As in SSDR the joints' motions in each pose are
//! then refit to the weights, and the two steps alternate; the keys are the refit
//! motions' local motions, so the rig interpolates the refit pose configuration.
//! Corrective morph targets, applied before skinning, make the rig exact at the key
//! poses and, midway between two keys, equal to the product's in-between.

use crate::geom::{rigid_fit, RigidTransform};
use crate::math::{Matrix3, Point, Vector};
use crate::mesh::export::{Correctives, RigJoint, RigKey};
use crate::mesh::PoseSet;
use crate::mms::PoseConfiguration;

use super::pose_transform::Hierarchy;
use super::{Cancel, Cancelled, InterpError, InterpMethod, Interpolator};

/// Rings of vertices on each side of a component boundary whose weights are fitted;
/// each draws its candidate joints from as many rings around it, so neighbours share
/// most candidates and samples and their weights vary smoothly across the band.
const BAND_RINGS: usize = 6;
/// Joints a vertex may follow (glTF's JOINTS_0: four).
const MAX_INFLUENCES: usize = 4;
/// In-betweens (reference → each pose) the band weights are fitted to, besides the poses.
const FIT_DELTAS: [f64; 3] = [0.25, 0.5, 0.75];
/// Poses whose in-betweens join the fit (the first ones after the reference).
pub const FIT_POSES: usize = 32;
/// Rounds of SSDR's alternation: joint motions of each pose refit to the weights, then
/// the weights to the motions.
const ROUNDS: usize = 8;
/// Gauss–Seidel sweeps over the joints per motion update.
const SWEEPS: usize = 2;
/// Steps of the weights' keys between two keys: the key poses' correctives blend
/// linearly, an in-between corrective follows 4s(1 − s) (its share of the gap between
/// the linear blend of the correctives and the product's in-between, which closes at
/// either key), sampled at these steps for LINEAR keys.
pub const IN_BETWEEN_STEPS: usize = 4;
/// Singular values of a vertex's blended rotation below which its corrective ignores
/// that direction (1 for a rigid vertex; near 0 only for joints rotated ~180° apart).
const SINGULAR: f64 = 0.05;

/// The skin of a rig: joints and per welded vertex its influences (≤ 4, summing to 1).
pub struct Skin {
    pub joints: Vec<RigJoint>,
    pub influences: Vec<Vec<(u32, f64)>>,
    /// Welded vertices whose weights were fitted (the bands between components).
    pub band_vertices: usize,
    /// Per pose, per welded vertex, the bind-space displacement with which the skin
    /// reproduces the pose exactly: the pose's corrective morph target.
    pub correctives: Vec<Vec<Vector>>,
    /// The hierarchy of the joints' motions per pose, refit to the weights.
    motions: Hierarchy,
}

impl Skin {
    /// The skin of `interp`'s pose configuration on `set`; stops (`Cancelled`) within
    /// one fitting step of `cancel` being raised.
    pub fn fit(
        interp: &Interpolator,
        set: &PoseSet,
        config: &PoseConfiguration,
        cancel: &Cancel,
    ) -> Result<Skin, InterpError> {
        let joints = (0..config.components)
            .map(|c| RigJoint {
                name: format!("component {c}"),
                parent: config.parents[c].map(|p| p as usize),
                rest_center: config.joint_centre(c),
            })
            .collect();
        let mut samples = fit_samples(interp, set, cancel)?;
        let (mut influences, band_vertices) = weights(set, &config.labels, &samples, cancel)?;
        // SSDR alternates: each pose's joint motions refit to the weights (the poses are
        // the first samples), then the weights to the motions.
        for round in 0..ROUNDS {
            for (p, sample) in samples.iter_mut().take(set.pose_count()).enumerate() {
                cancel.check()?;
                refit_motions(
                    set.pose(set.reference()),
                    set.pose(p),
                    &influences,
                    &mut sample.motions,
                );
            }
            if round + 1 < ROUNDS {
                influences = weights(set, &config.labels, &samples, cancel)?.0;
            }
        }
        let global: Vec<Vec<RigidTransform>> = samples
            .iter()
            .take(set.pose_count())
            .map(|s| s.motions.clone())
            .collect();
        let rest = set.pose(set.reference());
        let correctives = global
            .iter()
            .enumerate()
            .map(|(p, m)| corrective(rest, set.pose(p), &influences, m))
            .collect();
        Ok(Skin {
            joints,
            influences,
            band_vertices,
            correctives,
            motions: Hierarchy::new(config, &global),
        })
    }

    /// The animation over `keys` (pose indices), key k at time k · `seconds` / (K − 1):
    /// each joint's local motion of §5.1 in the key pose, and the correctives — each key
    /// pose's, fully on at its keys, and between two different consecutive keys an
    /// in-between one, fully on midway, where it adds what makes the rig equal the
    /// product's in-between (mms, δ = 0.5).
    pub fn animation(
        &self,
        interp: &Interpolator,
        set: &PoseSet,
        keys: &[usize],
        seconds: f64,
    ) -> Result<RigAnimation, InterpError> {
        if keys.len() < 2 {
            return Err(InterpError::BadKeys(format!(
                "need at least 2 keys, got {}",
                keys.len()
            )));
        }
        let n = self.motions.pose_count();
        if let Some(&p) = keys.iter().find(|&&p| p >= n) {
            return Err(InterpError::NoSuchPose { pose: p, count: n });
        }
        let span = (keys.len() - 1) as f64;
        let time = |k: usize| k as f64 * seconds / span;
        let rig_keys = keys
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                let local = self.motions.local_motions_of(p);
                RigKey {
                    time: time(k),
                    local_rotations: local.iter().map(|m| m.rotation).collect(),
                    residuals: local.iter().map(|m| m.residual).collect(),
                }
            })
            .collect();
        Ok(RigAnimation {
            keys: rig_keys,
            correctives: self.correctives_of(interp, set, keys, &time)?,
        })
    }

    /// The correctives of [`Skin::animation`]: targets, and weights at every key and
    /// midway between keys.
    fn correctives_of(
        &self,
        interp: &Interpolator,
        set: &PoseSet,
        keys: &[usize],
        time: &dyn Fn(usize) -> f64,
    ) -> Result<Correctives, InterpError> {
        let rest = set.pose(set.reference());
        let shape =
            |d: &[Vector]| -> Vec<Point> { rest.iter().zip(d).map(|(x, d)| x + d).collect() };
        let mut names = Vec::new();
        let mut shapes = Vec::new();
        let mut poses: Vec<usize> = Vec::new();
        for &p in keys {
            if !poses.contains(&p) {
                poses.push(p);
                names.push(format!("pose {p}"));
                shapes.push(shape(&self.correctives[p]));
            }
        }
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        let mut scratch = interp.scratch();
        let mut mid = Vec::new();
        for w in keys.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a == b || pairs.contains(&(a, b)) {
                continue;
            }
            pairs.push((a, b));
            interp.frame(a, b, 0.5, InterpMethod::Mms, &mut scratch, &mut mid)?;
            let whole = corrective(
                rest,
                &mid,
                &self.influences,
                &self.motions.between(a, b, 0.5),
            );
            let extra: Vec<Vector> = whole
                .iter()
                .zip(&self.correctives[a])
                .zip(&self.correctives[b])
                .map(|((m, da), db)| m - (da + db) * 0.5)
                .collect();
            names.push(format!("pose {a} to {b} at 0.5"));
            shapes.push(shape(&extra));
        }
        let (times, weights) = weight_keys(keys, &poses, &pairs, time);
        Ok(Correctives {
            names,
            shapes,
            times,
            weights,
        })
    }
}

/// The correctives' LINEAR weight keys: at each key its pose's target at 1; between
/// keys a and b, [`IN_BETWEEN_STEPS`] − 1 keys with the two poses' targets blended
/// linearly and the in-between target of (a, b), if any, at 4s(1 − s). Targets are the
/// `poses`' then the `pairs`'.
fn weight_keys(
    keys: &[usize],
    poses: &[usize],
    pairs: &[(usize, usize)],
    time: &dyn Fn(usize) -> f64,
) -> (Vec<f64>, Vec<Vec<f32>>) {
    let targets = poses.len() + pairs.len();
    let on = |p: usize| {
        poses
            .iter()
            .position(|&q| q == p)
            .expect("every key pose has a target")
    };
    let mut times = Vec::new();
    let mut weights = Vec::new();
    for (k, &p) in keys.iter().enumerate() {
        if k > 0 {
            let a = keys[k - 1];
            let extra = pairs.iter().position(|&x| x == (a, p));
            for i in 1..IN_BETWEEN_STEPS {
                let s = i as f64 / IN_BETWEEN_STEPS as f64;
                let mut w = vec![0f32; targets];
                w[on(a)] += (1.0 - s) as f32;
                w[on(p)] += s as f32;
                if let Some(e) = extra {
                    w[poses.len() + e] = (4.0 * s * (1.0 - s)) as f32;
                }
                times.push((1.0 - s) * time(k - 1) + s * time(k));
                weights.push(w);
            }
        }
        let mut w = vec![0f32; targets];
        w[on(p)] = 1.0;
        times.push(time(k));
        weights.push(w);
    }
    (times, weights)
}

/// A rig's animation: joint keys and the correctives (over the welded vertices).
pub struct RigAnimation {
    pub keys: Vec<RigKey>,
    pub correctives: Correctives,
}

impl Skin {
    /// The skin with `anim`'s keys and correctives, as the glb writer takes a rig.
    pub fn welded<'a>(&'a self, anim: &'a RigAnimation) -> crate::mesh::export::WeldedRig<'a> {
        crate::mesh::export::WeldedRig {
            joints: &self.joints,
            influences: &self.influences,
            keys: &anim.keys,
            correctives: &anim.correctives,
        }
    }
}

/// Per vertex the displacement d of its rest position x with Σ_j w_j M_j (x + d) = y,
/// the pose's position: skinning is affine in d, with linear part L = Σ_j w_j R_j. L is
/// a blend of rotations, near-singular only where they almost cancel; there its
/// pseudo-inverse keeps d bounded.
fn corrective(
    rest: &[Point],
    pose: &[Point],
    influences: &[Vec<(u32, f64)>],
    motions: &[RigidTransform],
) -> Vec<Vector> {
    rest.iter()
        .zip(pose)
        .zip(influences)
        .map(|((x, y), inf)| {
            let mut linear = Matrix3::zeros();
            let mut moved = Vector::zeros();
            for &(j, w) in inf {
                let m = &motions[j as usize];
                linear += m.rotation.to_rotation_matrix().matrix() * w;
                moved += m.apply(x).coords * w;
            }
            let r = y.coords - moved;
            linear
                .svd(true, true)
                .solve(&r, SINGULAR)
                .unwrap_or_else(|_| Vector::zeros())
        })
        .collect()
}

/// One pose the weights are fitted to: every component's motion from the reference and
/// the welded positions.
struct Sample {
    motions: Vec<RigidTransform>,
    positions: Vec<Point>,
}

/// The input poses and the mms in-betweens reference → pose at [`FIT_DELTAS`].
fn fit_samples(
    interp: &Interpolator,
    set: &PoseSet,
    cancel: &Cancel,
) -> Result<Vec<Sample>, InterpError> {
    let r = set.reference();
    let mut samples: Vec<Sample> = (0..set.pose_count())
        .map(|p| Sample {
            motions: interp.hierarchy.between(p, p, 0.0),
            positions: set.pose(p).to_vec(),
        })
        .collect();
    let mut scratch = interp.scratch();
    for p in (0..set.pose_count()).filter(|&p| p != r).take(FIT_POSES) {
        for d in FIT_DELTAS {
            cancel.check()?;
            let mut out = Vec::new();
            interp.frame(r, p, d, InterpMethod::Mms, &mut scratch, &mut out)?;
            samples.push(Sample {
                motions: interp.hierarchy.between(r, p, d),
                positions: out,
            });
        }
    }
    Ok(samples)
}

/// Per welded vertex its influences, and how many were fitted.
fn weights(
    set: &PoseSet,
    labels: &[u32],
    samples: &[Sample],
    cancel: &Cancel,
) -> Result<(Influences, usize), Cancelled> {
    let topo = set.topology();
    let n = topo.vertex_count();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &[a, b] in topo.edges() {
        neighbours[a as usize].push(b);
        neighbours[b as usize].push(a);
    }
    // The labels around each vertex, most frequent first.
    let mut around: Vec<Vec<(u32, usize)>> = vec![Vec::new(); n];
    for (t, tri) in topo.triangles().iter().enumerate() {
        for &v in tri {
            let here = &mut around[v as usize];
            match here.iter_mut().find(|(l, _)| *l == labels[t]) {
                Some(e) => e.1 += 1,
                None => here.push((labels[t], 1)),
            }
        }
    }
    // The band: vertices on a boundary between labels, grown by BAND_RINGS rings.
    let mut ring: Vec<Option<usize>> = around.iter().map(|a| (a.len() > 1).then_some(0)).collect();
    let mut front: Vec<usize> = (0..n).filter(|&v| ring[v].is_some()).collect();
    let rings = BAND_RINGS;
    for r in 1..=rings {
        let mut next = Vec::new();
        for &v in &front {
            for &u in &neighbours[v] {
                if ring[u as usize].is_none() {
                    ring[u as usize] = Some(r);
                    next.push(u as usize);
                }
            }
        }
        front = next;
    }
    let reference = set.pose(set.reference());
    let mut influences: Vec<Vec<(u32, f64)>> = Vec::with_capacity(n);
    let mut band = 0;
    let mut stamp = vec![0usize; n];
    for v in 0..n {
        if v % CANCEL_STRIDE == 0 {
            cancel.check()?;
        }
        let Some(_) = ring[v] else {
            let l = around[v].first().map_or(0, |x| x.0);
            influences.push(vec![(l, 1.0)]);
            continue;
        };
        band += 1;
        let candidates = candidate_joints(v, rings, &around, &neighbours, &mut stamp);
        influences.push(fit_vertex(reference[v], v, &candidates, samples));
    }
    Ok((influences, band))
}

/// Each welded vertex's joints and weights.
type Influences = Vec<Vec<(u32, f64)>>;

/// Vertices fitted between checks of the cancel token (a few milliseconds' work).
const CANCEL_STRIDE: usize = 4096;

/// The components of the triangles within `rings` rings of `v`, most frequent first, ≤ 4.
fn candidate_joints(
    v: usize,
    rings: usize,
    around: &[Vec<(u32, usize)>],
    neighbours: &[Vec<u32>],
    stamp: &mut [usize],
) -> Vec<u32> {
    let mut count: Vec<(u32, usize)> = Vec::new();
    let mut front = vec![v];
    stamp[v] = v + 1;
    for r in 0..=rings {
        let mut next = Vec::new();
        for &u in &front {
            for &(l, c) in &around[u] {
                match count.iter_mut().find(|(k, _)| *k == l) {
                    Some(e) => e.1 += c,
                    None => count.push((l, c)),
                }
            }
            if r < rings {
                for &w in &neighbours[u] {
                    if stamp[w as usize] != v + 1 {
                        stamp[w as usize] = v + 1;
                        next.push(w as usize);
                    }
                }
            }
        }
        front = next;
    }
    count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    count
        .into_iter()
        .take(MAX_INFLUENCES)
        .map(|x| x.0)
        .collect()
}

/// The weights over `joints` (non-negative, summing to 1) that best map the rest
/// position `x` onto vertex `v` of every sample: least squares over each support set,
/// the best feasible one kept (exact for ≤ 4 joints).
fn fit_vertex(x: Point, v: usize, joints: &[u32], samples: &[Sample]) -> Vec<(u32, f64)> {
    let k = joints.len();
    if k <= 1 {
        return joints.iter().map(|&j| (j, 1.0)).collect();
    }
    // Normal equations G w = h of ‖A w − b‖², A's column j the sample positions of x
    // moved by joint j, b the sample positions of v.
    let mut g = [[0.0f64; MAX_INFLUENCES]; MAX_INFLUENCES];
    let mut h = [0.0f64; MAX_INFLUENCES];
    let mut moved = [Vector::zeros(); MAX_INFLUENCES];
    for s in samples {
        for (a, &j) in joints.iter().enumerate() {
            let m = &s.motions[j as usize];
            moved[a] = m.rotation * x.coords + m.translation;
        }
        let b = s.positions[v].coords;
        for a in 0..k {
            h[a] += moved[a].dot(&b);
            for c in 0..k {
                g[a][c] += moved[a].dot(&moved[c]);
            }
        }
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    for support in 1u32..(1 << k) {
        let idx: Vec<usize> = (0..k).filter(|&a| support & (1 << a) != 0).collect();
        let Some(w) = constrained_solve(&g, &h, &idx) else {
            continue;
        };
        if w.iter().any(|&x| x < -1e-12) {
            continue;
        }
        // ‖A w − b‖² up to the constant bᵀb.
        let mut cost = 0.0;
        for (p, &a) in idx.iter().enumerate() {
            cost -= 2.0 * w[p] * h[a];
            for (q, &c) in idx.iter().enumerate() {
                cost += w[p] * w[q] * g[a][c];
            }
        }
        if best.as_ref().is_none_or(|(b, _)| cost < *b) {
            let mut full = vec![0.0; k];
            for (p, &a) in idx.iter().enumerate() {
                full[a] = w[p].max(0.0);
            }
            best = Some((cost, full));
        }
    }
    let w = best.map_or_else(|| vec![1.0 / k as f64; k], |b| b.1);
    joints
        .iter()
        .zip(w)
        .filter(|(_, w)| *w > 1e-9)
        .map(|(&j, w)| (j, w))
        .collect()
}

/// min wᵀ G w − 2 hᵀ w over the joints `idx` with Σ w = 1 (KKT system), or `None`
/// when it is singular.
fn constrained_solve(
    g: &[[f64; MAX_INFLUENCES]; MAX_INFLUENCES],
    h: &[f64; MAX_INFLUENCES],
    idx: &[usize],
) -> Option<Vec<f64>> {
    let m = idx.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(m + 1, m + 1);
    let mut rhs = nalgebra::DVector::<f64>::zeros(m + 1);
    for (p, &i) in idx.iter().enumerate() {
        for (q, &j) in idx.iter().enumerate() {
            a[(p, q)] = g[i][j];
        }
        a[(p, m)] = 1.0;
        a[(m, p)] = 1.0;
        rhs[p] = h[i];
    }
    rhs[m] = 1.0;
    let x = a.lu().solve(&rhs)?;
    let w: Vec<f64> = x.iter().take(m).copied().collect();
    w.iter().all(|x| x.is_finite()).then_some(w)
}

/// One pose's joint motions refit to the weights (SSDR's transformation step): joint j's
/// motion minimizes Σ_v ‖w_vj (M_j x_v) − (y_v − Σ_{k≠j} w_vk M_k x_v)‖² over its
/// vertices, a rigid fit of x_v to the residual over w_vj with weight w_vj²; joints in
/// turn, [`SWEEPS`] times.
fn refit_motions(
    rest: &[Point],
    pose: &[Point],
    influences: &[Vec<(u32, f64)>],
    motions: &mut [RigidTransform],
) {
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); motions.len()];
    for (v, inf) in influences.iter().enumerate() {
        for &(j, _) in inf {
            members[j as usize].push(v);
        }
    }
    for _ in 0..SWEEPS {
        for j in 0..motions.len() {
            if members[j].len() < 3 {
                continue;
            }
            let pairs = members[j].iter().map(|&v| {
                let x = rest[v];
                let mut others = Vector::zeros();
                let mut w = 0.0;
                for &(k, wk) in &influences[v] {
                    if k as usize == j {
                        w = wk;
                    } else {
                        others += motions[k as usize].apply(&x).coords * wk;
                    }
                }
                let target = Point::from((pose[v].coords - others) / w.max(1e-12));
                (x, target, w * w)
            });
            motions[j] = rigid_fit(pairs.collect::<Vec<_>>().into_iter());
        }
    }
}
