//! [`Interpolator`]: everything a session precomputes (per-pose local pose
//! transformations, per-triangle detail, the factored Poisson system) so that a frame
//! between any two poses is one gradient interpolation and one back-substitution.

use rayon::prelude::*;

use super::poisson::{pose_gradients, PoissonError, PoissonScratch, PoissonSystem};
use crate::geom::{polar, slerp, RigidTransform};
use crate::math::{Matrix3, Point, Rotation, Vector};
use crate::mesh::PoseSet;
use crate::mms::PoseConfiguration;

/// How in-betweens are made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InterpMethod {
    /// The paper: hierarchical pose transformation + local detail + Poisson (§5).
    #[default]
    Mms,
    /// Vertex lerp (the shrinking baseline of Fig. 1).
    Linear,
    /// Xu et al. 2005: per-triangle slerp/lerp of the polar factors, same Poisson solve,
    /// no components.
    Gradient,
}

impl std::str::FromStr for InterpMethod {
    type Err = String;
    /// The CLI's and the service's spelling: `mms`, `linear` or `gradient`.
    fn from_str(s: &str) -> Result<InterpMethod, String> {
        match s {
            "mms" => Ok(InterpMethod::Mms),
            "linear" => Ok(InterpMethod::Linear),
            "gradient" => Ok(InterpMethod::Gradient),
            _ => Err(format!(
                "unknown method '{s}': expected mms, linear or gradient"
            )),
        }
    }
}

/// Why an interpolator could not be built or a frame asked for is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InterpError {
    #[error(transparent)]
    Poisson(#[from] PoissonError),
    #[error("the pose configuration is for {found} triangles and {poses} poses, the pose set has {expected} triangles and {set_poses} poses")]
    ConfigMismatch {
        found: usize,
        poses: usize,
        expected: usize,
        set_poses: usize,
    },
    #[error("invalid pose configuration: {0}")]
    InvalidConfig(String),
    #[error("pose {pose} does not exist: there are {count}")]
    NoSuchPose { pose: usize, count: usize },
    #[error("δ = {0} is not a finite number")]
    BadDelta(f64),
    #[error("blend weights: {0}")]
    BadWeights(String),
    #[error("keyframes: {0}")]
    BadKeys(String),
}

/// A symmetric 3×3 matrix by its six entries (xx, yy, zz, xy, xz, yz).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sym3([f64; 6]);

impl Sym3 {
    /// The symmetric part of `m` (a polar stretch is symmetric up to rounding).
    fn of(m: &Matrix3) -> Sym3 {
        let h = |i: usize, k: usize| 0.5 * (m[(i, k)] + m[(k, i)]);
        Sym3([m[(0, 0)], m[(1, 1)], m[(2, 2)], h(0, 1), h(0, 2), h(1, 2)])
    }
    fn matrix(&self) -> Matrix3 {
        let [xx, yy, zz, xy, xz, yz] = self.0;
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    }
}

/// A triangle's factors in one pose (80 bytes): a rotation Q and the symmetric
/// stretch S, kept as its products S·(A∇φ₀), S·(A∇φ₁) with the triangle's weighted
/// gradients in the Poisson system. A target T = R·S then enters the right-hand side
/// as R·(S·A∇φ): two matrix-vector products instead of a 3×3 matrix product and three.
/// S blends linearly, so its products do.
#[derive(Clone, Copy, Debug)]
struct Factors {
    rotation: Rotation,
    stretched: [Vector; 2],
}

impl Factors {
    fn stretched_lerp(&self, b: &Factors, t: f64) -> [Vector; 2] {
        [0, 1].map(|k| self.stretched[k].lerp(&b.stretched[k], t))
    }
}

/// A rigid motion about a joint centre: x ↦ q(x − J) + J + t.
#[derive(Clone, Copy, Debug)]
struct JointMotion {
    rotation: Rotation,
    residual: Vector,
}

/// Per-thread workspace of frames: the Poisson scratch, the target gradients and the
/// pinned positions, so a frame allocates (almost) nothing.
pub struct FrameScratch {
    poisson: PoissonScratch,
    pinned: Vec<Point>,
}

