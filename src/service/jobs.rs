//! Render-farm jobs: a batch of frame, blend and animation requests over a session,
//! run from a persistent queue in the store, outputs written to the store and packed
//! into one tar.
//!
//! ```text
//! jobs/{id}/job.json        the accepted spec (never rewritten)
//! jobs/{id}/state.json      status, progress, attempts, outputs (atomic rewrites)
//! jobs/{id}/lease           {"owner", "expires_ms"}: who runs it, until when
//! jobs/{id}/outputs/…       000-frames.f32, 001-animation.glb, … (each atomic)
//! jobs/{id}/result.tar      manifest.json + the outputs, when done
//! ```
//! Exactly once: a runner takes the lease by creating the file exclusively (an
//! expired lease is first renamed away, which only one taker can do), renews it while
//! working, and skips outputs an earlier attempt already finished; the `done`
//! transition happens once, by the lease holder.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use dashmap::DashMap;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::error::ServiceError;
use super::frames::{self, AnimationPlan, FrameFormat, FramePlan};
use super::id::Id;
use super::integral;
use super::limits::Limits;
use super::metrics::Metrics;
use super::sessions::{now_ms, Sessions};
use super::storage::{JobStore, SessionStats, Status as SessionStatus};
use crate::mesh::export::AtomicFile;

/// One request of a job.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum JobRequest {
    /// In-betweens of two poses (as `GET …/frames`).
    Frames {
        #[serde(deserialize_with = "integral::one")]
        from: usize,
        #[serde(deserialize_with = "integral::one")]
        to: usize,
        #[serde(default, deserialize_with = "integral::optional")]
        count: Option<usize>,
        deltas: Option<Vec<f64>>,
        method: Option<String>,
        format: Option<String>,
    },
    /// Blends, one weight vector per frame (as `POST …/blend`).
    Blend {
        weights: Vec<Vec<f64>>,
        method: Option<String>,
        format: Option<String>,
    },
    /// A keyframe animation glb (as `POST …/animation`).
    Animation(AnimationPlan),
}

/// What a client submits.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    pub session: String,
    pub requests: Vec<JobRequest>,
    /// POSTed a signed notice when the job ends (done or failed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub callback: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Done,
    Failed,
}

/// The persisted state of a job.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JobState {
    pub status: JobStatus,
    pub error: Option<String>,
    pub created_ms: u64,
    pub started_ms: Option<u64>,
    pub finished_ms: Option<u64>,
    /// Runs started (more than one after a restart or a lost lease).
    pub attempts: u32,
    pub frames_done: usize,
    pub frames_total: usize,
    /// Output file of each finished request, in request order.
    pub outputs: Vec<String>,
    /// Callback deliveries tried, and the status that ended them (2xx: delivered).
    #[serde(default)]
    pub callback_attempts: u32,
    #[serde(default)]
    pub callback_status: Option<u16>,
}

#[derive(Serialize, Deserialize)]
struct Lease {
    owner: String,
    expires_ms: u64,
}

/// A request, checked and ready to run.
enum Planned {
    Frames(FramePlan, crate::interp::InterpMethod, FrameFormat),
    Animation(AnimationPlan, crate::interp::InterpMethod),
}

impl JobRequest {
    /// Checks what needs no session (sizes before any allocation that depends on them)
    /// and plans the request.
    fn plan(&self, limits: &Limits) -> Result<Planned, ServiceError> {
        match self {
            JobRequest::Frames {
                from,
                to,
                count,
                deltas,
                method,
                format,
            } => {
                let deltas = match (count, deltas) {
                    (Some(n), None) if *n >= 1 => {
                        frames::check_frame_count(*n, limits.max_frames)?;
                        crate::interp::even_deltas(*n)
                    }
                    (None, Some(d)) => d.clone(),
                    _ => {
                        return Err(ServiceError::bad_request(
                            "a frames request needs exactly one of 'count' (≥ 1) or 'deltas'",
                        ))
                    }
                };
                Ok(Planned::Frames(
                    FramePlan::Pair {
                        from: *from,
                        to: *to,
                        deltas,
                    },
                    frames::parse_method(method.as_deref())?,
                    FrameFormat::parse(format.as_deref())?,
                ))
            }
            JobRequest::Blend {
                weights,
                method,
                format,
            } => Ok(Planned::Frames(
                FramePlan::Blend {
                    weights: weights.clone(),
                },
                frames::parse_method(method.as_deref())?,
                FrameFormat::parse(format.as_deref())?,
            )),
            JobRequest::Animation(a) => {
                let m = a.check(limits)?;
                Ok(Planned::Animation(a.clone(), m))
            }
        }
    }
}

