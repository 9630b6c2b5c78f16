//! [`Interpolator`]: everything a session precomputes (per-pose local pose
//! transformations, per-triangle detail, the factored Poisson system) so that a frame
//! between any two poses is one gradient interpolation and one back-substitution.
//! The parts are in their own modules: the hierarchy's motions (`pose_transform`), the
//! per-triangle factors (`detail`), the pins (`pins`); here they are put together.

use rayon::prelude::*;

use super::correction::{self, Correction, Corrections, NodeKey};
use super::detail::{self, blend_rotations, Factors, Lanes3};
use super::pins;
use super::poisson::{pose_gradients, BatchScratch, PoissonScratch, PoissonSystem, BATCH_FRAMES};
use super::pose_transform::Hierarchy;
use super::refine::{self, RefineScratch, Shell};
use super::{Cancel, InterpError, InterpMethod, Interpolation};
use crate::geom::{enclosed_volume, slerp, Caps, RigidTransform};
use crate::math::{Matrix3, Point, Rotation, Vector};
use crate::mesh::PoseSet;
use crate::mms::PoseConfiguration;

/// Per-thread workspace of frames: the Poisson scratch, the target gradients and the
/// pinned positions, so a frame allocates (almost) nothing.
pub struct FrameScratch {
    poisson: PoissonScratch,
    pinned: Vec<Point>,
    /// A batch's frames' pins.
    batch_pinned: Vec<Vec<Point>>,
    refine: RefineScratch,
    /// A grid node's solved and refined frame while it is built.
    node_solved: Vec<Point>,
    node_refined: Vec<Point>,
    /// Checked between refinement steps (the service raises it for abandoned work).
    cancel: Cancel,
}

impl FrameScratch {
    /// The token this workspace's refinements stop at (grid nodes built in parallel
    /// take it too); [`Cancel::never`] by default.
    pub fn set_cancel(&mut self, cancel: Cancel) {
        self.cancel = cancel;
    }
}