/// Precomputed state of one pose set (reference pose R) and its pose configuration.
pub struct Interpolator {
    poses: Vec<Vec<Point>>,
    labels: Vec<u32>,
    /// Components parents-first.
    order: Vec<usize>,
    parents: Vec<Option<u32>>,
    joints: Vec<Point>,
    /// local[pose][component]: motion relative to the parent after the parent's.
    local: Vec<Vec<JointMotion>>,
    /// detail[pose][triangle]: Q and S with G = R_component · Q · S (§5.2), packed in
    /// one record: a frame streams through two of these arrays.
    detail: Vec<Vec<Factors>>,
    /// polar[pose][triangle]: R with G = R · S (the gradient baseline; S as in `detail`).
    polar: Vec<Vec<Rotation>>,
    /// Root component of each pin's piece and the pin's residual from its rigid fit
    /// per pose (DESIGN "Positional constraints").
    pin_root: Vec<usize>,
    pin_residual: Vec<Vec<Vector>>,
    system: PoissonSystem,
    reference: Vec<Point>,
}

/// The quaternion of a rotation matrix (`m` is already orthonormal: it comes from a
/// polar decomposition, so no iterative re-orthogonalization).
fn quat(m: &Matrix3) -> Rotation {
    Rotation::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*m))
}

/// Σ wᵢ qᵢ through the exponential map around `base`: base·exp(Σ wᵢ log(base⁻¹ qᵢ)).
/// With two rotations and weights (1 − t, t) around either of them this is their slerp.
fn blend_rotations<'a>(
    base: &Rotation,
    items: impl Iterator<Item = (&'a Rotation, f64)>,
) -> Rotation {
    let mut v = Vector::zeros();
    for (q, w) in items {
        v += (base.inverse() * q).scaled_axis() * w;
    }
    base * Rotation::from_scaled_axis(v)
}