impl Planned {
    fn frames(&self) -> usize {
        match self {
            Planned::Frames(p, ..) => p.len(),
            Planned::Animation(a, _) => a.frames,
        }
    }

    /// Bytes of the output over `vertices` uploaded vertices and `indices` indices.
    fn bytes(&self, vertices: usize, indices: usize) -> u64 {
        match self {
            Planned::Frames(p, _, f) => p.bytes(*f, vertices, indices),
            Planned::Animation(a, _) => super::limits::animation_bytes(a.frames, vertices, indices),
        }
    }

    fn file_name(&self, k: usize) -> String {
        match self {
            Planned::Frames(FramePlan::Pair { .. }, _, f) => format!("{k:03}-frames.{}", f.ext()),
            Planned::Frames(FramePlan::Blend { .. }, _, f) => format!("{k:03}-blend.{}", f.ext()),
            Planned::Animation(..) => format!("{k:03}-animation.glb"),
        }
    }
}

struct Job {
    id: Id,
    spec: JobSpec,
    state: Mutex<JobState>,
    cancelled: AtomicBool,
    /// This process holds its lease and runs it.
    running_here: AtomicBool,
}

impl Job {
    fn new(id: Id, spec: JobSpec, state: JobState) -> Job {
        Job {
            id,
            spec,
            state: Mutex::new(state),
            cancelled: AtomicBool::new(false),
            running_here: AtomicBool::new(false),
        }
    }
}

/// Limits and identity of the job runner.
#[derive(Clone, Debug)]
pub struct JobLimits {
    /// Jobs queued or running before submissions get 429.
    pub queue: usize,
    /// How long a lease lasts without renewal.
    pub lease: Duration,
    /// Request sizes and the disk budget of a job's outputs.
    pub budget: Limits,
}

pub struct Jobs {
    store: JobStore,
    map: DashMap<Id, Arc<Job>>,
    limits: JobLimits,
    /// This process's lease owner name (random per start).
    owner: String,
    wake: tokio::sync::Notify,
    sessions: Arc<Sessions>,
    metrics: Arc<Metrics>,
    fetch: Arc<super::fetch::FetchPolicy>,
    callback_secret: Option<String>,
    /// Jobs deleted here whose directory a runner has yet to remove.
    deleted: DashMap<Id, ()>,
}

impl Jobs {
    /// Loads the stored jobs: unfinished ones are queued again (they run to the end,
    /// skipping outputs already written).
    pub fn load(
        store: JobStore,
        limits: JobLimits,
        sessions: Arc<Sessions>,
        metrics: Arc<Metrics>,
        fetch: Arc<super::fetch::FetchPolicy>,
        callback_secret: Option<String>,
    ) -> Result<Arc<Jobs>, String> {
        store.clean_leftovers();
        let ids = store.ids().map_err(|e| e.to_string())?;
        let jobs = Jobs {
            store,
            map: DashMap::new(),
            limits,
            owner: Id::random().to_string(),
            wake: tokio::sync::Notify::new(),
            sessions,
            metrics,
            fetch,
            callback_secret,
            deleted: DashMap::new(),
        };
        for id in ids {
            let Some((spec, mut state)) = jobs.read(id) else {
                tracing::warn!(job = %id, store = %jobs.store.location(), "stored job unreadable; skipped");
                continue;
            };
            if state.status == JobStatus::Running {
                state.status = JobStatus::Queued;
            }
            jobs.map.insert(id, Arc::new(Job::new(id, spec, state)));
        }
        Ok(Arc::new(jobs))
    }

