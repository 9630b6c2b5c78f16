//! Frame responses: requests checked up front (so errors are 4xx before the first
//! byte), then each frame solved as a job on the solver pool and streamed when done.

use std::fmt::Write as _;
use std::sync::Arc;
use std::time::Instant;

use super::error::ServiceError;
use super::lane::{pool, Lane};
use super::limits::{too_large, Limits, DELTA_RANGE, WEIGHT_RANGE};
use super::metrics::Metrics;
use super::sessions::Prepared;
use crate::interp::{Cancel, FrameScratch, InterpError, InterpMethod, Interpolation};
use crate::math::Point;

/// The wire format of streamed frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameFormat {
    /// Per frame, little-endian: u32 index, f32 δ, u32 vertex count, count × 3 f32.
    F32,
    /// One JSON object per line: {"index", "delta", "positions": [x0, y0, z0, x1, …]}.
    Ndjson,
    /// One self-contained glb per frame, back to back (each glb header carries its
    /// length, so a reader splits them).
    Glb,
}

impl FrameFormat {
    pub fn parse(s: Option<&str>) -> Result<FrameFormat, ServiceError> {
        match s.unwrap_or("f32") {
            "f32" => Ok(FrameFormat::F32),
            "ndjson" => Ok(FrameFormat::Ndjson),
            "glb" => Ok(FrameFormat::Glb),
            other => Err(ServiceError::bad_request(format!(
                "format '{other}': expected f32, ndjson or glb"
            ))),
        }
    }

    /// File extension of an output in this format.
    pub fn ext(self) -> &'static str {
        match self {
            FrameFormat::F32 => "f32",
            FrameFormat::Ndjson => "ndjson",
            FrameFormat::Glb => "glb",
        }
    }

    pub fn content_type(self) -> &'static str {
        match self {
            FrameFormat::F32 => "application/octet-stream",
            FrameFormat::Ndjson => "application/x-ndjson",
            FrameFormat::Glb => "model/gltf-binary",
        }
    }
}

pub fn parse_method(s: Option<&str>) -> Result<InterpMethod, ServiceError> {
    s.unwrap_or("mms")
        .parse()
        .map_err(ServiceError::bad_request)
}

/// A request's `method` and `refine` (absent: mms with
/// [`Interpolation::DEFAULT_REFINE`] iterations).
pub fn parse_interpolation(
    method: Option<&str>,
    refine: Option<usize>,
) -> Result<Interpolation, ServiceError> {
    let method = parse_method(method)?;
    Interpolation::new(Some(method), refine).map_err(ServiceError::bad_request)
}

/// What to solve, one entry per frame.
#[derive(Clone, Debug)]
pub enum FramePlan {
    Pair {
        from: usize,
        to: usize,
        deltas: Vec<f64>,
    },
    Blend {
        weights: Vec<Vec<f64>>,
    },
}