impl Interpolator {
    /// Precomputes everything for `set` with its pose configuration `config`.
    pub fn new(set: &PoseSet, config: &PoseConfiguration) -> Result<Interpolator, InterpError> {
        let topo = set.topology();
        let nt = topo.triangles().len();
        if config.labels.len() != nt || config.transforms.len() != set.pose_count() {
            return Err(InterpError::ConfigMismatch {
                found: config.labels.len(),
                poses: config.transforms.len(),
                expected: nt,
                set_poses: set.pose_count(),
            });
        }
        check_config(config)?;
        let reference = set.pose(set.reference()).to_vec();
        let k = config.components;
        // Parents-first order.
        let mut order = Vec::with_capacity(k);
        let mut placed = vec![false; k];
        while order.len() < k {
            let before = order.len();
            for c in 0..k {
                if !placed[c] && config.parents[c].is_none_or(|p| placed[p as usize]) {
                    placed[c] = true;
                    order.push(c);
                }
            }
            if order.len() == before {
                // A cycle (a hand-edited config): treat the rest as roots.
                for (c, done) in placed.iter_mut().enumerate() {
                    if !*done {
                        *done = true;
                        order.push(c);
                    }
                }
            }
        }
        let joints: Vec<Point> = (0..k).map(|c| config.joint_centre(c)).collect();
        let global: Vec<Vec<RigidTransform>> = (0..set.pose_count())
            .map(|p| (0..k).map(|c| config.transform(p, c)).collect())
            .collect();
        let local: Vec<Vec<JointMotion>> = global
            .iter()
            .map(|g| {
                (0..k)
                    .map(|c| {
                        let (r, t) = match config.parents[c] {
                            Some(p) => {
                                let rp_inv = g[p as usize].rotation.inverse();
                                (
                                    rp_inv * g[c].rotation,
                                    rp_inv * (g[c].translation - g[p as usize].translation),
                                )
                            }
                            None => (g[c].rotation, g[c].translation),
                        };
                        let j = joints[c];
                        JointMotion {
                            rotation: r,
                            residual: (r * j + t) - j,
                        }
                    })
                    .collect()
            })
            .collect();
        let gradients: Vec<Vec<Matrix3>> = set
            .poses()
            .par_iter()
            .map(|p| pose_gradients(topo, &reference, p))
            .collect();
        let labels = config.labels.clone();
        // One polar decomposition per triangle and pose, G = R·S, serves both methods:
        // the §5.2 detail relative to the component is polar(R_cᵀ·G) = (R_cᵀ·R)·S.
        let polar_factors: Vec<Vec<(Rotation, Sym3)>> = gradients
            .par_iter()
            .map(|g| {
                g.iter()
                    .map(|gt| {
                        let p = polar(gt);
                        (quat(&p.rotation), Sym3::of(&p.stretch))
                    })
                    .collect()
            })
            .collect();
        // Pins: per root, its vertex nearest its joint centre (its centroid).
        let mut preferred = Vec::new();
        for &r in &config.roots {
            let r = r as usize;
            let best = topo
                .triangles()
                .iter()
                .enumerate()
                .filter(|(t, _)| labels[*t] as usize == r)
                .flat_map(|(_, c)| c.iter().copied())
                .min_by(|&a, &b| {
                    (reference[a as usize] - joints[r])
                        .norm()
                        .total_cmp(&(reference[b as usize] - joints[r]).norm())
                });
            if let Some(v) = best {
                preferred.push(v);
            }
        }
        let weights = stiffness(&max_stretch(&polar_factors));
        let system = PoissonSystem::weighted(topo, &reference, &preferred, Some(&weights))?;
        // S enters the frames as its products with the system's weighted gradients.
        let weighted = system.weighted_gradients();
        let detail: Vec<Vec<Factors>> = polar_factors
            .par_iter()
            .zip(&global)
            .map(|(f, gl)| {
                f.iter()
                    .zip(&labels)
                    .enumerate()
                    .map(|(t, ((r, stretch), &l))| {
                        let q = gl[l as usize].rotation.inverse() * r;
                        // The hemisphere nearest identity: detail rotations are small.
                        let rotation = if q.w < 0.0 {
                            Rotation::new_unchecked(-q.into_inner())
                        } else {
                            q
                        };
                        let s = stretch.matrix();
                        let stretched = weighted
                            .get(t)
                            .copied()
                            .flatten()
                            .map_or([Vector::zeros(); 2], |g| g.map(|g| s * g));
                        Factors {
                            rotation,
                            stretched,
                        }
                    })
                    .collect()
            })
            .collect();
        let polar: Vec<Vec<Rotation>> = polar_factors
            .into_iter()
            .map(|f| f.into_iter().map(|(r, _)| r).collect())
            .collect();
        let tri_of_vertex = {
            let mut m = vec![u32::MAX; topo.vertex_count()];
            for (t, c) in topo.triangles().iter().enumerate() {
                for &v in c {
                    if m[v as usize] == u32::MAX {
                        m[v as usize] = t as u32;
                    }
                }
            }
            m
        };
        let pin_root: Vec<usize> = system
            .pins()
            .iter()
            .map(|&v| {
                let mut c = labels[tri_of_vertex[v as usize] as usize] as usize;
                while let Some(p) = config.parents[c] {
                    c = p as usize;
                }
                c
            })
            .collect();
        let pin_residual = global
            .iter()
            .zip(set.poses())
            .map(|(g, pose)| {
                system
                    .pins()
                    .iter()
                    .zip(&pin_root)
                    .map(|(&v, &r)| pose[v as usize] - g[r].apply(&reference[v as usize]))
                    .collect()
            })
            .collect();
        Ok(Interpolator {
            poses: set.poses().to_vec(),
            labels,
            order,
            parents: config.parents.clone(),
            joints,
            local,
            detail,
            polar,
            pin_root,
            pin_residual,
            system,
            reference,
        })
    }

    pub fn pose_count(&self) -> usize {
        self.poses.len()
    }