    /// Starts the runner (one job at a time; its frames use the solver pool), and
    /// delivers callbacks a stop interrupted.
    pub fn start(self: &Arc<Self>) {
        let undelivered: Vec<Arc<Job>> = self
            .map
            .iter()
            .filter(|e| {
                let s = e.value().state.lock().expect("job state");
                e.value().spec.callback.is_some()
                    && matches!(s.status, JobStatus::Done | JobStatus::Failed)
                    && !s.callback_status.is_some_and(|c| (200..300).contains(&c))
            })
            .map(|e| e.value().clone())
            .collect();
        for j in undelivered {
            self.spawn_callback(j);
        }
        let this = self.clone();
        tokio::spawn(async move {
            loop {
                match this.next_job() {
                    Some(job) => {
                        if this.take_lease(&job) {
                            // The store is the truth: another replica may have run it.
                            job.running_here.store(true, Relaxed);
                            this.refresh(&job, true);
                            let done = job
                                .state
                                .lock()
                                .map(|s| s.status == JobStatus::Done)
                                .unwrap_or(false);
                            if done {
                                this.release_lease(&job);
                            } else {
                                this.run(&job).await;
                                let ended = job
                                    .state
                                    .lock()
                                    .map(|s| {
                                        matches!(s.status, JobStatus::Done | JobStatus::Failed)
                                    })
                                    .unwrap_or(false);
                                if ended && !job.cancelled.load(Relaxed) {
                                    this.spawn_callback(job.clone());
                                }
                            }
                            job.running_here.store(false, Relaxed);
                        }
                    }
                    None => {
                        let _ =
                            tokio::time::timeout(Duration::from_millis(500), this.wake.notified())
                                .await;
                        // Jobs other replicas accepted (shared store).
                        let scan = this.clone();
                        let _ = tokio::task::spawn_blocking(move || scan.rescan()).await;
                    }
                }
                // Leases held elsewhere expire with time: look again soon.
                tokio::task::yield_now().await;
            }
        });
    }

    /// Reads a job from the store.
    fn read(&self, id: Id) -> Option<(JobSpec, JobState)> {
        Some((self.read_json(id, "job.json")?, self.read_state(id)?))
    }

    fn read_state(&self, id: Id) -> Option<JobState> {
        self.read_json(id, "state.json")
    }

    fn read_lease(&self, id: Id) -> Option<Lease> {
        self.read_json(id, "lease")
    }

    /// One of the job's JSON records (`None`: absent or unreadable).
    fn read_json<T: serde::de::DeserializeOwned>(&self, id: Id, name: &str) -> Option<T> {
        serde_json::from_slice(&self.store.read(id, name)?).ok()
    }

    /// Adds jobs found in the store that this process does not know yet.
    fn rescan(&self) {
        let Ok(ids) = self.store.ids() else {
            return;
        };
        for id in ids {
            if !self.map.contains_key(&id) && !self.deleted.contains_key(&id) {
                if let Some((spec, state)) = self.read(id) {
                    self.map.insert(id, Arc::new(Job::new(id, spec, state)));
                }
            }
        }
    }

    /// Replaces the in-memory state by the stored one — unless this process runs the
    /// job (`force`: the runner itself, when it starts). The check is made under the
    /// state lock: a query that read the store before the runner started must not put
    /// that older state back over the runner's (it once reverted a running job to
    /// `queued` with 0 attempts on disk).
    fn refresh(&self, job: &Job, force: bool) {
        // The replica running a job holds its state: nothing to read.
        if !force && job.running_here.load(Relaxed) {
            return;
        }
        if let Some(st) = self.read_state(job.id) {
            let mut cur = job.state.lock().expect("job state");
            // Again under the lock: the job may have started here meanwhile.
            if force || !job.running_here.load(Relaxed) {
                *cur = st;
            }
        }
    }

    /// The next job to run: queued, or running elsewhere under a lease that expired.
    fn next_job(&self) -> Option<Arc<Job>> {
        let now = now_ms();
        self.map
            .iter()
            .filter(|e| {
                let st = e.value().state.lock().expect("job state");
                st.status == JobStatus::Queued
                    || (st.status == JobStatus::Running && !e.value().running_here.load(Relaxed))
            })
            .filter(|e| !self.lease_held_elsewhere(e.value().id, now))
            .min_by_key(|e| e.value().state.lock().map(|s| s.created_ms).unwrap_or(0))
            .map(|e| e.value().clone())
    }