impl FramePlan {
    pub fn len(&self) -> usize {
        match self {
            FramePlan::Pair { deltas, .. } => deltas.len(),
            FramePlan::Blend { weights } => weights.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks what needs no session: the frame count, δ and weight values.
    pub fn check_size(&self, max_frames: usize) -> Result<(), ServiceError> {
        if self.is_empty() {
            return Err(ServiceError::bad_request("no frames asked for"));
        }
        check_frame_count(self.len(), max_frames)?;
        let (lo, hi) = DELTA_RANGE;
        match self {
            FramePlan::Pair { deltas, .. } => {
                if let Some(d) = deltas.iter().find(|d| !d.is_finite()) {
                    return Err(ServiceError::bad_request(format!("δ = {d} is not finite")));
                }
                if let Some(d) = deltas.iter().find(|d| !(lo..=hi).contains(*d)) {
                    return Err(ServiceError::bad_request(format!(
                        "δ = {d}: expected a number from {lo} to {hi} (0 and 1 are the end poses; beyond them the motion is extrapolated)"
                    )));
                }
            }
            FramePlan::Blend { weights } => {
                let (lo, hi) = WEIGHT_RANGE;
                for (k, w) in weights.iter().enumerate() {
                    if w.iter().any(|x| !x.is_finite()) {
                        return Err(ServiceError::bad_request(format!(
                            "weight vector {k} has a weight that is not finite"
                        )));
                    }
                    let sum: f64 = w.iter().sum();
                    if sum.abs() < 1e-12 {
                        return Err(ServiceError::bad_request(format!(
                            "weight vector {k} sums to zero"
                        )));
                    }
                    if let Some(x) = w.iter().map(|x| x / sum).find(|x| !(lo..=hi).contains(x)) {
                        return Err(ServiceError::bad_request(format!(
                            "weight vector {k}: a weight is {x:.3} of the sum; expected {lo} to {hi} (weights are normalized to sum 1; negative ones extrapolate)"
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks the plan against a session of `poses` poses (the size included).
    pub fn check(&self, poses: usize, max_frames: usize) -> Result<(), ServiceError> {
        self.check_size(max_frames)?;
        match self {
            FramePlan::Pair { from, to, .. } => {
                for (name, p) in [("from", from), ("to", to)] {
                    if *p >= poses {
                        return Err(ServiceError::bad_request(format!(
                            "{name} = {p}: the session has poses 0..{}",
                            poses.saturating_sub(1)
                        )));
                    }
                }
            }
            FramePlan::Blend { weights } => {
                for (k, w) in weights.iter().enumerate() {
                    if w.len() != poses {
                        return Err(ServiceError::bad_request(format!(
                            "weight vector {k} has {} weights; the session has {poses} poses",
                            w.len()
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Bytes of the plan's frames in `format` over `vertices` uploaded vertices and
    /// `indices` indices (an estimate for ndjson: 16 characters a coordinate).
    pub fn bytes(&self, format: FrameFormat, vertices: usize, indices: usize) -> u64 {
        self.len() as u64 * frame_bytes(format, vertices, indices)
    }
}

/// Bytes of one frame in `format`.
pub fn frame_bytes(format: FrameFormat, vertices: usize, indices: usize) -> u64 {
    let (v, i) = (vertices as u64, indices as u64);
    match format {
        FrameFormat::F32 => 12 + 12 * v,
        FrameFormat::Ndjson => 64 + 48 * v,
        FrameFormat::Glb => 2048 + 24 * v + 4 * i,
    }
}

/// The δ of a frames request, given as exactly one of a count (evenly spaced from 0
/// to 1) or a list; the count is checked against the limit before the list is made.
/// (`GET …/frames` and a job's frames request both say it this way.)
pub fn pair_deltas(
    count: Option<usize>,
    deltas: Option<Vec<f64>>,
    max_frames: usize,
) -> Result<Vec<f64>, ServiceError> {
    match (count, deltas) {
        (Some(0), None) => Err(ServiceError::bad_request("count = 0: expected at least 1")),
        (Some(n), None) => {
            check_frame_count(n, max_frames)?;
            Ok(crate::interp::even_deltas(n))
        }
        (None, Some(d)) => Ok(d),
        _ => Err(ServiceError::bad_request(
            "give exactly one of 'count' (frames evenly spaced from 0 to 1) or 'deltas' (a list)",
        )),
    }
}

/// Refuses a frame count over the limit, before anything of that size is allocated.
pub fn check_frame_count(n: usize, max_frames: usize) -> Result<(), ServiceError> {
    if n > max_frames {
        return Err(too_large(
            format!("{n} frames asked for; at most {max_frames} per request"),
            "--max-frames",
        ));
    }
    Ok(())
}

/// A keyframe animation: keys (poses), frame count, method, frames per second.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AnimationPlan {
    #[serde(deserialize_with = "super::integral::list")]
    pub keys: Vec<usize>,
    #[serde(deserialize_with = "super::integral::one")]
    pub frames: usize,
    pub method: Option<String>,
    /// Refinement iterations per frame; absent or null: the default.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "super::integral::optional"
    )]
    pub refine: Option<usize>,
    /// Frames per second of the glb's timeline; absent or null: 24.
    pub fps: Option<f64>,
}

/// Most frames of one animation glb (it is built whole: a glb is one file).
pub const MAX_ANIMATION_FRAMES: usize = 2000;

impl AnimationPlan {
    /// Checks what needs no session; returns the method and refinement.
    pub fn check(&self, limits: &Limits) -> Result<Interpolation, ServiceError> {
        let method = parse_interpolation(self.method.as_deref(), self.refine)?;
        check_timing(&self.keys, self.frames, self.fps, limits)?;
        Ok(method)
    }

    /// Checks the keys against a session of `poses` poses and the glb's size against
    /// the budget (`vertices`, `indices` of the uploaded layout).
    pub fn check_session(
        &self,
        poses: usize,
        vertices: usize,
        indices: usize,
        limits: &Limits,
    ) -> Result<(), ServiceError> {
        check_keys(&self.keys, poses)?;
        limits.check_animation(self.frames, vertices, indices)
    }

    /// The animation glb (blocking work); `Cancelled` once `cancel` is raised.
    pub fn render(
        &self,
        p: &Prepared,
        how: Interpolation,
        metrics: &Metrics,
        cancel: &Cancel,
    ) -> Result<Vec<u8>, ServiceError> {
        with_scratch(p, cancel, |(scratch, welded)| {
            let mut frames = Vec::with_capacity(self.frames);
            for k in 0..self.frames {
                cancel.check().map_err(cancelled)?;
                let d = k as f64 / (self.frames - 1) as f64;
                p.interp
                    .keyframe_refined(&self.keys, d, how, scratch, welded)
                    .map_err(|e| interp_error(e, ServiceError::BadRequest))?;
                check_finite(welded)?;
                frames.push(p.set.uploaded_positions(welded));
            }
            metrics.frames_served.inc_by(self.frames as u64);
            Ok(p.output().glb_animation(&frames, self.fps.unwrap_or(24.0)))
        })
    }
}

/// Work stopped by its cancel token (nobody reads the answer).
pub fn cancelled(e: crate::interp::Cancelled) -> ServiceError {
    ServiceError::Cancelled(e.to_string())
}

/// An interpolation error after the checks: a cancellation, else `other` of its
/// message (the request's fault, or a bug).
fn interp_error(e: InterpError, other: impl FnOnce(String) -> ServiceError) -> ServiceError {
    match e {
        InterpError::Cancelled(c) => cancelled(c),
        e => other(e.to_string()),
    }
}

/// The timing of a key list (an animation's or a rig's): 2 to --max-keys keys over 2 to
/// [`MAX_ANIMATION_FRAMES`] frames at a positive frame rate (absent: 24).
fn check_timing(
    keys: &[usize],
    frames: usize,
    fps: Option<f64>,
    limits: &Limits,
) -> Result<(), ServiceError> {
    let fps = fps.unwrap_or(24.0);

    if !(fps.is_finite() && fps > 0.0) {
        return Err(ServiceError::bad_request(format!(
            "fps = {fps}: expected a positive number"
        )));
    }
    if !(2..=MAX_ANIMATION_FRAMES).contains(&frames) {
        return Err(ServiceError::bad_request(format!(
            "frames = {}: expected 2 to {MAX_ANIMATION_FRAMES}",
            frames
        )));
    }
    if keys.len() < 2 {
        return Err(ServiceError::bad_request("keys: give at least 2 poses"));
    }
    if keys.len() > limits.max_keys {
        return Err(too_large(
            format!(
                "{} keys; at most {} per animation",
                keys.len(),
                limits.max_keys
            ),
            "--max-keys",
        ));
    }
    Ok(())
}

/// Keys within a session of `poses` poses.
fn check_keys(keys: &[usize], poses: usize) -> Result<(), ServiceError> {
    match keys.iter().find(|&&k| k >= poses) {
        Some(k) => Err(ServiceError::bad_request(format!(
            "key {k}: the session has poses 0..{}",
            poses.saturating_sub(1)
        ))),
        None => Ok(()),
    }
}

/// A rig glb (`GET …/rig`, a job's `rig`): key poses, and the animation's length in
/// frames at `fps` (the keys spread evenly over it, as an animation's).
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RigPlan {
    #[serde(deserialize_with = "super::integral::list")]
    pub keys: Vec<usize>,
    #[serde(deserialize_with = "super::integral::one")]
    pub frames: usize,
    /// Frames per second; absent or null: 24.
    pub fps: Option<f64>,
}

impl RigPlan {
    /// Checks what needs no session (the keys and timing, as an animation's).
    pub fn check(&self, limits: &Limits) -> Result<(), ServiceError> {
        check_timing(&self.keys, self.frames, self.fps, limits)
    }

    pub fn check_session(&self, poses: usize) -> Result<(), ServiceError> {
        check_keys(&self.keys, poses)
    }

    /// Bytes of the glb at most: the mesh with four influences per vertex, a rotation
    /// and a translation per joint (at most one per triangle) and key, and the
    /// correctives (one per key and one between keys; position, normal and tangent
    /// deltas per vertex, a weight per target at every weights key).
    pub fn bytes(&self, vertices: usize, indices: usize) -> u64 {
        let (v, i, k) = (vertices as u64, indices as u64, self.keys.len() as u64);
        let targets = k.saturating_mul(2);
        let weight_keys = k.saturating_mul(crate::interp::IN_BETWEEN_STEPS as u64);
        v.saturating_mul(64)
            .saturating_add(i.saturating_mul(4))
            .saturating_add(k.saturating_mul(i / 3 + 1).saturating_mul(32))
            .saturating_add(targets.saturating_mul(v).saturating_mul(36))
            .saturating_add(targets.saturating_mul(weight_keys).saturating_mul(4))
    }

    /// The rig glb (blocking work: the skin is fitted to in-betweens); `Cancelled`
    /// within one fitting step of `cancel` being raised.
    pub fn render(&self, p: &Prepared, cancel: &Cancel) -> Result<Vec<u8>, ServiceError> {
        let seconds = (self.frames.max(2) - 1) as f64 / self.fps.unwrap_or(24.0);
        let skin = crate::interp::Skin::fit(&p.interp, &p.set, &p.config, cancel).map_err(|e| {
            interp_error(e, |m| {
                ServiceError::internal(format!("fitting the skin: {m}"))
            })
        })?;
        let anim = skin
            .animation(&p.interp, &p.set, &self.keys, seconds)
            .map_err(|e| ServiceError::bad_request(e.to_string()))?;
        Ok(p.output().glb_rig(&skin.welded(&anim)))
    }
}

/// Appends frame `index` in `format` to `buf`, from welded positions (written in the
/// uploaded vertex order).
pub fn encode(
    format: FrameFormat,
    prep: &Prepared,
    index: usize,
    delta: f64,
    welded: &[Point],
    buf: &mut Vec<u8>,
) {
    let order = &prep.set.weld_map().welded_of_uploaded;
    match format {
        FrameFormat::F32 => {
            // Sized once, then each vertex written in place (no growth checks per
            // coordinate: at 320K vertices this loop is the frame's whole encoding).
            let start = buf.len();
            buf.resize(start + 12 + order.len() * 12, 0);
            let (head, body) = buf[start..].split_at_mut(12);
            head[0..4].copy_from_slice(&(index as u32).to_le_bytes());
            head[4..8].copy_from_slice(&(delta as f32).to_le_bytes());
            head[8..12].copy_from_slice(&(order.len() as u32).to_le_bytes());
            for (out, &w) in body.chunks_exact_mut(12).zip(order) {
                let p = &welded[w as usize];
                out[0..4].copy_from_slice(&(p.x as f32).to_le_bytes());
                out[4..8].copy_from_slice(&(p.y as f32).to_le_bytes());
                out[8..12].copy_from_slice(&(p.z as f32).to_le_bytes());
            }
        }
        FrameFormat::Ndjson => {
            let mut s = String::with_capacity(40 + order.len() * 30);
            let _ = write!(s, "{{\"index\":{index},\"delta\":{delta},\"positions\":[");
            for (k, &w) in order.iter().enumerate() {
                let p = &welded[w as usize];
                let sep = if k == 0 { "" } else { "," };
                let _ = write!(s, "{sep}{},{},{}", p.x as f32, p.y as f32, p.z as f32);
            }
            s.push_str("]}\n");
            buf.extend_from_slice(s.as_bytes());
        }
        FrameFormat::Glb => buf.extend_from_slice(
            &prep
                .output()
                .glb_frame(&prep.set.uploaded_positions(welded)),
        ),
    }
}

/// How a request's solver jobs run: the pool they queue on and the token that stops
/// them (its client went away, its deadline passed, its session or job was deleted).
#[derive(Clone, Debug)]
pub struct Run {
    pub lane: Lane,
    pub cancel: Cancel,
}

impl Run {
    /// A run of `work` vertex-solves (its lane by size) stopped by `cancel`.
    pub fn new(work: u64, cancel: Cancel) -> Run {
        Run {
            lane: Lane::of(work),
            cancel,
        }
    }
}

/// `f` with a frame workspace whose refinements stop at `cancel`.
fn with_scratch<R>(
    prep: &Prepared,
    cancel: &Cancel,
    f: impl FnOnce(&mut (FrameScratch, Vec<Point>)) -> R,
) -> R {
    prep.with_scratch(|s| {
        s.0.set_cancel(cancel.clone());
        let r = f(s);
        s.0.set_cancel(Cancel::never());
        r
    })
}

/// Solves and encodes frame `k` of `plan` on the run's solver pool.
pub(crate) async fn solve_frame(
    prep: Arc<Prepared>,
    plan: Arc<FramePlan>,
    k: usize,
    how: Interpolation,
    format: FrameFormat,
    metrics: Arc<Metrics>,
    run: &Run,
) -> Result<Vec<u8>, ServiceError> {
    let cancel = run.cancel.clone();
    on_lane(run.lane, move || {
        cancel.check().map_err(cancelled)?;
        with_scratch(&prep, &cancel, |scratch| {
            let t = Instant::now();
            let mut welded = std::mem::take(&mut scratch.1);
            let (delta, solved) = match &*plan {
                FramePlan::Pair { from, to, deltas } => (
                    deltas[k],
                    prep.interp.frame_refined(
                        *from,
                        *to,
                        deltas[k],
                        how,
                        &mut scratch.0,
                        &mut welded,
                    ),
                ),
                FramePlan::Blend { weights } => (
                    0.0,
                    prep.interp
                        .blend_refined(&weights[k], how, &mut scratch.0, &mut welded),
                ),
            };
            let r = solved.map_err(solve_error).and_then(|()| {
                metrics.solve_seconds(t.elapsed().as_secs_f64());
                check_finite(&welded)?;
                let mut buf = Vec::new();
                encode(format, &prep, k, delta, &welded, &mut buf);
                Ok(buf)
            });
            scratch.1 = welded;
            r
        })
    })
    .await
}

/// A frame with a coordinate that is not a finite f32 is never sent (an input within
/// f32 can still be extrapolated past it).
fn check_finite(welded: &[Point]) -> Result<(), ServiceError> {
    let bad = welded
        .iter()
        .position(|p| p.iter().any(|c| !(*c as f32).is_finite()));
    match bad {
        Some(v) => Err(ServiceError::bad_input(format!(
            "vertex {v} of the frame is not a finite 32-bit number (the motion carries it past ±3.4e38)"
        ))),
        None => Ok(()),
    }
}

/// A solve's error after the request's checks: a cancellation, else a bug.
fn solve_error(e: InterpError) -> ServiceError {
    interp_error(e, ServiceError::Internal)
}

/// Frames of `plan` solved in one solver job where a batch serves them
/// ([`Prepared::batch_frames`]; pair plans): the lengths of the runs to cut a request's
/// frames into, else 1.
pub(crate) fn run_length(prep: &Prepared, plan: &FramePlan) -> usize {
    match plan {
        FramePlan::Pair { .. } => prep.batch_frames().unwrap_or(1),
        FramePlan::Blend { .. } => 1,
    }
}

/// Solves and encodes frames `ks` of `plan` (at most [`run_length`] of them): one
/// frame alone, several in one batch.
pub(crate) async fn solve_run(
    prep: Arc<Prepared>,
    plan: Arc<FramePlan>,
    ks: std::ops::Range<usize>,
    how: Interpolation,
    format: FrameFormat,
    metrics: Arc<Metrics>,
    run: &Run,
) -> Result<Vec<Vec<u8>>, ServiceError> {
    if ks.len() > 1 {
        solve_frames(prep, plan, ks, how, format, metrics, run).await
    } else {
        solve_frame(prep, plan, ks.start, how, format, metrics, run)
            .await
            .map(|b| vec![b])
    }
}

/// Solves and encodes frames `ks` of a pair plan on the run's pool in one batch
/// ([`Interpolator::frames_batch`]; at most [`Prepared::batch_frames`] of them).
async fn solve_frames(
    prep: Arc<Prepared>,
    plan: Arc<FramePlan>,
    ks: std::ops::Range<usize>,
    how: Interpolation,
    format: FrameFormat,
    metrics: Arc<Metrics>,
    run: &Run,
) -> Result<Vec<Vec<u8>>, ServiceError> {
    let cancel = run.cancel.clone();
    on_lane(run.lane, move || {
        cancel.check().map_err(cancelled)?;
        let FramePlan::Pair { from, to, deltas } = &*plan else {
            return Err(ServiceError::internal(
                "a blend plan is solved a frame at a time",
            ));
        };
        let ds = &deltas[ks.clone()];
        with_scratch(&prep, &cancel, |scratch| {
            prep.with_batch(|(batch, outs)| {
                let t = Instant::now();
                prep.interp
                    .frames_batch(*from, *to, ds, how, batch, &mut scratch.0, outs)
                    .map_err(solve_error)?;
                let each = t.elapsed().as_secs_f64() / ds.len().max(1) as f64;
                let mut bufs = Vec::with_capacity(ds.len());
                for ((k, &d), welded) in ks.clone().zip(ds).zip(outs.iter()) {
                    metrics.solve_seconds(each);
                    check_finite(welded)?;
                    let mut buf = Vec::new();
                    encode(format, &prep, k, d, welded, &mut buf);
                    bufs.push(buf);
                }
                Ok(bufs)
            })
        })
    })
    .await
}

/// Frames `range` of a plan solved ahead of their reader: runs of [`run_length`]
/// frames (the first alone when `first_alone`, so the first bytes come at one frame's
/// latency), as many in flight as the run's pool has threads, answered in order. While
/// the reader encodes, sends or writes one run, the next ones are being solved, and a
/// request alone on the service uses every solver thread. Each run is one solver job,
/// FIFO with every other request's on the pool, so a query arriving behind a stream
/// waits for one run at most. Dropping it leaves the runs in flight to the run's cancel
/// token (raised by the caller), which stops them before they start.
pub(crate) struct SolveAhead {
    prep: Arc<Prepared>,
    plan: Arc<FramePlan>,
    how: Interpolation,
    format: FrameFormat,
    metrics: Arc<Metrics>,
    run: Run,
    step: usize,
    next: usize,
    end: usize,
    first_alone: bool,
    in_flight:
        std::collections::VecDeque<tokio::task::JoinHandle<Result<Vec<Vec<u8>>, ServiceError>>>,
}

impl SolveAhead {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        prep: Arc<Prepared>,
        plan: Arc<FramePlan>,
        range: std::ops::Range<usize>,
        how: Interpolation,
        format: FrameFormat,
        metrics: Arc<Metrics>,
        run: Run,
        first_alone: bool,
    ) -> SolveAhead {
        SolveAhead {
            step: run_length(&prep, &plan),
            prep,
            plan,
            how,
            format,
            metrics,
            run,
            next: range.start,
            end: range.end,
            first_alone,
            in_flight: Default::default(),
        }
    }

    /// The next run's encoded frames, in order; `None` once all are answered.
    pub async fn next(&mut self) -> Option<Result<Vec<Vec<u8>>, ServiceError>> {
        self.fill();
        let job = self.in_flight.pop_front()?;
        let done = job
            .await
            .unwrap_or_else(|_| Err(ServiceError::internal("a frame solver task failed")));
        self.fill();
        Some(done)
    }

    fn fill(&mut self) {
        let depth = pool(self.run.lane).current_num_threads().max(1);
        while self.in_flight.len() < depth && self.next < self.end {
            let len = if self.first_alone { 1 } else { self.step };
            self.first_alone = false;
            let ks = self.next..(self.next + len).min(self.end);
            self.next = ks.end;
            let (prep, plan, metrics, run) = (
                self.prep.clone(),
                self.plan.clone(),
                self.metrics.clone(),
                self.run.clone(),
            );
            let (how, format) = (self.how, self.format);
            self.in_flight.push_back(tokio::spawn(async move {
                solve_run(prep, plan, ks, how, format, metrics, &run).await
            }));
        }
    }
}

/// Runs the blocking `f` (an animation, a rig) on `lane`'s pool and awaits it.
pub(crate) async fn on_lane<T: Send + 'static>(
    lane: Lane,
    f: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ServiceError> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    let queued = crate::service::lane::enter(lane);
    pool(lane).spawn(move || {
        let _ = tx.send(f());
        drop(queued);
    });
    rx.await
        .map_err(|_| ServiceError::internal("the solver dropped the work"))?
}
