//! The runner: one job at a time, taken by its lease and renewed while it works; each
//! request's output streamed to the store frame by frame; cancellation at the next
//! frame.

use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::{Job, JobRequest, JobStatus, Jobs, Lease, Planned};
use crate::interp::Interpolation;
use crate::mesh::export::AtomicFile;
use crate::service::frames::{self, AnimationPlan, FrameFormat, FramePlan};
use crate::service::id::Id;
use crate::service::sessions::now_ms;
use crate::service::sessions::Prepared;
use crate::service::storage::Status as SessionStatus;

impl Jobs {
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
                        let _ = tokio::time::timeout(IDLE_POLL, this.wake.notified()).await;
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

    fn fail(&self, job: &Job, why: String) {
        tracing::warn!(job = %job.id, error = %why, "job failed");
        self.update(job, |s| {
            s.status = JobStatus::Failed;
            s.error = Some(why);
            s.finished_ms = Some(now_ms());
        });
        self.release_lease(job);
    }

    /// Runs the job in its tracing span (entered per poll: a guard held across an
    /// `.await` would mark other tasks on this thread as inside the job).
    async fn run(&self, job: &Arc<Job>) {
        use tracing::Instrument;
        let span = tracing::info_span!("job", job = %job.id);
        self.run_in_span(job).instrument(span).await
    }

    async fn run_in_span(&self, job: &Arc<Job>) {
        self.update(job, |s| {
            s.status = JobStatus::Running;
            s.attempts += 1;
            s.started_ms.get_or_insert(now_ms());
        });
        match self.run_steps(job).await {
            Ok(frames) => {
                self.update(job, |s| {
                    s.status = JobStatus::Done;
                    s.finished_ms = Some(now_ms());
                });
                self.release_lease(job);
                tracing::info!(frames, "job done");
            }
            Err(Stopped::Cancelled) => self.finish_cancel(job),
            Err(Stopped::Failed(why)) => self.fail(job, why),
            Err(Stopped::LeaseLost) => tracing::warn!("lease lost; another runner has the job"),
        }
    }

    /// The session, then every request's output, then the result; the frames done.
    async fn run_steps(&self, job: &Arc<Job>) -> Result<usize, Stopped> {
        let prep = self.wait_for_session(job).await?;
        let mut progress = Progress {
            frames: 0,
            renewed: Instant::now(),
        };
        for (k, r) in job.spec.requests.iter().enumerate() {
            self.run_request(job, &prep, k, r, &mut progress).await?;
        }
        // The result: manifest + outputs in one tar, written atomically.
        let st = job.state.lock().expect("job state").clone();
        tokio::task::block_in_place(|| self.pack(job, &st))
            .map_err(|e| Stopped::Failed(format!("packing the result: {e}")))?;
        Ok(progress.frames)
    }

    /// The job's session once it is ready (a job may be submitted right after it).
    async fn wait_for_session(&self, job: &Job) -> Result<Arc<Prepared>, Stopped> {
        let Ok(session) = Id::parse(&job.spec.session) else {
            return Err(Stopped::Failed("bad session id".into()));
        };
        loop {
            if job.cancelled.load(Relaxed) {
                return Err(Stopped::Cancelled);
            }
            let s = self
                .sessions
                .get(session)
                .map_err(|_| Stopped::Failed(format!("session {session} no longer exists")))?;
            match s.status() {
                SessionStatus::Ready => {
                    return self
                        .sessions
                        .prepared(&s)
                        .await
                        .map_err(|e| Stopped::Failed(e.to_string()))
                }
                SessionStatus::Failed => {
                    return Err(Stopped::Failed(format!("session {session} failed")))
                }
                _ => {
                    let _ = self.renew_lease(job);
                    tokio::time::sleep(SESSION_POLL).await;
                }
            }
        }
    }

    /// Request `k`: skipped if an earlier attempt finished it (outputs are written
    /// atomically), else solved into its output file and published.
    async fn run_request(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        k: usize,
        r: &JobRequest,
        progress: &mut Progress,
    ) -> Result<(), Stopped> {
        let failed = |e: &dyn std::fmt::Display| Stopped::Failed(format!("request {k}: {e}"));
        let planned = r.plan(&self.limits.budget).map_err(|e| failed(&e))?;
        let name = planned.file_name(k);
        let output = format!("outputs/{name}");
        if self.store.exists(job.id, &output).unwrap_or(false) {
            progress.frames += planned.frames();
            self.record_output(job, progress.frames, &name);
            return Ok(());
        }
        // Each output is written to the store as it is solved: a job's memory does not
        // grow with its frame count.
        let mut file = self
            .store
            .create_file(job.id, &output)
            .map_err(|e| Stopped::Failed(e.to_string()))?;
        match planned {
            Planned::Frames(plan, method, format) => {
                plan.check(prep.interp.pose_count(), usize::MAX)
                    .map_err(|e| failed(&e))?;
                let solve = FrameSolve {
                    prep,
                    plan: Arc::new(plan),
                    method,
                    format,
                };
                self.write_frames(job, k, solve, &mut file, progress)
                    .await?;
            }
            Planned::Animation(a, method) => {
                progress.frames += self
                    .write_animation(job, prep, k, a, method, &mut file)
                    .await?;
            }
            Planned::Rig(rig) => {
                rig.check_session(prep.interp.pose_count())
                    .map_err(|e| failed(&e))?;
                let p = prep.clone();
                let glb = tokio::task::spawn_blocking(move || rig.render(&p))
                    .await
                    .map_err(|e| failed(&e))?
                    .map_err(|e| failed(&e))?;
                tokio::task::block_in_place(|| write_all(&mut file, &glb))?;
                progress.frames += 1;
            }
        }
        if job.cancelled.load(Relaxed) {
            return Err(Stopped::Cancelled);
        }
        // An object-store upload of megabytes must not hold up the async worker that
        // answers queries meanwhile.
        tokio::task::block_in_place(|| self.store.publish(job.id, &output, file))
            .map_err(|e| Stopped::Failed(e.to_string()))?;
        self.record_output(job, progress.frames, &name);
        Ok(())
    }