    fn lease_held_elsewhere(&self, id: Id, now: u64) -> bool {
        self.read_lease(id)
            .is_some_and(|l| l.owner != self.owner && l.expires_ms > now)
    }

    fn lease_bytes(&self) -> Vec<u8> {
        serde_json::to_vec(&Lease {
            owner: self.owner.clone(),
            expires_ms: now_ms() + self.limits.lease.as_millis() as u64,
        })
        .expect("a lease serializes")
    }

    /// Takes the job's lease: if there is none, or the current one expired (of two
    /// takers, one wins).
    fn take_lease(&self, job: &Job) -> bool {
        let now = now_ms();
        self.store
            .lease(job.id)
            .take(&self.lease_bytes(), |current| {
                serde_json::from_slice::<Lease>(current).map_or(true, |l| l.expires_ms <= now)
            })
    }

    fn renew_lease(&self, job: &Job) -> bool {
        self.store
            .lease(job.id)
            .renew(&self.lease_bytes(), |current| {
                serde_json::from_slice::<Lease>(current).is_ok_and(|l| l.owner == self.owner)
            })
    }

    fn release_lease(&self, job: &Job) {
        self.store.lease(job.id).release();
    }

    fn persist(&self, job: &Job) {
        let st = job.state.lock().expect("job state").clone();
        if job.cancelled.load(Relaxed) {
            return;
        }
        let bytes = serde_json::to_vec_pretty(&st).expect("a job state serializes");
        if let Err(e) = self.store.write(job.id, "state.json", &bytes) {
            tracing::error!(job = %job.id, error = %e, "cannot persist job state");
        }
    }

    fn update(&self, job: &Job, f: impl FnOnce(&mut JobState)) {
        f(&mut job.state.lock().expect("job state"));
        self.persist(job);
    }

    /// Checks a job's requests and that the queue has room for it; returns its frame
    /// count. (Made before a job's upload becomes a session, so a refused job leaves none.)
    pub fn check_requests(&self, requests: &[JobRequest]) -> Result<usize, ServiceError> {
        self.plan_requests(requests).map(|(total, _)| total)
    }

    /// [`Jobs::check_requests`], keeping the planned requests (sized once, reused by the
    /// output budget check).
    fn plan_requests(
        &self,
        requests: &[JobRequest],
    ) -> Result<(usize, Vec<Planned>), ServiceError> {
        if requests.is_empty() {
            return Err(ServiceError::bad_request(
                "a job needs at least one request",
            ));
        }
        let mut total = 0;
        let budget = &self.limits.budget;
        let mut planned = Vec::with_capacity(requests.len());
        for (k, r) in requests.iter().enumerate() {
            let p = r
                .plan(budget)
                .map_err(|e| e.context(format!("request {k}")))?;
            if let Planned::Frames(plan, ..) = &p {
                plan.check_size(budget.max_frames)
                    .map_err(|e| e.context(format!("request {k}")))?;
            }
            total += p.frames();
            planned.push(p);
        }
        let active = self
            .map
            .iter()
            .filter(|e| {
                matches!(
                    e.value().state.lock().map(|s| s.status),
                    Ok(JobStatus::Queued | JobStatus::Running)
                )
            })
            .count();
        if active >= self.limits.queue {
            return Err(ServiceError::Busy {
                message: format!(
                    "{active} jobs are queued or running (limit {}); retry later",
                    self.limits.queue
                ),
                retry_after: 10,
            });
        }
        Ok((total, planned))
    }