/// Precomputed state of one pose set (reference pose R) and its pose configuration.
pub struct Interpolator {
    poses: Vec<Vec<Point>>,
    labels: Vec<u32>,
    pub(super) hierarchy: Hierarchy,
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
    /// The welded triangles (the refinement's local step reads their corners).
    triangles: Vec<[u32; 3]>,
    /// Each pose's volume (an open surface's with its boundary loops capped) where the
    /// surface has an inside: the refinement holds a frame's volume to their blend.
    volumes: Option<Vec<f64>>,
    caps: Caps,
    /// The refinement's edges, hinges, the poses' lengths and angles and its
    /// preconditioner's pattern, built on the first refined frame.
    shell: Shell,
    /// The refinement's corrections at the δ grid's nodes of the pairs last refined.
    corrections: Corrections,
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
        // global[pose][component]: each component's rigid motion from the reference.
        let global: Vec<Vec<RigidTransform>> = (0..set.pose_count())
            .map(|p| {
                (0..config.components)
                    .map(|c| config.transform(p, c))
                    .collect()
            })
            .collect();
        let hierarchy = Hierarchy::new(config, &global);
        let gradients: Vec<Vec<Matrix3>> = set
            .poses()
            .par_iter()
            .map(|p| pose_gradients(topo, &reference, p))
            .collect();
        let polar_factors = detail::polar_factors(&gradients);
        let preferred = pins::preferred(topo, config, &reference, hierarchy.joints());
        let weights = detail::stiffness(&detail::max_stretch(&polar_factors));
        let system = PoissonSystem::weighted(topo, &reference, &preferred, Some(&weights))?;
        let labels = config.labels.clone();
        let detail = detail::component_detail(
            &polar_factors,
            &global,
            &labels,
            &system.weighted_gradients(),
        );
        let polar = polar_factors
            .into_iter()
            .map(|f| f.into_iter().map(|(r, _)| r).collect())
            .collect();
        let pin_root = pins::roots(system.pins(), topo, &labels, &config.parents);
        let pin_residual =
            pins::residuals(system.pins(), &pin_root, &global, set.poses(), &reference);
        let caps = Caps::new(topo.triangles(), topo.vertex_count());
        Ok(Interpolator {
            poses: set.poses().to_vec(),
            labels,
            hierarchy,
            detail,
            polar,
            pin_root,
            pin_residual,
            system,
            reference,
            triangles: topo.triangles().to_vec(),
            volumes: caps.as_ref().map(|caps| {
                set.poses()
                    .iter()
                    .map(|p| enclosed_volume(topo.triangles(), caps, p))
                    .collect()
            }),
            caps: caps.unwrap_or_default(),
            shell: Shell::default(),
            corrections: Corrections::default(),
        })
    }

    pub fn pose_count(&self) -> usize {
        self.poses.len()
    }

    /// Welded vertices of a frame.
    pub fn vertex_count(&self) -> usize {
        self.reference.len()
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
            + self.hierarchy.heap_bytes()
            + nested(&self.detail)
            + nested(&self.polar)
            + nested(&self.pin_residual)
            + self.labels.capacity() * 4
            + self.pin_root.capacity() * size_of::<usize>()
            + self.reference.capacity() * size_of::<Point>()
            + self.triangles.capacity() * size_of::<[u32; 3]>()
            + self.system.heap_bytes()
            + Shell::heap_bytes(
                self.triangles.len(),
                self.poses.len(),
                self.reference.len(),
                self.system.factor_len(),
            )
            + Corrections::heap_bytes(self.reference.len())
    }

    /// A workspace for frames (one per thread).
    pub fn scratch(&self) -> FrameScratch {
        FrameScratch {
            poisson: self.system.scratch(),
            pinned: Vec::new(),
            batch_pinned: Vec::new(),
            refine: RefineScratch::default(),
            node_solved: Vec::new(),
            node_refined: Vec::new(),
            cancel: Cancel::never(),
        }
    }

    /// [`Self::frame`] with `how.method`, then refined towards the δ-blend of the end
    /// poses' edge lengths and angles (`refine`) with `how.refine` iterations: for
    /// 0 < δ < 1 by the corrections of the δ grid's nodes around it, each node a frame
    /// refined on its own (`correction`; built the first time they are needed), else
    /// on its own. A frame that is an input pose (δ = 0 or 1, or a pose to itself) is
    /// left as it is.
    pub fn frame_refined(
        &self,
        from: usize,
        to: usize,
        delta: f64,
        how: Interpolation,
        scratch: &mut FrameScratch,
        out: &mut Vec<Point>,
    ) -> Result<(), InterpError> {
        self.frame(from, to, delta, how.method, scratch, out)?;
        if refines(how, from, to, delta) {
            self.refine_pair(from, to, delta, how, scratch, out)?;
        }
        Ok(())
    }

    /// [`Self::blend`], then `how.refine` refinement steps towards the weighted mean of
    /// the poses' edge lengths; a blend that is one pose is left as it is.
    pub fn blend_refined(
        &self,
        weights: &[f64],
        how: Interpolation,
        scratch: &mut FrameScratch,
        out: &mut Vec<Point>,
    ) -> Result<(), InterpError> {
        self.blend(weights, how.method, scratch, out)?;
        let w = normalized(weights, self.poses.len())?;
        if how.refine == 0 || w.len() < 2 {
            return Ok(());
        }
        self.refine(&w, how.refine, scratch, out)?;
        Ok(())
    }

    /// [`Self::keyframe`], each segment's frame refined as [`Self::frame_refined`].
    pub fn keyframe_refined(
        &self,
        keys: &[usize],
        delta: f64,
        how: Interpolation,
        scratch: &mut FrameScratch,
        out: &mut Vec<Point>,
    ) -> Result<(), InterpError> {
        let (a, b, d) = segment(keys, delta)?;
        self.frame_refined(a, b, d, how, scratch, out)
    }

    /// Refines the solved pair frame `out` at `delta` (0 < δ < 1: by the grid's nodes,
    /// built first where missing; else on its own).
    fn refine_pair(
        &self,
        from: usize,
        to: usize,
        delta: f64,
        how: Interpolation,
        scratch: &mut FrameScratch,
        out: &mut [Point],
    ) -> Result<(), InterpError> {
        let weights = [(from, 1.0 - delta), (to, delta)];
        let Some(stencil) = correction::stencil(delta) else {
            self.refine(&weights, how.refine, scratch, out)?;
            return Ok(());
        };
        let keys = NodeKey::of(from, to, how, &stencil);
        self.build_nodes(&keys, &scratch.cancel)?;
        for (k, &(_, w)) in keys.iter().zip(&stencil) {
            let c = self.node(k, scratch)?;
            correction::apply(&c, w, out);
        }
        let volume = self.blended_volume(&weights);
        let mesh = (self.triangles.as_slice(), &self.caps);
        refine::hold_along_normals(mesh, volume, &mut scratch.refine, out);
        Ok(())
    }

    /// Builds those of the nodes `keys` not kept, in parallel when there are several.
    fn build_nodes(&self, keys: &[NodeKey], cancel: &Cancel) -> Result<(), InterpError> {
        let missing: Vec<&NodeKey> = keys
            .iter()
            .filter(|k| self.corrections.get(k).is_none())
            .collect();
        if missing.len() < 2 {
            return Ok(());
        }
        missing.into_par_iter().try_for_each_init(
            || {
                let mut s = self.scratch();
                s.cancel = cancel.clone();
                s
            },
            |s, k| self.node(k, s).map(|_| ()),
        )
    }

    /// The correction of node `key`, kept or built (the pair frame at its δ refined on
    /// its own, minus the frame solved).
    fn node(&self, key: &NodeKey, scratch: &mut FrameScratch) -> Result<Correction, InterpError> {
        if let Some(c) = self.corrections.get(key) {
            return Ok(c);
        }
        let d = key.delta();
        let mut solved = std::mem::take(&mut scratch.node_solved);
        let mut refined = std::mem::take(&mut scratch.node_refined);
        let built = self
            .frame(key.from, key.to, d, key.method, scratch, &mut solved)
            .and_then(|()| {
                refined.clone_from(&solved);
                let weights = [(key.from, 1.0 - d), (key.to, d)];
                // A node stopped half way is not kept.
                self.refine(&weights, key.refine, scratch, &mut refined)
            });
        let c = built.map(|()| correction::correction(&refined, &solved));
        scratch.node_solved = solved;
        scratch.node_refined = refined;
        let c = c?;
        self.corrections.insert(*key, c.clone());
        Ok(c)
    }

    /// The volume a frame of the `weights`' poses is held to (closed meshes).
    fn blended_volume(&self, weights: &[(usize, f64)]) -> Option<f64> {
        self.volumes
            .as_ref()
            .map(|v| weights.iter().map(|&(p, w)| w * v[p]).sum())
    }

    /// Refines the solved frame `out` towards the `poses`' weighted edge lengths, its
    /// pinned vertices where the solve put them.
    fn refine(
        &self,
        weights: &[(usize, f64)],
        iterations: usize,
        scratch: &mut FrameScratch,
        out: &mut [Point],
    ) -> Result<(), InterpError> {
        let FrameScratch {
            poisson,
            refine: r,
            cancel,
            ..
        } = scratch;
        let volume = self.blended_volume(weights);
        refine::refine(
            &self.shell,
            &self.system,
            &self.triangles,
            &self.caps,
            &self.poses,
            weights,
            volume,
            iterations,
            cancel,
            poisson,
            r,
            out,
        )
        .map_err(InterpError::from)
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
        let (a, b, d) = segment(keys, delta)?;
        self.frame(a, b, d, method, scratch, out)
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
        let w = normalized(weights, self.poses.len())?;
        // Rotations blend around the heaviest pose's (the first of equals).
        let base = w
            .iter()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()).then(b.0.cmp(&a.0)))
            .map_or(0, |x| x.0);
        let FrameScratch {
            poisson, pinned, ..
        } = scratch;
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
                let motions = self.hierarchy.blended(&w, base);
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
        self.check_pair(from, to, delta)?;
        let FrameScratch {
            poisson, pinned, ..
        } = scratch;
        let (a, b) = (&self.poses[from], &self.poses[to]);
        let lerp = |v: u32| Point::from(a[v as usize].coords.lerp(&b[v as usize].coords, delta));
        if method == InterpMethod::Linear {
            out.clear();
            out.extend((0..a.len() as u32).map(lerp));
            return Ok(());
        }
        self.pair_products(
            from,
            to,
            &[delta],
            method,
            std::slice::from_mut(pinned),
            SolveNow {
                system: &self.system,
                floating: lerp,
                scratch: poisson,
                out,
            },
        );
        Ok(())
    }

    /// A workspace for [`Self::frames_batch`] of up to `frames` frames.
    pub fn batch_scratch(&self, frames: usize) -> BatchScratch {
        self.system.batch_scratch(frames)
    }

    /// Whether [`Self::frames_batch`] is faster per frame than one frame at a time.
    pub fn batches(&self) -> bool {
        self.system.batches()
    }

    /// Frames between `from` and `to` at each of `deltas` (at most
    /// `batch.frames()`) into `out`, with one pass of the solve for all of them
    /// ([`PoissonSystem::solve_columns`]): the positions [`Self::frame_refined`] gives
    /// one by one, bit for bit (the grid nodes the refined frames need are built first,
    /// in parallel), faster per frame ([`Self::batches`]).
    #[allow(clippy::too_many_arguments)]
    pub fn frames_batch(
        &self,
        from: usize,
        to: usize,
        deltas: &[f64],
        how: Interpolation,
        batch: &mut BatchScratch,
        scratch: &mut FrameScratch,
        out: &mut [Vec<Point>],
    ) -> Result<(), InterpError> {
        assert!(deltas.len() <= batch.frames() && deltas.len() <= out.len());
        if how.method == InterpMethod::Linear {
            for (d, o) in deltas.iter().zip(out.iter_mut()) {
                self.frame_refined(from, to, *d, how, scratch, o)?;
            }
            return Ok(());
        }
        for &d in deltas {
            self.check_pair(from, to, d)?;
        }
        if deltas.is_empty() {
            return Ok(());
        }
        // Lanes past the batch's frames repeat its last (any finite delta would do).
        let last = *deltas.last().expect("a frame");
        let lanes: [f64; BATCH_FRAMES] = std::array::from_fn(|l| *deltas.get(l).unwrap_or(&last));
        scratch.batch_pinned.resize(BATCH_FRAMES, Vec::new());
        self.pair_products(
            from,
            to,
            &lanes,
            how.method,
            &mut scratch.batch_pinned,
            BatchColumns {
                system: &self.system,
                count: deltas.len(),
                batch,
            },
        );
        self.system.solve_columns(batch);
        let (a, b) = (&self.poses[from], &self.poses[to]);
        let lerp = |k: usize, v: u32| {
            Point::from(a[v as usize].coords.lerp(&b[v as usize].coords, deltas[k]))
        };
        self.system.batch_positions(lerp, batch, out);
        let frames = deltas.iter().map(|&d| (from, to, d));
        let (nodes, _) = grid_nodes(frames, how, &|_| false);
        self.build_nodes(&nodes, &scratch.cancel)?;
        for (&d, o) in deltas.iter().zip(out.iter_mut()) {
            if refines(how, from, to, d) {
                self.refine_pair(from, to, d, how, scratch, o)?;
            }
        }
        Ok(())
    }

    /// The refinements (each `how.refine` L-BFGS steps over the mesh) the pair frames at
    /// `deltas` cost now: the grid nodes they need that are not kept, and the frames
    /// outside the grid, refined on their own. What a request is priced by.
    pub fn pair_refinements(
        &self,
        from: usize,
        to: usize,
        deltas: &[f64],
        how: Interpolation,
    ) -> usize {
        let frames = deltas.iter().map(|&d| (from, to, d));
        count_refinements(frames, how, &|k| self.corrections.contains(k))
    }

    /// [`Self::pair_refinements`] of a keyframe animation's `frames` frames over `keys`.
    pub fn keyframe_refinements(&self, keys: &[usize], frames: usize, how: Interpolation) -> usize {
        count_refinements(keyframe_pairs(keys, frames), how, &|k| {
            self.corrections.contains(k)
        })
    }

    fn check_pair(&self, from: usize, to: usize, delta: f64) -> Result<(), InterpError> {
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
        Ok(())
    }

    /// The right-hand side products (`products(term, t, out)`, frame l in lane l) and the
    /// pins (`pinned[l]`) of the frames at `deltas` between `from` and `to` (gradient
    /// or mms), handed to `sink`.
    fn pair_products<const F: usize>(
        &self,
        from: usize,
        to: usize,
        deltas: &[f64; F],
        method: InterpMethod,
        pinned: &mut [Vec<Point>],
        sink: impl ProductSink<F>,
    ) {
        let pinned = &mut pinned[..F];
        match method {
            InterpMethod::Linear => unreachable!("no solve"),
            InterpMethod::Gradient => self.gradient_products(from, to, deltas, pinned, sink),
            InterpMethod::Mms => self.mms_products(from, to, deltas, pinned, sink),
        }
    }

    /// [`Self::pair_products`] of the gradient baseline: each triangle's polar rotation
    /// slerped, its stretch lerped, the pins lerped.
    fn gradient_products<const F: usize>(
        &self,
        from: usize,
        to: usize,
        deltas: &[f64; F],
        pinned: &mut [Vec<Point>],
        sink: impl ProductSink<F>,
    ) {
        let (ra, rb) = (&self.polar[from], &self.polar[to]);
        let (da, db) = (&self.detail[from], &self.detail[to]);
        let products = |_, t: usize, out: &mut [Lanes3<F>; 2]| {
            for v in [ra, rb] {
                prefetch(v, t + PREFETCH_AHEAD);
            }
            prefetch(da, t + PREFETCH_AHEAD);
            prefetch(db, t + PREFETCH_AHEAD);
            for (l, &delta) in deltas.iter().enumerate() {
                let r = slerp(&ra[t], &rb[t], delta)
                    .to_rotation_matrix()
                    .into_inner();
                let p = da[t].stretched_lerp(&db[t], delta).map(|s| r * s);
                for (out, p) in out.iter_mut().zip(p) {
                    for c in 0..3 {
                        out[c][l] = p[c];
                    }
                }
            }
        };
        let (a, b) = (&self.poses[from], &self.poses[to]);
        for (pins, &delta) in pinned.iter_mut().zip(deltas) {
            pins.clear();
            pins.extend(
                self.system
                    .pins()
                    .iter()
                    .map(|&v| Point::from(a[v as usize].coords.lerp(&b[v as usize].coords, delta))),
            );
        }
        sink.take(products, pinned);
    }

    /// [`Self::pair_products`] of the product's method (§5): the hierarchy's motions at
    /// each δ, each triangle's detail slerped and lerped under its component's rotation,
    /// the pins moved with their roots.
    fn mms_products<const F: usize>(
        &self,
        from: usize,
        to: usize,
        deltas: &[f64; F],
        pinned: &mut [Vec<Point>],
        sink: impl ProductSink<F>,
    ) {
        let motions: Vec<_> = deltas
            .iter()
            .map(|&d| self.hierarchy.between(from, to, d))
            .collect();
        // Each component's rotation R_c as a matrix: R_c·(Q·u) costs less than composing
        // the quaternions and converting per triangle.
        let mats: Vec<Vec<Matrix3>> = motions
            .iter()
            .map(|frame| {
                frame
                    .iter()
                    .map(|m| m.rotation.to_rotation_matrix().into_inner())
                    .collect()
            })
            .collect();
        let rc = if F == 1 {
            Vec::new()
        } else {
            component_lanes(&mats)
        };
        let (da, db) = (&self.detail[from], &self.detail[to]);
        let avx2 = F > 1 && detail::has_avx2();
        let products = |_, t: usize, out: &mut [Lanes3<F>; 2]| {
            prefetch(da, t + PREFETCH_AHEAD);
            prefetch(db, t + PREFETCH_AHEAD);
            let label = self.labels[t] as usize;
            if F == 1 {
                // nalgebra's packed arithmetic for one frame (the same bits as a lane).
                let p = detail::mms_products_one(&da[t], &db[t], deltas[0], &mats[0][label]);
                for c in 0..3 {
                    out[0][c][0] = p[0][c];
                    out[1][c][0] = p[1][c];
                }
            } else {
                detail::mms_products_batch(avx2, &da[t], &db[t], deltas, &rc[label], out)
            }
        };
        for ((pins, motions), &delta) in pinned.iter_mut().zip(&motions).zip(deltas) {
            pins.clear();
            pins.extend(self.system.pins().iter().enumerate().map(|(k, &v)| {
                motions[self.pin_root[k]].apply(&self.reference[v as usize])
                    + self.pin_residual[from][k].lerp(&self.pin_residual[to][k], delta)
            }));
        }
        sink.take(products, pinned);
    }
}