    /// Bytes held on the heap (poses, detail, polar factors, the factored system), for
    /// cache accounting.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        fn nested<T>(v: &[Vec<T>]) -> usize {
            v.iter()
                .map(|x| x.capacity() * size_of::<T>())
                .sum::<usize>()
                + std::mem::size_of_val(v)
        }
        nested(&self.poses)
            + nested(&self.local)
            + nested(&self.detail)
            + nested(&self.polar)
            + nested(&self.pin_residual)
            + self.labels.capacity() * 4
            + self.order.capacity() * size_of::<usize>()
            + self.parents.capacity() * size_of::<Option<u32>>()
            + self.joints.capacity() * size_of::<Point>()
            + self.pin_root.capacity() * size_of::<usize>()
            + self.reference.capacity() * size_of::<Point>()
            + self.system.heap_bytes()
    }

    /// A workspace for frames (one per thread).
    pub fn scratch(&self) -> FrameScratch {
        FrameScratch {
            poisson: self.system.scratch(),
            pinned: Vec::new(),
        }
    }

    /// The global rigid motion of every component at δ between poses `i` and `j`.
    fn component_motions(&self, i: usize, j: usize, delta: f64) -> Vec<RigidTransform> {
        self.compose(|c| {
            let (a, b) = (&self.local[i][c], &self.local[j][c]);
            (
                slerp(&a.rotation, &b.rotation, delta),
                a.residual.lerp(&b.residual, delta),
            )
        })
    }

    /// Composes per-component local motions (rotation q about the joint centre J and
    /// residual t: x ↦ q(x − J) + J + t) down the tree into global motions.
    fn compose(&self, local: impl Fn(usize) -> (Rotation, Vector)) -> Vec<RigidTransform> {
        let mut out = vec![RigidTransform::identity(); self.joints.len()];
        for &c in &self.order {
            let (q, t) = local(c);
            let jc = self.joints[c].coords;
            let l = RigidTransform {
                rotation: q,
                translation: jc - q * jc + t,
            };
            out[c] = match self.parents[c] {
                Some(p) => {
                    let m = out[p as usize];
                    RigidTransform {
                        rotation: m.rotation * l.rotation,
                        translation: m.rotation * l.translation + m.translation,
                    }
                }
                None => l,
            };
        }
        out
    }

    /// The frame of keyframe sequence `keys` at `delta` ∈ [0, 1]: the keys are equally
    /// spaced, each segment is the pairwise in-between of its two keys (all relative to
    /// the reference pose, so one factorization serves every segment; paper §6).
    pub fn keyframe(
        &self,
        keys: &[usize],
        delta: f64,
        method: InterpMethod,
        scratch: &mut FrameScratch,
        out: &mut Vec<Point>,
    ) -> Result<(), InterpError> {
        if keys.len() < 2 {
            return Err(InterpError::BadKeys(format!(
                "need at least 2 keys, got {}",
                keys.len()
            )));
        }
        if !delta.is_finite() {
            return Err(InterpError::BadDelta(delta));
        }
        let segments = (keys.len() - 1) as f64;
        let x = delta.clamp(0.0, 1.0) * segments;
        let s = (x.floor() as usize).min(keys.len() - 2);
        self.frame(keys[s], keys[s + 1], x - s as f64, method, scratch, out)
    }

    /// Multi-target blending (paper §6): one weight per pose, normalized to sum 1.
    /// Rotations (component motions, per-triangle details or polar rotations) blend
    /// through the exponential map around the heaviest pose's; residual translations,
    /// stretches and pin residuals blend linearly.
    pub fn blend(
        &self,
        weights: &[f64],
        method: InterpMethod,
        scratch: &mut FrameScratch,
        out: &mut Vec<Point>,
    ) -> Result<(), InterpError> {
        let n = self.poses.len();
        if weights.len() != n {
            return Err(InterpError::BadWeights(format!(
                "{} weights for {n} poses",
                weights.len()
            )));
        }
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(InterpError::BadWeights("weights must be finite".into()));
        }
        let sum: f64 = weights.iter().sum();
        if sum.abs() < 1e-12 {
            return Err(InterpError::BadWeights("weights sum to zero".into()));
        }
        let FrameScratch { poisson, pinned } = scratch;
        let w: Vec<(usize, f64)> = weights
            .iter()
            .enumerate()
            .filter(|(_, &x)| x != 0.0)
            .map(|(p, &x)| (p, x / sum))
            .collect();
        let base = w
            .iter()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()).then(b.0.cmp(&a.0)))
            .map_or(0, |x| x.0);
        let mix_point = |v: u32| {
            Point::from(
                w.iter()
                    .map(|&(p, x)| self.poses[p][v as usize].coords * x)
                    .sum::<Vector>(),
            )
        };
        let mix_stretched = |t: usize| {
            let mut out = [Vector::zeros(); 2];
            for &(p, x) in &w {
                let s = &self.detail[p][t].stretched;
                out[0] += s[0] * x;
                out[1] += s[1] * x;
            }
            out
        };
        match method {
            InterpMethod::Linear => {
                out.clear();
                out.extend((0..self.poses[0].len() as u32).map(mix_point));
            }
            InterpMethod::Gradient => {
                let products = |_, t: usize| {
                    let r = blend_rotations(
                        &self.polar[base][t],
                        w.iter().map(|&(p, x)| (&self.polar[p][t], x)),
                    );
                    let r = r.to_rotation_matrix().into_inner();
                    mix_stretched(t).map(|s| r * s)
                };
                pinned.clear();
                pinned.extend(self.system.pins().iter().map(|&v| mix_point(v)));
                self.system
                    .solve_products(products, pinned, mix_point, poisson, out);
            }
            InterpMethod::Mms => {
                let motions = self.compose(|c| {
                    let q = blend_rotations(
                        &self.local[base][c].rotation,
                        w.iter().map(|&(p, x)| (&self.local[p][c].rotation, x)),
                    );
                    (
                        q,
                        w.iter().map(|&(p, x)| self.local[p][c].residual * x).sum(),
                    )
                });
                let products = |_, t: usize| {
                    let q = blend_rotations(
                        &self.detail[base][t].rotation,
                        w.iter().map(|&(p, x)| (&self.detail[p][t].rotation, x)),
                    );
                    let r = (motions[self.labels[t] as usize].rotation * q)
                        .to_rotation_matrix()
                        .into_inner();
                    mix_stretched(t).map(|s| r * s)
                };
                pinned.clear();
                pinned.extend(self.system.pins().iter().enumerate().map(|(k, &v)| {
                    motions[self.pin_root[k]].apply(&self.reference[v as usize])
                        + w.iter()
                            .map(|&(p, x)| self.pin_residual[p][k] * x)
                            .sum::<Vector>()
                }));
                self.system
                    .solve_products(products, pinned, mix_point, poisson, out);
            }
        }
        Ok(())
    }

    /// The frame at `delta` (0 → pose `from`, 1 → pose `to`), welded positions.
    pub fn frame(
        &self,
        from: usize,
        to: usize,
        delta: f64,
        method: InterpMethod,
        scratch: &mut FrameScratch,
        out: &mut Vec<Point>,
    ) -> Result<(), InterpError> {
        for p in [from, to] {
            if p >= self.poses.len() {
                return Err(InterpError::NoSuchPose {
                    pose: p,
                    count: self.poses.len(),
                });
            }
        }
        if !delta.is_finite() {
            return Err(InterpError::BadDelta(delta));
        }
        let FrameScratch { poisson, pinned } = scratch;
        let (a, b) = (&self.poses[from], &self.poses[to]);
        let lerp = |v: u32| Point::from(a[v as usize].coords.lerp(&b[v as usize].coords, delta));
        match method {
            InterpMethod::Linear => {
                out.clear();
                out.extend((0..a.len() as u32).map(lerp));
            }
            InterpMethod::Gradient => {
                let (ra, rb) = (&self.polar[from], &self.polar[to]);
                let (da, db) = (&self.detail[from], &self.detail[to]);
                let products = |_, t: usize| {
                    for v in [ra, rb] {
                        prefetch(v, t + PREFETCH_AHEAD);
                    }
                    prefetch(da, t + PREFETCH_AHEAD);
                    prefetch(db, t + PREFETCH_AHEAD);
                    let r = slerp(&ra[t], &rb[t], delta)
                        .to_rotation_matrix()
                        .into_inner();
                    da[t].stretched_lerp(&db[t], delta).map(|s| r * s)
                };
                pinned.clear();
                pinned.extend(self.system.pins().iter().map(|&v| lerp(v)));
                self.system
                    .solve_products(products, pinned, lerp, poisson, out);
            }
            InterpMethod::Mms => {
                let motions = self.component_motions(from, to, delta);
                // R_c·(Q·u) as two matrix-vector products with R_c as a matrix (once per
                // component) costs less than composing the quaternions and converting.
                let motion_mats: Vec<Matrix3> = motions
                    .iter()
                    .map(|m| m.rotation.to_rotation_matrix().into_inner())
                    .collect();
                let (da, db) = (&self.detail[from], &self.detail[to]);
                let products = |_, t: usize| {
                    prefetch(da, t + PREFETCH_AHEAD);
                    prefetch(db, t + PREFETCH_AHEAD);
                    let (a, b) = (&da[t], &db[t]);
                    let q = slerp(&a.rotation, &b.rotation, delta)
                        .to_rotation_matrix()
                        .into_inner();
                    let m = &motion_mats[self.labels[t] as usize];
                    a.stretched_lerp(b, delta).map(|s| m * (q * s))
                };
                pinned.clear();
                pinned.extend(self.system.pins().iter().enumerate().map(|(k, &v)| {
                    motions[self.pin_root[k]].apply(&self.reference[v as usize])
                        + self.pin_residual[from][k].lerp(&self.pin_residual[to][k], delta)
                }));
                self.system
                    .solve_products(products, pinned, lerp, poisson, out);
            }
        }
        Ok(())
    }
}