    /// Refuses a job whose outputs would not fit the disk budget, or with an animation
    /// over the memory budget of one glb (sized from the session's vertex count).
    fn check_output_size(
        &self,
        planned: &[Planned],
        stats: &SessionStats,
    ) -> Result<(), ServiceError> {
        let budget = &self.limits.budget;
        let (vertices, indices) = (stats.uploaded_vertices, stats.triangles * 3);
        let mut bytes = 0u64;
        for (k, p) in planned.iter().enumerate() {
            if let Planned::Animation(a, _) = p {
                budget
                    .check_animation(a.frames, vertices, indices)
                    .map_err(|e| e.context(format!("request {k}")))?;
            }
            bytes = bytes.saturating_add(p.bytes(vertices, indices));
        }
        if bytes > budget.max_job_bytes {
            return Err(super::limits::too_large(
                format!(
                    "the job's outputs would take {} MiB ({} vertices a frame); at most {} MiB",
                    bytes >> 20,
                    vertices,
                    budget.max_job_bytes >> 20
                ),
                "--max-job-mb",
            ));
        }
        Ok(())
    }

    /// Accepts a job: checked, stored whole, queued.
    pub fn submit(&self, spec: JobSpec) -> Result<Value, ServiceError> {
        let session = Id::parse(&spec.session).map_err(|e| ServiceError::BadId(e.to_string()))?;
        let s = self.sessions.get(session)?;
        if s.status() == SessionStatus::Failed {
            return Err(ServiceError::SessionFailed(format!(
                "session {session} failed; it cannot serve a job"
            )));
        }
        let (total, planned) = self.plan_requests(&spec.requests)?;
        self.check_output_size(&planned, &s.meta().stats)?;
        let id = Id::random();
        let state = JobState {
            status: JobStatus::Queued,
            error: None,
            created_ms: now_ms(),
            started_ms: None,
            finished_ms: None,
            attempts: 0,
            frames_done: 0,
            frames_total: total,
            outputs: Vec::new(),
            callback_attempts: 0,
            callback_status: None,
        };
        let stored = self.store.create(
            id,
            &serde_json::to_vec_pretty(&spec).expect("spec"),
            &serde_json::to_vec_pretty(&state).expect("state"),
        );
        if let Err(e) = stored {
            return Err(ServiceError::internal(format!("cannot store the job: {e}")));
        }
        let job = Arc::new(Job::new(id, spec, state));
        self.map.insert(id, job.clone());
        self.wake.notify_one();
        tracing::info!(job = %id, session = %session, frames = total, "job accepted");
        Ok(self.view(&job))
    }

    /// A callback URL given with a job: needs the secret and the fetch rules' blessing.
    pub async fn check_callback(&self, url: &str) -> Result<(), ServiceError> {
        if self.callback_secret.is_none() {
            return Err(ServiceError::bad_request(
                "callbacks need the server to have a --callback-secret (they are signed)",
            ));
        }
        self.fetch.allowed(url).await
    }