    /// Solves the frames of a plan one by one into `file`, renewing the lease and
    /// recording progress every third of it.
    async fn write_frames(
        &self,
        job: &Job,
        k: usize,
        solve: FrameSolve<'_>,
        file: &mut AtomicFile,
        progress: &mut Progress,
    ) -> Result<(), Stopped> {
        let renew_every = self.limits.lease / 3;
        let n = solve.plan.len();
        for f in 0..n {
            if job.cancelled.load(Relaxed) {
                return Err(Stopped::Cancelled);
            }
            let frame = frames::solve_frame(
                solve.prep.clone(),
                solve.plan.clone(),
                f,
                solve.method,
                solve.format,
                self.metrics.clone(),
            )
            .await
            .map_err(|e| Stopped::Failed(format!("request {k}: {e}")))?;
            tokio::task::block_in_place(|| write_all(file, &frame))?;
            progress.frames += 1;
            if progress.renewed.elapsed() >= renew_every {
                if !self.renew_lease(job) {
                    return Err(Stopped::LeaseLost);
                }
                progress.renewed = Instant::now();
                let d = progress.frames;
                self.update(job, |s| s.frames_done = d);
            }
        }
        self.metrics.frames_served.inc_by(n as u64);
        Ok(())
    }

    /// Renders an animation glb whole (its size was checked against
    /// --max-animation-mb) and writes it; its frame count.
    async fn write_animation(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        k: usize,
        a: AnimationPlan,
        method: Interpolation,
        file: &mut AtomicFile,
    ) -> Result<usize, Stopped> {
        let failed = |e: &dyn std::fmt::Display| Stopped::Failed(format!("request {k}: {e}"));
        let layout = prep.set.layout();
        let (poses, v, i) = (
            prep.interp.pose_count(),
            layout.vertex_count,
            layout.triangles.len() * 3,
        );
        a.check_session(poses, v, i, &self.limits.budget)
            .map_err(|e| failed(&e))?;
        let (p, metrics, j) = (prep.clone(), self.metrics.clone(), job.clone());
        let frames = a.frames;
        let glb = tokio::task::spawn_blocking(move || a.render(&p, method, &metrics, &j.cancelled))
            .await
            .map_err(|e| failed(&e))?
            .map_err(|e| failed(&e))?
            .ok_or(Stopped::Cancelled)?;
        tokio::task::block_in_place(|| write_all(file, &glb))?;
        Ok(frames)
    }

    /// Records a finished output and the frames done so far.
    fn record_output(&self, job: &Job, frames: usize, name: &str) {
        self.update(job, |s| {
            s.frames_done = frames;
            if !s.outputs.iter().any(|o| o == name) {
                s.outputs.push(name.to_string());
            }
        });
    }

    fn finish_cancel(&self, job: &Job) {
        self.release_lease(job);
        self.store.remove(job.id);
        tracing::info!(job = %job.id, "job cancelled");
    }
}

/// Why a run ended before its result.
enum Stopped {
    /// The job was deleted.
    Cancelled,
    Failed(String),
    /// Another runner took the lease (this one stalled past it).
    LeaseLost,
}

/// Frames done so far and when the lease was last renewed.
struct Progress {
    frames: usize,
    renewed: Instant,
}

/// What solving a frames request needs.
struct FrameSolve<'a> {
    prep: &'a Arc<Prepared>,
    plan: Arc<FramePlan>,
    method: Interpolation,
    format: FrameFormat,
}

/// How often an idle runner looks for jobs other replicas accepted (a job accepted here
/// wakes it at once).
const IDLE_POLL: Duration = Duration::from_millis(500);

/// How often a job waiting for its session looks again.
const SESSION_POLL: Duration = Duration::from_millis(100);

fn write_all(file: &mut AtomicFile, bytes: &[u8]) -> Result<(), Stopped> {
    std::io::Write::write_all(file, bytes).map_err(|e| Stopped::Failed(file.error(e).to_string()))
}