/// A batch's component rotations as lanes: `out[c][row * 3 + col][l]` is entry (row,
/// col) of component c's rotation in frame l (`mats[l][c]`).
fn component_lanes<const F: usize>(mats: &[Vec<Matrix3>]) -> Vec<[[f64; F]; 9]> {
    (0..mats[0].len())
        .map(|c| std::array::from_fn(|e| std::array::from_fn(|l| mats[l][c][(e / 3, e % 3)])))
        .collect()
}

/// The refinements of pair frames `(from, to, δ)` none of whose nodes is kept yet
/// (a job priced before its session is in memory): [`Interpolator::pair_refinements`]
/// at most.
pub fn refinements_at_most(
    frames: impl Iterator<Item = (usize, usize, f64)>,
    how: Interpolation,
) -> usize {
    count_refinements(frames, how, &|_| false)
}

/// The pair frames `(from, to, δ)` of a keyframe animation of `frames` frames over
/// `keys` (frame k at δ = k / (frames − 1), as [`Interpolator::keyframe_refined`]).
pub fn keyframe_pairs(
    keys: &[usize],
    frames: usize,
) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
    let last = frames.saturating_sub(1).max(1) as f64;
    (0..frames).filter_map(move |k| segment(keys, k as f64 / last).ok())
}