    /// POSTs the job's end notice, signed, retrying with backoff (0.5 s doubling, 6 tries).
    fn spawn_callback(self: &Arc<Self>, job: Arc<Job>) {
        let (Some(url), Some(secret)) = (job.spec.callback.clone(), self.callback_secret.clone())
        else {
            return;
        };
        let this = self.clone();
        tokio::spawn(async move {
            let body = {
                let s = job.state.lock().expect("job state").clone();
                serde_json::to_vec(&json!({
                    "job": job.id.to_string(),
                    "session": job.spec.session,
                    "status": s.status,
                    "error": s.error,
                    "outputs": s.outputs,
                    "result": (s.status == JobStatus::Done).then(|| format!("/v1/jobs/{}/result", job.id)),
                    "finished_ms": s.finished_ms,
                }))
                .expect("a notice serializes")
            };
            let signature = {
                use hmac::Mac;
                let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes())
                    .expect("HMAC takes any key length");
                mac.update(&body);
                format!("sha256={}", hex::encode(mac.finalize().into_bytes()))
            };
            let mut wait = Duration::from_millis(500);
            for attempt in 1..=6u32 {
                let status = this
                    .fetch
                    .post(
                        &url,
                        body.clone(),
                        &[("x-shapeshift-signature", signature.clone())],
                    )
                    .await;
                let code = status.as_ref().ok().copied();
                this.update(&job, |s| {
                    s.callback_attempts = attempt;
                    s.callback_status = code;
                });
                match status {
                    Ok(c) if (200..300).contains(&c) => {
                        tracing::info!(job = %job.id, attempt, "callback delivered");
                        return;
                    }
                    Ok(c) => tracing::warn!(job = %job.id, attempt, status = c, "callback refused"),
                    Err(e) => tracing::warn!(job = %job.id, attempt, error = %e, "callback failed"),
                }
                tokio::time::sleep(wait).await;
                wait *= 2;
            }
        });
    }

    fn fail(&self, job: &Job, why: String) {
        tracing::warn!(job = %job.id, error = %why, "job failed");
        self.update(job, |s| {
            s.status = JobStatus::Failed;
            s.error = Some(why);
            s.finished_ms = Some(now_ms());
        });
        self.release_lease(job);
    }

    async fn run(&self, job: &Arc<Job>) {
        let span = tracing::info_span!("job", job = %job.id);
        let _e = span.enter();
        self.update(job, |s| {
            s.status = JobStatus::Running;
            s.attempts += 1;
            s.started_ms.get_or_insert(now_ms());
        });
        let Ok(session) = Id::parse(&job.spec.session) else {
            return self.fail(job, "bad session id".into());
        };
        // Wait for the session to be ready (jobs may be submitted right after it).
        let prep = loop {
            if job.cancelled.load(Relaxed) {
                return self.finish_cancel(job);
            }
            let s = match self.sessions.get(session) {
                Ok(s) => s,
                Err(_) => return self.fail(job, format!("session {session} no longer exists")),
            };
            match s.status() {
                SessionStatus::Ready => match self.sessions.prepared(&s).await {
                    Ok(p) => break p,
                    Err(e) => return self.fail(job, e.to_string()),
                },
                SessionStatus::Failed => {
                    return self.fail(job, format!("session {session} failed"))
                }
                _ => {
                    let _ = self.renew_lease(job);
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        };
        let mut done_frames = 0;
        let mut last_renew = std::time::Instant::now();
        let renew_every = self.limits.lease / 3;
        for (k, r) in job.spec.requests.iter().enumerate() {
            let planned = match r.plan(&self.limits.budget) {
                Ok(p) => p,
                Err(e) => return self.fail(job, format!("request {k}: {}", e)),
            };
            let name = planned.file_name(k);
            let output = format!("outputs/{name}");
            if self.store.exists(job.id, &output).unwrap_or(false) {
                // Finished by an earlier attempt (outputs are written atomically).
                done_frames += planned.frames();
                self.update(job, |s| {
                    s.frames_done = done_frames;
                    if !s.outputs.contains(&name) {
                        s.outputs.push(name.clone());
                    }
                });
                continue;
            }
            // Each output is written to the store as it is solved: a job's memory does
            // not grow with its frame count.
            let mut file = match self.store.create_file(job.id, &output) {
                Ok(f) => f,
                Err(e) => return self.fail(job, e.to_string()),
            };
            let write = |file: &mut AtomicFile, bytes: &[u8]| {
                std::io::Write::write_all(file, bytes).map_err(|e| file.error(e).to_string())
            };
            match planned {
                Planned::Frames(plan, method, format) => {
                    if let Err(e) = plan.check(prep.interp.pose_count(), usize::MAX) {
                        return self.fail(job, format!("request {k}: {}", e));
                    }
                    let n = plan.len();
                    let plan = Arc::new(plan);
                    for f in 0..n {
                        if job.cancelled.load(Relaxed) {
                            return self.finish_cancel(job);
                        }
                        let frame = frames::solve_frame(
                            prep.clone(),
                            plan.clone(),
                            f,
                            method,
                            format,
                            self.metrics.clone(),
                        )
                        .await;
                        let written = frame
                            .map_err(|e| format!("request {k}: {e}"))
                            .and_then(|b| tokio::task::block_in_place(|| write(&mut file, &b)));
                        if let Err(e) = written {
                            return self.fail(job, e);
                        }
                        done_frames += 1;
                        if last_renew.elapsed() >= renew_every {
                            if !self.renew_lease(job) {
                                tracing::warn!("lease lost; another runner has the job");
                                return;
                            }
                            last_renew = std::time::Instant::now();
                            let d = done_frames;
                            self.update(job, |s| s.frames_done = d);
                        }
                    }
                    self.metrics.frames_served.fetch_add(n as u64, Relaxed);
                }
                Planned::Animation(a, method) => {
                    let layout = prep.set.layout();
                    let (poses, v, i) = (
                        prep.interp.pose_count(),
                        layout.vertex_count,
                        layout.triangles.len() * 3,
                    );
                    if let Err(e) = a.check_session(poses, v, i, &self.limits.budget) {
                        return self.fail(job, format!("request {k}: {}", e));
                    }
                    let (p, metrics) = (prep.clone(), self.metrics.clone());
                    let frames = a.frames;
                    // The glb is built whole (its size is checked against
                    // --max-animation-mb), then written.
                    let j = job.clone();
                    let glb = tokio::task::spawn_blocking(move || {
                        a.render(&p, method, &metrics, &j.cancelled)
                    })
                    .await;
                    let written = match glb {
                        Ok(Ok(None)) => return self.finish_cancel(job),
                        Ok(Ok(Some(b))) => tokio::task::block_in_place(|| write(&mut file, &b)),
                        Ok(Err(e)) => Err(format!("request {k}: {}", e)),
                        Err(e) => Err(format!("request {k}: {e}")),
                    };
                    if let Err(e) = written {
                        return self.fail(job, e);
                    }
                    done_frames += frames;
                }
            }
            if job.cancelled.load(Relaxed) {
                return self.finish_cancel(job);
            }
            // An object-store upload of megabytes must not hold up the async worker
            // that answers queries meanwhile.
            let published =
                tokio::task::block_in_place(|| self.store.publish(job.id, &output, file));
            if let Err(e) = published {
                return self.fail(job, e.to_string());
            }
            let d = done_frames;
            self.update(job, |s| {
                s.frames_done = d;
                if !s.outputs.contains(&name) {
                    s.outputs.push(name.clone());
                }
            });
        }
        // The result: manifest + outputs in one tar, written atomically.
        let st = job.state.lock().expect("job state").clone();
        match tokio::task::block_in_place(|| self.pack(job, &st)) {
            Ok(()) => {}
            Err(e) => return self.fail(job, format!("packing the result: {e}")),
        }
        self.update(job, |s| {
            s.status = JobStatus::Done;
            s.finished_ms = Some(now_ms());
        });
        self.release_lease(job);
        tracing::info!(frames = done_frames, "job done");
    }

    /// Packs manifest and outputs into `result.tar`, streamed file to file.
    fn pack(&self, job: &Job, st: &JobState) -> Result<(), String> {
        let manifest = serde_json::to_vec_pretty(&json!({
            "job": job.id.to_string(),
            "session": job.spec.session,
            "requests": job.spec.requests,
            "outputs": st.outputs,
        }))
        .expect("a manifest serializes");
        let file = self
            .store
            .create_file(job.id, "result.tar")
            .map_err(|e| e.to_string())?;
        let mut b = tar::Builder::new(file);
        append_file(
            &mut b,
            "manifest.json",
            manifest.len() as u64,
            &manifest[..],
        )?;
        for name in &st.outputs {
            let f = self
                .store
                .open_file(job.id, &format!("outputs/{name}"))
                .map_err(|e| e.to_string())?;
            let len = f.metadata().map_err(|e| e.to_string())?.len();
            append_file(&mut b, name, len, f)?;
        }
        let file = b.into_inner().map_err(|e| e.to_string())?;
        self.store
            .publish(job.id, "result.tar", file)
            .map_err(|e| e.to_string())?;
        self.store.drop_local_outputs(job.id);
        Ok(())
    }

    fn finish_cancel(&self, job: &Job) {
        self.release_lease(job);
        self.store.remove(job.id);
        tracing::info!(job = %job.id, "job cancelled");
    }

    /// The job, from memory or else from the store (another replica's); its state is
    /// read from the store unless this process runs it.
    fn find(&self, id: Id) -> Result<Arc<Job>, ServiceError> {
        if self.deleted.contains_key(&id) {
            return Err(ServiceError::not_found(format!("no job {id}")));
        }
        if let Some(j) = self.map.get(&id).map(|e| e.value().clone()) {
            self.refresh(&j, false);
            return Ok(j);
        }
        let (spec, state) = self
            .read(id)
            .ok_or_else(|| ServiceError::not_found(format!("no job {id}")))?;
        Ok(self
            .map
            .entry(id)
            .or_insert_with(|| Arc::new(Job::new(id, spec, state)))
            .value()
            .clone())
    }

    pub fn get(&self, id: Id) -> Result<Value, ServiceError> {
        let j = self.find(id)?;
        Ok(self.view(&j))
    }

    pub fn list(&self) -> Value {
        let mut all: Vec<Arc<Job>> = self.map.iter().map(|e| e.value().clone()).collect();
        all.sort_by_key(|j| j.state.lock().map(|s| s.created_ms).unwrap_or(0));
        json!({"jobs": all.iter().map(|j| self.view(j)).collect::<Vec<_>>()})
    }

    /// The result tar's path, once the job is done (409 before).
    pub fn result_path(&self, id: Id) -> Result<PathBuf, ServiceError> {
        let j = self.find(id)?;
        let st = j.state.lock().expect("job state").status;
        if st != JobStatus::Done {
            return Err(ServiceError::NotDone(
                format!("job {id} is {st:?}, not done").to_lowercase(),
            ));
        }
        self.store
            .result_file(id)
            .map_err(|e| ServiceError::internal(format!("result of job {id}: {e}")))
    }

    /// Cancels (if unfinished) and removes a job from memory and disk.
    pub fn delete(&self, id: Id) -> Result<(), ServiceError> {
        let j = self.find(id)?;
        self.deleted.insert(id, ());
        self.map.remove(&id);
        j.cancelled.store(true, Relaxed);
        // A job this process runs is removed by its runner when it sees the flag (a
        // job another replica runs fails there once its directory is gone).
        if !j.running_here.load(Relaxed) {
            self.store.remove(id);
        }
        Ok(())
    }

    /// Jobs by state, for /metrics.
    pub fn counts(&self) -> [(&'static str, usize); 4] {
        let mut c = [0usize; 4];
        for e in self.map.iter() {
            if let Ok(s) = e.value().state.lock() {
                c[s.status as usize] += 1;
            }
        }
        [
            ("queued", c[0]),
            ("running", c[1]),
            ("done", c[2]),
            ("failed", c[3]),
        ]
    }

    /// This replica's lease owner name (also in `/healthz`).
    pub fn owner(&self) -> &str {
        &self.owner
    }

    fn view(&self, j: &Job) -> Value {
        let s = j.state.lock().expect("job state").clone();
        // Only a running job has a runner; this replica knows when it is the one.
        let runner = if j.running_here.load(Relaxed) {
            Some(self.owner.clone())
        } else if s.status == JobStatus::Running {
            self.read_lease(j.id)
                .filter(|l| l.expires_ms > now_ms())
                .map(|l| l.owner)
        } else {
            None
        };
        json!({
            "id": j.id.to_string(),
            "session": j.spec.session,
            "status": s.status,
            "error": s.error,
            "progress": {
                "frames_done": s.frames_done,
                "frames_total": s.frames_total,
                "fraction": if s.frames_total == 0 { 1.0 } else { s.frames_done as f64 / s.frames_total as f64 },
            },
            "requests": j.spec.requests.len(),
            "outputs": s.outputs,
            "attempts": s.attempts,
            "runner": runner,
            "callback": j.spec.callback.as_ref().map(|u| json!({"url": u, "attempts": s.callback_attempts, "status": s.callback_status})),
            "created_ms": s.created_ms,
            "started_ms": s.started_ms,
            "finished_ms": s.finished_ms,
            "result": (s.status == JobStatus::Done).then(|| format!("/v1/jobs/{}/result", j.id)),
        })
    }
}

/// One file of the result tar (mode 644, stamped now), `len` bytes from `data`.
fn append_file(
    b: &mut tar::Builder<AtomicFile>,
    name: &str,
    len: u64,
    data: impl std::io::Read,
) -> Result<(), String> {
    let mut h = tar::Header::new_gnu();
    h.set_size(len);
    h.set_mode(0o644);
    h.set_mtime(now_ms() / 1000);
    h.set_cksum();
    b.append_data(&mut h, name, data)
        .map_err(|e| format!("result.tar: {name}: {e}"))
}
