//! The runner: one job at a time, taken by its lease and renewed while it works; each
//! request's output streamed to the store frame by frame; cancellation at the next
//! frame.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::chunks::{Chunk, Work};
use super::{Job, JobStatus, Jobs, Lease, Planned};
use crate::interp::Interpolation;
use crate::mesh::export::AtomicFile;
use crate::service::frames::{self, AnimationPlan, FrameFormat, FramePlan};
use crate::service::id::Id;
use crate::service::sessions::now_ms;
use crate::service::sessions::Prepared;
use crate::service::storage::{Lease as StoreLease, Status as SessionStatus};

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
                if this.stopping.load(Relaxed) {
                    return;
                }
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
                    None => match this.next_helpable() {
                        Some(job) => this.help(&job).await,
                        None => {
                            let _ = tokio::time::timeout(IDLE_POLL, this.wake.notified()).await;
                            // Jobs other replicas accepted (shared store).
                            let scan = this.clone();
                            let _ = tokio::task::spawn_blocking(move || scan.rescan()).await;
                        }
                    },
                }
                // Leases held elsewhere expire with time: look again soon.
                tokio::task::yield_now().await;
            }
        });
    }

    /// The next job to run: queued, or running elsewhere under a lease that expired.
    fn next_job(&self) -> Option<Arc<Job>> {
        let now = now_ms();
        self.oldest(|j, st| {
            (st == JobStatus::Queued || (st == JobStatus::Running && !j.running_here.load(Relaxed)))
                && !self.lease_held_elsewhere(j.id, now)
        })
    }

    /// A job another replica runs that this one has not helped with yet.
    fn next_helpable(&self) -> Option<Arc<Job>> {
        let now = now_ms();
        self.oldest(|j, st| {
            matches!(st, JobStatus::Queued | JobStatus::Running)
                && !j.running_here.load(Relaxed)
                && !j.helped.load(Relaxed)
                && self.lease_held_elsewhere(j.id, now)
        })
    }

    /// The oldest job (by creation) that `pick` takes, given it and its status.
    fn oldest(&self, pick: impl Fn(&Job, JobStatus) -> bool) -> Option<Arc<Job>> {
        self.map
            .iter()
            .filter_map(|e| {
                let (status, created) = {
                    let st = e.value().state.lock().expect("job state");
                    (st.status, st.created_ms)
                };
                pick(e.value(), status).then(|| (created, e.value().clone()))
            })
            .min_by_key(|(created, _)| *created)
            .map(|(_, j)| j)
    }

    /// Lends this idle replica to a job another replica runs: solves the chunks nobody
    /// holds, from the last one back (the runner goes from the first), until none is
    /// left or a job of its own turns up. The runner alone records the job's state and
    /// packs its result.
    async fn help(&self, job: &Arc<Job>) {
        use tracing::Instrument;
        let span = tracing::info_span!("job", job = %job.id, role = "helper");
        let r = self.help_steps(job).instrument(span).await;
        // Deleted meanwhile (its state goes first): what this helper's chunk may have
        // put back in the store goes too.
        if matches!(self.store.exists(job.id, "state.json"), Ok(false)) {
            self.store.remove(job.id);
        }
        // Once is enough, unless the session was not ready here yet: then look again
        // later.
        if matches!(r, Ok(None)) {
            return tokio::time::sleep(IDLE_POLL).await;
        }
        job.helped.store(true, Relaxed);
        match r {
            Ok(frames) => tracing::info!(job = %job.id, frames, "helped with the job"),
            Err(Stopped::Failed(why)) => {
                tracing::warn!(job = %job.id, error = %why, "cannot help with the job")
            }
            Err(_) => {}
        }
    }

    /// The frames this helper solved (`None`: the job's session is not ready here).
    async fn help_steps(&self, job: &Arc<Job>) -> Result<Option<usize>, Stopped> {
        self.refresh(job, false);
        if job.state.lock().expect("job state").status != JobStatus::Running {
            return Ok(None);
        }
        let Ok(session) = Id::parse(&job.spec.session) else {
            return Err(Stopped::Failed("bad session id".into()));
        };
        let s = self
            .sessions
            .get(session)
            .map_err(|e| Stopped::Failed(e.to_string()))?;
        if s.status() != SessionStatus::Ready {
            return Ok(None);
        }
        let prep = self
            .sessions
            .prepared(&s)
            .await
            .map_err(|e| Stopped::Failed(e.to_string()))?;
        let planned = self.plan_checked(job, &prep)?;
        let work = Work::of(&planned);
        // One pass per solver thread.
        let stop = AtomicBool::new(false);
        let passes = crate::service::lane::solvers()
            .current_num_threads()
            .min(work.chunks.len());
        let passes = (0..passes.max(1)).map(|_| self.help_with(job, &prep, &planned, &work, &stop));
        let mut solved = 0;
        for r in futures_util::future::join_all(passes).await {
            solved += r?;
        }
        Ok(Some(solved))
    }

    /// A helper's pass: the chunks nobody holds, from the last back, until the job
    /// leaves `running`, `stop` is set, or this replica has a job of its own to run.
    /// The frames it solved.
    async fn help_with(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        planned: &[Planned],
        work: &Work,
        stop: &AtomicBool,
    ) -> Result<usize, Stopped> {
        let mut progress = Progress::new(Role::Helper);
        let mut solved = 0;
        for c in work.chunks.iter().rev() {
            let own_work = || self.next_job().is_some();
            if job.cancelled.load(Relaxed)
                || stop.load(Relaxed)
                || own_work()
                || !self.still_running(job, Role::Helper)
            {
                break;
            }
            if self.run_chunk(job, prep, planned, c, &mut progress).await? == ChunkRun::Solved {
                solved += c.frames.len();
            }
        }
        Ok(solved)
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
        self.take(&self.store.lease(job.id))
    }

    fn renew_lease(&self, job: &Job) -> bool {
        self.renew(&self.store.lease(job.id))
    }

    fn release_lease(&self, job: &Job) {
        self.store.lease(job.id).release();
    }

    /// Takes a chunk's lease: if there is none, or the current one expired.
    fn take_chunk(&self, job: &Job, c: &Chunk) -> bool {
        self.take(&self.store.lease_at(job.id, &c.lease))
    }

    fn renew_chunk(&self, job: &Job, c: &Chunk) -> bool {
        self.renew(&self.store.lease_at(job.id, &c.lease))
    }

    /// Takes a lease record for this replica if it is free or expired.
    fn take(&self, place: &StoreLease<'_>) -> bool {
        let now = now_ms();
        place.take(&self.lease_bytes(), |current| {
            serde_json::from_slice::<Lease>(current).map_or(true, |l| l.expires_ms <= now)
        })
    }

    /// Renews a lease record this replica holds.
    fn renew(&self, place: &StoreLease<'_>) -> bool {
        place.renew(&self.lease_bytes(), |current| {
            serde_json::from_slice::<Lease>(current).is_ok_and(|l| l.owner == self.owner)
        })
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
    async fn run(self: &Arc<Self>, job: &Arc<Job>) {
        use tracing::Instrument;
        let span = tracing::info_span!("job", job = %job.id);
        // The job's lease is renewed beside the run, every third of its term, so that
        // no long step (an animation rendered whole, the result packed) lets it expire
        // under a live runner: a second runner would then pack beside the first, and
        // the first's clean-up would take the parts from under it.
        job.lease_lost.store(false, Relaxed);
        let keeper = {
            let (this, job) = (self.clone(), job.clone());
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(this.limits.lease / 3).await;
                    if !this.renew_lease(&job) {
                        job.lease_lost.store(true, Relaxed);
                        return;
                    }
                }
            })
        };
        self.run_in_span(job).instrument(span).await;
        keeper.abort();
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
            Err(Stopped::Cancelled) if job.cancelled.load(Relaxed) => self.finish_cancel(job),
            // Shutting down: another replica (or this one restarted) takes it over.
            Err(Stopped::Cancelled) => {
                self.release_lease(job);
                tracing::info!("job released at shutdown");
            }
            Err(Stopped::Failed(why)) => self.fail(job, why),
            Err(Stopped::LeaseLost | Stopped::ChunkLost) => {
                tracing::warn!("lease lost; another runner has the job")
            }
        }
    }

    /// The session; then every chunk no other replica holds, in order; then the chunks
    /// others hold, as their parts appear (or their leases expire, and this replica
    /// solves them); then the result. Returns the frames done.
    async fn run_steps(&self, job: &Arc<Job>) -> Result<usize, Stopped> {
        let prep = self.wait_for_session(job).await?;
        let planned = self.plan_checked(job, &prep)?;
        let work = Work::of(&planned);
        // This replica's other solver threads help too (from the last chunk back), so a
        // job keeps every core busy, as a replica elsewhere would.
        let extra = crate::service::lane::solvers()
            .current_num_threads()
            .saturating_sub(1);
        let extra = extra.min(work.chunks.len().saturating_sub(1));
        let stop = AtomicBool::new(false);
        let runner = async {
            let r = self.run_chunks(job, &prep, &planned, &work).await;
            stop.store(true, Relaxed);
            r
        };
        let helpers = (0..extra).map(|_| self.help_with(job, &prep, &planned, &work, &stop));
        let (frames, helped) =
            futures_util::future::join(runner, futures_util::future::join_all(helpers)).await;
        let frames = frames?;
        for h in helped {
            if let Err(Stopped::Failed(why)) = h {
                // The runner solved the chunk itself (or failed on it), after the helper
                // released it.
                tracing::warn!(error = %why, "a local helper stopped");
            }
        }
        // The result: manifest + outputs in one tar, written atomically.
        let st = job.state.lock().expect("job state").clone();
        tokio::task::block_in_place(|| self.pack(job, &st, &work))
            .map_err(|e| Stopped::Failed(format!("packing the result: {e}")))?;
        Ok(frames)
    }

    /// The runner's pass: every chunk nobody holds, in order; then the chunks others
    /// hold, as their files appear (or their leases expire: then it solves them). The
    /// frames done.
    async fn run_chunks(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        planned: &[Planned],
        work: &Work,
    ) -> Result<usize, Stopped> {
        let mut progress = Progress::new(Role::Runner);
        let mut done = vec![false; work.chunks.len()];
        let mut recorded = 0;
        let mut pending: Vec<usize> = (0..work.chunks.len()).collect();
        loop {
            let mut held = Vec::new();
            for c in pending {
                if job.cancelled.load(Relaxed) {
                    return Err(Stopped::Cancelled);
                }
                let run = self.run_chunk(job, prep, planned, &work.chunks[c], &mut progress);
                if run.await? == ChunkRun::Held {
                    held.push(c);
                } else {
                    done[c] = true;
                    self.record_finished(job, work, &done, &mut recorded, progress.frames);
                }
            }
            if held.is_empty() {
                return Ok(progress.frames);
            }
            pending = held;
            self.keep_leases(job, None, &mut progress)?;
            tokio::time::sleep(CHUNK_POLL).await;
        }
    }

    /// The job's requests planned and checked against its session, all before any is
    /// solved.
    fn plan_checked(&self, job: &Job, prep: &Prepared) -> Result<Vec<Planned>, Stopped> {
        let layout = prep.set.layout();
        let (poses, v, i) = (
            prep.interp.pose_count(),
            layout.vertex_count,
            layout.triangles.len() * 3,
        );
        let budget = &self.limits.budget;
        let mut planned = Vec::with_capacity(job.spec.requests.len());
        for (k, r) in job.spec.requests.iter().enumerate() {
            let failed = |e: &dyn std::fmt::Display| Stopped::Failed(format!("request {k}: {e}"));
            let p = r.plan(budget).map_err(|e| failed(&e))?;
            p.check_session(poses, v, i, budget)
                .map_err(|e| failed(&e))?;
            planned.push(p);
        }
        Ok(planned)
    }

    /// Chunk `c`: solved here now, or found in the store (an earlier attempt's or
    /// another replica's), or held by another replica.
    async fn run_chunk(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        planned: &[Planned],
        c: &Chunk,
        progress: &mut Progress,
    ) -> Result<ChunkRun, Stopped> {
        let finished = |p: &mut Progress, how| {
            p.frames += c.frames.len();
            Ok(how)
        };
        if self.store.exists(job.id, &c.file).unwrap_or(false) {
            return finished(progress, ChunkRun::Found);
        }
        if !self.take_chunk(job, c) {
            return Ok(ChunkRun::Held);
        }
        // Its writer may have published and released between the look and the take.
        if self.store.exists(job.id, &c.file).unwrap_or(false) {
            self.store.lease_at(job.id, &c.lease).release();
            return finished(progress, ChunkRun::Found);
        }
        match self
            .solve_chunk(job, prep, &planned[c.request], c, progress)
            .await
        {
            Ok(()) => {
                self.store.lease_at(job.id, &c.lease).release();
                finished(progress, ChunkRun::Solved)
            }
            // Another replica took it over (this one stalled past its lease).
            Err(Stopped::ChunkLost) => Ok(ChunkRun::Held),
            Err(e) => {
                self.store.lease_at(job.id, &c.lease).release();
                Err(e)
            }
        }
    }

    /// Solves a chunk into its file (streamed to the store frame by frame: a job's
    /// memory does not grow with its frame count) and publishes it.
    async fn solve_chunk(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        planned: &Planned,
        c: &Chunk,
        progress: &mut Progress,
    ) -> Result<(), Stopped> {
        let k = c.request;
        let mut file = self
            .store
            .create_file(job.id, &c.file)
            .map_err(|e| Stopped::Failed(e.to_string()))?;
        match planned {
            Planned::Frames(plan, method, format) => {
                let solve = FrameSolve {
                    prep,
                    plan: Arc::new(plan.clone()),
                    method: *method,
                    format: *format,
                };
                self.write_frames(job, c, solve, &mut file, progress)
                    .await?;
            }
            Planned::Animation(a, method) => {
                self.write_animation(job, prep, k, a.clone(), *method, &mut file)
                    .await?;
            }
            Planned::Rig(rig) => {
                let (p, rig, run) = (prep.clone(), rig.clone(), self.solver_run(job, prep));
                let glb = frames::on_lane(run.lane, move || rig.render(&p, &run.cancel))
                    .await
                    .map_err(|e| stopped(e, k))?;
                tokio::task::block_in_place(|| write_all(&mut file, &glb))?;
            }
        }
        if job.cancelled.load(Relaxed) || !self.still_running(job, progress.role) {
            return Err(Stopped::Cancelled);
        }
        // An object-store upload of megabytes must not hold up the async worker that
        // answers queries meanwhile.
        tokio::task::block_in_place(|| self.store.publish(job.id, &c.file, file))
            .map_err(|e| Stopped::Failed(e.to_string()))
    }

    /// Whether the job is still there to work for: its runner knows; a helper reads
    /// its state (the job may have been deleted, or have ended, through another
    /// replica).
    fn still_running(&self, job: &Job, role: Role) -> bool {
        role == Role::Runner
            || self
                .read_state(job.id)
                .is_some_and(|s| s.status == JobStatus::Running)
    }

    /// Solves the frames of a chunk one by one into `file`, keeping the leases.
    async fn write_frames(
        &self,
        job: &Job,
        c: &Chunk,
        solve: FrameSolve<'_>,
        file: &mut AtomicFile,
        progress: &mut Progress,
    ) -> Result<(), Stopped> {
        // Several frames of a pair at once where one batch serves them all, solved
        // ahead while the previous run is written.
        let mut ahead = frames::SolveAhead::new(
            solve.prep.clone(),
            solve.plan.clone(),
            c.frames.clone(),
            solve.method,
            solve.format,
            self.metrics.clone(),
            self.solver_run(job, solve.prep),
            false,
        );
        loop {
            if job.cancelled.load(Relaxed) || self.stopping.load(Relaxed) {
                return Err(Stopped::Cancelled);
            }
            let Some(frames) = ahead.next().await else {
                break;
            };
            let frames = frames.map_err(|e| stopped(e, c.request))?;
            for frame in &frames {
                tokio::task::block_in_place(|| write_all(file, frame))?;
            }
            self.keep_leases(job, Some(c), progress)?;
        }
        self.metrics.frames_served.inc_by(c.frames.len() as u64);
        Ok(())
    }

    /// Every third of the lease term: the runner checks that it still holds the job's
    /// lease (renewed beside the run) and records the progress; a chunk's solver renews
    /// the chunk's lease.
    fn keep_leases(
        &self,
        job: &Job,
        chunk: Option<&Chunk>,
        progress: &mut Progress,
    ) -> Result<(), Stopped> {
        if progress.renewed.elapsed() < self.limits.lease / 3 {
            return Ok(());
        }
        if progress.role == Role::Runner {
            if job.lease_lost.load(Relaxed) {
                return Err(Stopped::LeaseLost);
            }
            let d = progress.frames;
            self.update(job, |s| s.frames_done = d);
        }
        if let Some(c) = chunk {
            if !self.renew_chunk(job, c) {
                return Err(Stopped::ChunkLost);
            }
        }
        progress.renewed = Instant::now();
        Ok(())
    }

    /// Renders an animation glb whole (its size was checked against
    /// --max-animation-mb) and writes it.
    async fn write_animation(
        &self,
        job: &Arc<Job>,
        prep: &Arc<Prepared>,
        k: usize,
        a: AnimationPlan,
        method: Interpolation,
        file: &mut AtomicFile,
    ) -> Result<(), Stopped> {
        let (p, metrics, run) = (
            prep.clone(),
            self.metrics.clone(),
            self.solver_run(job, prep),
        );
        let glb = frames::on_lane(run.lane, move || {
            a.render(&p, method, &metrics, &run.cancel)
        })
        .await
        .map_err(|e| stopped(e, k))?;
        tokio::task::block_in_place(|| write_all(file, &glb))
    }

    /// Records the outputs whose chunks are all done (in request order: the state lists
    /// them so) and the frames done so far.
    fn record_finished(
        &self,
        job: &Job,
        work: &Work,
        done: &[bool],
        recorded: &mut usize,
        frames: usize,
    ) {
        let first = *recorded;
        while work
            .outputs
            .get(*recorded)
            .is_some_and(|o| done[o.chunks.clone()].iter().all(|&d| d))
        {
            *recorded += 1;
        }
        let names = &work.outputs[first..*recorded];
        self.update(job, |s| {
            s.frames_done = frames;
            for o in names {
                if !s.outputs.contains(&o.name) {
                    s.outputs.push(o.name.clone());
                }
            }
        });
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
                    tokio::time::sleep(SESSION_POLL).await;
                }
            }
        }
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
    /// Another runner took the job's lease (this one stalled past it).
    LeaseLost,
    /// Another replica took the chunk's lease (this one stalled past it).
    ChunkLost,
}

/// A request's solver work that ended in `e`: stopped by a DELETE, or failed.
fn stopped(e: crate::service::ServiceError, request: usize) -> Stopped {
    match e {
        crate::service::ServiceError::Cancelled(_) => Stopped::Cancelled,
        e => Stopped::Failed(format!("request {request}: {e}")),
    }
}

/// What became of a chunk a task looked at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ChunkRun {
    Solved,
    /// Its file was in the store already.
    Found,
    /// Another replica holds its lease.
    Held,
}

/// Whether a task runs the job (holds its lease, records its state) or helps with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Runner,
    Helper,
}

/// Frames done so far and when the leases were last renewed.
struct Progress {
    role: Role,
    frames: usize,
    renewed: Instant,
}

impl Progress {
    fn new(role: Role) -> Progress {
        Progress {
            role,
            frames: 0,
            renewed: Instant::now(),
        }
    }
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

/// How often a runner waiting for chunks other replicas hold looks again.
const CHUNK_POLL: Duration = Duration::from_millis(50);

fn write_all(file: &mut AtomicFile, bytes: &[u8]) -> Result<(), Stopped> {
    std::io::Write::write_all(file, bytes).map_err(|e| Stopped::Failed(file.error(e).to_string()))
}