/// Refinements of pair frames: grid nodes not `kept` (one each, however many frames
/// share it) and the frames refined on their own.
fn count_refinements(
    frames: impl Iterator<Item = (usize, usize, f64)>,
    how: Interpolation,
    kept: &dyn Fn(&NodeKey) -> bool,
) -> usize {
    let (nodes, own) = grid_nodes(frames, how, kept);
    nodes.len() + own
}

/// The grid nodes the refined pair frames `(from, to, δ)` need, each once and none
/// that is `kept`, and how many of the frames lie outside the grid (refined on their
/// own).
fn grid_nodes(
    frames: impl Iterator<Item = (usize, usize, f64)>,
    how: Interpolation,
    kept: &dyn Fn(&NodeKey) -> bool,
) -> (Vec<NodeKey>, usize) {
    let mut nodes: Vec<NodeKey> = Vec::new();
    let mut own = 0;
    for (from, to, d) in frames.filter(|&(a, b, d)| refines(how, a, b, d)) {
        let Some(stencil) = correction::stencil(d) else {
            own += 1;
            continue;
        };
        for key in NodeKey::of(from, to, how, &stencil) {
            if !nodes.contains(&key) && !kept(&key) {
                nodes.push(key);
            }
        }
    }
    (nodes, own)
}