/// How far ahead of the triangle being computed its pose data is prefetched: a
/// service reads two random poses' detail arrays per frame, from L3 or memory.
const PREFETCH_AHEAD: usize = 16;

/// Asks for `v[i]`'s cache line ahead of use (a hint; nothing past the end).
#[inline(always)]
fn prefetch<T>(v: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(x) = v.get(i) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of x86_64; a prefetch is a hint and reads nothing.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((x as *const T).cast::<i8>()) };
    }
}

/// Largest ‖S − I‖_F of every triangle over the poses.
fn max_stretch(factors: &[Vec<(Rotation, Sym3)>]) -> Vec<f64> {
    let nt = factors.first().map_or(0, Vec::len);
    (0..nt)
        .map(|t| {
            factors
                .iter()
                .map(|d| (d[t].1.matrix() - Matrix3::identity()).norm())
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Poisson weight of a triangle from its largest stretch over the poses (‖S − I‖_F):
/// STIFF for a triangle that never stretches, falling to 1 over ~STRETCH_SCALE. The
/// least-squares mismatch of interpolated gradients then stays in the joints that
/// deform instead of bending the rigid parts (measured in docs/decisions.md).
fn stiffness(max_stretch: &[f64]) -> Vec<f64> {
    const STIFF: f64 = 100.0;
    const STRETCH_SCALE: f64 = 0.02;
    max_stretch
        .iter()
        .map(|&s| 1.0 + (STIFF - 1.0) * (-s / STRETCH_SCALE).exp())
        .collect()
}

/// A configuration read from a file must be internally consistent before use.
fn check_config(c: &PoseConfiguration) -> Result<(), InterpError> {
    let bad = |what: String| Err(InterpError::InvalidConfig(what));
    let k = c.components;
    if let Some((t, l)) = c.labels.iter().enumerate().find(|(_, &l)| l as usize >= k) {
        return bad(format!(
            "triangle {t} has component {l} but there are {k} components"
        ));
    }
    if c.parents.len() != k || c.joint_centres.len() != k {
        return bad(format!(
            "{} parents and {} joint centres for {k} components",
            c.parents.len(),
            c.joint_centres.len()
        ));
    }
    if let Some((i, p)) = c.parents.iter().enumerate().find_map(|(i, p)| {
        p.filter(|&p| p as usize >= k || p as usize == i)
            .map(|p| (i, p))
    }) {
        return bad(format!(
            "component {i} has parent {p}, which is not another component"
        ));
    }
    if let Some((p, row)) = c
        .transforms
        .iter()
        .enumerate()
        .find(|(_, row)| row.len() != k)
    {
        return bad(format!(
            "pose {p} has {} transforms for {k} components",
            row.len()
        ));
    }
    let finite = c.joint_centres.iter().flatten().all(|x| x.is_finite())
        && c.transforms.iter().flatten().all(|t| {
            t.rotation
                .iter()
                .chain(&t.translation)
                .all(|x| x.is_finite())
        });
    if !finite {
        return bad("non-finite joint centre or transform".to_string());
    }
    Ok(())
}