/// Whether a pair's frame at `delta` is refined: not when it is an input pose (δ = 0
/// or 1, or a pose to itself).
fn refines(how: Interpolation, from: usize, to: usize, delta: f64) -> bool {
    how.refine > 0 && delta != 0.0 && delta != 1.0 && from != to
}

/// Where frames' right-hand sides go (`F` frames as lanes): one frame solved at once,
/// or a batch's.
trait ProductSink<const F: usize> {
    fn take(
        self,
        products: impl Fn(usize, usize, &mut [Lanes3<F>; 2]) + Sync,
        pinned: &[Vec<Point>],
    );
}

struct SolveNow<'a, F> {
    system: &'a PoissonSystem,
    floating: F,
    scratch: &'a mut PoissonScratch,
    out: &'a mut Vec<Point>,
}

impl<F: Fn(u32) -> Point> ProductSink<1> for SolveNow<'_, F> {
    fn take(
        self,
        products: impl Fn(usize, usize, &mut [Lanes3<1>; 2]) + Sync,
        pinned: &[Vec<Point>],
    ) {
        self.system.solve_products(
            |term, t| {
                let mut p = [[[0.0; 1]; 3]; 2];
                products(term, t, &mut p);
                let [a, b] = p;
                [
                    Vector::new(a[0][0], a[1][0], a[2][0]),
                    Vector::new(b[0][0], b[1][0], b[2][0]),
                ]
            },
            &pinned[0],
            self.floating,
            self.scratch,
            self.out,
        );
    }
}

/// The first `count` frames of a batch (the lanes after them are padding).
struct BatchColumns<'a> {
    system: &'a PoissonSystem,
    count: usize,
    batch: &'a mut BatchScratch,
}

impl ProductSink<BATCH_FRAMES> for BatchColumns<'_> {
    fn take(
        self,
        products: impl Fn(usize, usize, &mut [Lanes3<BATCH_FRAMES>; 2]) + Sync,
        pinned: &[Vec<Point>],
    ) {
        self.system
            .batch_rhs(products, &pinned[..self.count], self.batch);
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

/// Keyframe sequence `keys` at `delta` ∈ [0, 1] as (from, to, δ) of its segment: the
/// keys are equally spaced.
fn segment(keys: &[usize], delta: f64) -> Result<(usize, usize, f64), InterpError> {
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
    Ok((keys[s], keys[s + 1], x - s as f64))
}

/// The nonzero weights as (pose, weight / Σ weights), or why they cannot blend `poses`.
fn normalized(weights: &[f64], poses: usize) -> Result<Vec<(usize, f64)>, InterpError> {
    if weights.len() != poses {
        return Err(InterpError::BadWeights(format!(
            "{} weights for {poses} poses",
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
    Ok(weights
        .iter()
        .enumerate()
        .filter(|(_, &x)| x != 0.0)
        .map(|(p, &x)| (p, x / sum))
        .collect())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mms::{extract, ExtractParams};
    use crate::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

    fn session() -> (PoseSet, PoseConfiguration) {
        let c = Character::new(
            CharacterKind::Star { arms: 3 },
            &CharacterParams {
                resolution: 24,
                ..Default::default()
            },
        );
        let mut keys = vec![JointPose::rest(c.part_count())];
        keys.extend((1..3u64).map(|s| c.random_pose(s, &PoseRange::default())));
        let set = c.pose_set(&keys).unwrap();
        let config = extract(&set, &ExtractParams::default(), &|_, _| {}).unwrap();
        (set, config)
    }

    #[test]
    fn frames_in_a_batch_are_the_frames_one_at_a_time() {
        let (set, config) = session();
        let interp = Interpolator::new(&set, &config).unwrap();
        let mut batch = interp.batch_scratch(4);
        let mut scratch = interp.scratch();
        let deltas = [0.0, 0.3, 0.7, 1.0];
        let mut outs = vec![Vec::new(); 4];
        let mut one = Vec::new();
        for method in [
            InterpMethod::Linear,
            InterpMethod::Gradient,
            InterpMethod::Mms,
        ] {
            for refine in [0, 2] {
                let how = Interpolation::new(Some(method), Some(refine)).unwrap();
                interp
                    .frames_batch(1, 2, &deltas, how, &mut batch, &mut scratch, &mut outs)
                    .unwrap();
                for (d, o) in deltas.iter().zip(&outs) {
                    interp
                        .frame_refined(1, 2, *d, how, &mut scratch, &mut one)
                        .unwrap();
                    assert_eq!(o, &one, "{method:?} + {refine} at {d}");
                }
            }
        }
        // The ends are the poses themselves.
        interp
            .frames_batch(
                1,
                2,
                &deltas,
                Interpolation::from(InterpMethod::Mms),
                &mut batch,
                &mut scratch,
                &mut outs,
            )
            .unwrap();
        let err = outs[3]
            .iter()
            .zip(set.pose(2))
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "pose 2 off by {err}");
        assert!(matches!(
            interp.frames_batch(
                1,
                7,
                &[0.5],
                Interpolation::from(InterpMethod::Mms),
                &mut batch,
                &mut scratch,
                &mut outs
            ),
            Err(InterpError::NoSuchPose { pose: 7, .. })
        ));
    }

    #[test]
    fn a_frame_on_a_grid_node_is_the_frame_refined_on_its_own() {
        let (set, config) = session();
        let interp = Interpolator::new(&set, &config).unwrap();
        let mut scratch = interp.scratch();
        let how = Interpolation::new(None, Some(8)).unwrap();
        let (mut by_node, mut own) = (Vec::new(), Vec::new());
        for d in [1.0 / 6.0, 0.5, 5.0 / 6.0] {
            interp
                .frame_refined(1, 2, d, how, &mut scratch, &mut by_node)
                .unwrap();
            interp
                .frame(1, 2, d, how.method, &mut scratch, &mut own)
                .unwrap();
            let solved = own.clone();
            interp
                .refine(&[(1, 1.0 - d), (2, d)], 8, &mut scratch, &mut own)
                .unwrap();
            let moved = own
                .iter()
                .zip(&solved)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            let off = own
                .iter()
                .zip(&by_node)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            // The correction is kept in single precision, and the volume's Newton step
            // is taken once more (its residue is ~5·10⁻⁵ of the refinement's moves).
            assert!(
                moved > 0.0 && off <= 2e-4 * moved,
                "δ {d}: {off:e} of {moved:e}"
            );
        }
    }

    #[test]
    fn a_pair_and_its_reverse_share_their_nodes() {
        let (set, config) = session();
        let interp = Interpolator::new(&set, &config).unwrap();
        let mut scratch = interp.scratch();
        let how = Interpolation::new(None, Some(8)).unwrap();
        let (mut forth, mut back) = (Vec::new(), Vec::new());
        interp
            .frame_refined(1, 2, 0.3, how, &mut scratch, &mut forth)
            .unwrap();
        let built = interp.corrections.len();
        assert_eq!(built, 2, "δ = 0.3 lies between the nodes 1/6 and 1/3");
        interp
            .frame_refined(2, 1, 0.7, how, &mut scratch, &mut back)
            .unwrap();
        assert_eq!(
            interp.corrections.len(),
            built,
            "the reverse builds no node"
        );
        // The same frame up to the solve's rounding either way.
        let size = crate::math::Aabb::of(set.pose(1)).unwrap().diagonal();
        let off = forth
            .iter()
            .zip(&back)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(off <= 1e-9 * size, "{off:e} apart");
    }

    #[test]
    fn a_configuration_that_contradicts_itself_is_refused_with_the_reason() {
        let (set, good) = session();
        let refused = |edit: &dyn Fn(&mut PoseConfiguration), says: &str| {
            let mut c = good.clone();
            edit(&mut c);
            match Interpolator::new(&set, &c) {
                Err(e) => assert!(e.to_string().contains(says), "{e} lacks {says:?}"),
                Ok(_) => panic!("accepted a configuration that {says}"),
            }
        };
        let k = good.components as u32;
        refused(&|c| c.labels[0] = k, "triangle 0 has component");
        refused(
            &|c| c.parents[0] = Some(0),
            "which is not another component",
        );
        refused(
            &|c| c.transforms[1].pop().map(|_| ()).unwrap(),
            "pose 1 has",
        );
        refused(&|c| c.joint_centres[0][1] = f64::NAN, "non-finite");
        refused(
            &|c| c.labels.pop().map(|_| ()).unwrap(),
            "pose configuration is for",
        );
    }

    #[test]
    fn keyframes_are_equally_spaced_segments_of_pairwise_in_betweens() {
        let (set, config) = session();
        let it = Interpolator::new(&set, &config).unwrap();
        let mut s = it.scratch();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let m = InterpMethod::Mms;
        // Keys 0, 2, 1: δ = 0.25 is halfway from 0 to 2, δ = 0.5 is pose 2 itself.
        it.keyframe(&[0, 2, 1], 0.25, m, &mut s, &mut a).unwrap();
        it.frame(0, 2, 0.5, m, &mut s, &mut b).unwrap();
        assert_eq!(a, b);
        it.keyframe(&[0, 2, 1], 0.5, m, &mut s, &mut a).unwrap();
        let e = a
            .iter()
            .zip(set.pose(2))
            .map(|(p, q)| (p - q).norm())
            .fold(0.0, f64::max);
        assert!(e < 1e-6, "{e}");
        assert!(it.keyframe(&[1], 0.5, m, &mut s, &mut a).is_err());
        assert!(it.keyframe(&[0, 1], f64::NAN, m, &mut s, &mut a).is_err());
    }

    #[test]
    fn bad_weights_are_refused_and_heap_bytes_count_the_pose_data() {
        let (set, config) = session();
        let it = Interpolator::new(&set, &config).unwrap();
        let mut s = it.scratch();
        let mut out = Vec::new();
        let m = InterpMethod::Gradient;
        for (w, says) in [
            (vec![1.0, 0.0], "2 weights for 3 poses"),
            (vec![1.0, f64::INFINITY, 0.0], "finite"),
            (vec![1.0, -1.0, 0.0], "sum to zero"),
        ] {
            let e = it.blend(&w, m, &mut s, &mut out).unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
        }
        // Positions, detail (80 bytes) and polar rotations (32) of every triangle and pose.
        let nt = set.topology().triangles().len();
        let nv = set.pose(0).len();
        let floor = 3 * (nv * 24 + nt * (80 + 32));
        assert!(it.heap_bytes() > floor, "{} ≤ {floor}", it.heap_bytes());
    }
}
