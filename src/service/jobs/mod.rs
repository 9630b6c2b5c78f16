//! Render-farm jobs: a batch of frame, blend and animation requests over a session,
//! run from a persistent queue in the store, outputs written to the store and packed
//! into one tar.
//!
//! ```text
//! jobs/{id}/job.json        the accepted spec (never rewritten)
//! jobs/{id}/state.json      status, progress, attempts, outputs (atomic rewrites)
//! jobs/{id}/lease           {"owner", "expires_ms"}: who runs it, until when
//! jobs/{id}/outputs/…       001-animation.glb, 002-rig.glb, … (each atomic)
//! jobs/{id}/parts/…         000-frames.f32.000000-000063, … (each atomic)
//! jobs/{id}/leases/…        one per chunk being solved
//! jobs/{id}/result.tar      manifest.json + the outputs, when done
//! ```
//! Exactly once: a runner takes the job's lease (a conditional write: one of two
//! takers wins) and renews it while working. The work is cut into chunks
//! ([`chunks`]), each taken by its own lease, so idle replicas help: they solve the
//! chunks nobody holds. A chunk whose file exists (an earlier attempt's, a helper's) is
//! skipped; the runner waits for the chunks others hold, packs the result, and makes
//! the `done` transition, once.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use dashmap::DashMap;
use serde::{Deserialize, Serialize};

use crate::service::error::ServiceError;
use crate::service::id::Id;
use crate::service::limits::Limits;
use crate::service::metrics::Metrics;
use crate::service::sessions::{now_ms, Sessions};
use crate::service::storage::{JobStore, Status as SessionStatus};

mod callback;
mod chunks;
mod pack;
mod runner;
mod spec;
mod view;

use spec::Planned;
pub use spec::{JobRequest, JobSpec};
pub use view::JobView;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Done,
    Failed,
}

impl JobStatus {
    pub const ALL: [JobStatus; 4] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Done,
        JobStatus::Failed,
    ];

    /// The name clients and metrics see (as serialized).
    pub fn name(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Done => "done",
            JobStatus::Failed => "failed",
        }
    }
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

struct Job {
    id: Id,
    spec: JobSpec,
    state: Mutex<JobState>,
    /// Raised by a DELETE: the job's solver work stops at it.
    cancelled: Arc<AtomicBool>,
    /// This process holds its lease and runs it.
    running_here: AtomicBool,
    /// This process has helped with it (another replica runs it): done once.
    helped: AtomicBool,
    /// This process ran it and another took its lease over (set by the lease keeper).
    lease_lost: AtomicBool,
}

impl Job {
    fn new(id: Id, spec: JobSpec, state: JobState) -> Job {
        Job {
            id,
            spec,
            state: Mutex::new(state),
            cancelled: Arc::new(AtomicBool::new(false)),
            running_here: AtomicBool::new(false),
            helped: AtomicBool::new(false),
            lease_lost: AtomicBool::new(false),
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
    fetch: Arc<crate::service::fetch::FetchPolicy>,
    callback_secret: Option<String>,
    /// Jobs deleted here whose directory a runner has yet to remove.
    deleted: DashMap<Id, ()>,
    /// Raised at shutdown: the runner takes no more jobs, and the one it runs stops
    /// within a slice of its work and releases its lease for another replica.
    stopping: Arc<AtomicBool>,
}

impl Jobs {
    /// Checks a job's requests and that the queue has room for it; returns its frame
    /// count. (Made before a job's upload becomes a session, so a refused job leaves none.)
    pub fn check_requests(&self, requests: &[JobRequest]) -> Result<usize, ServiceError> {
        self.plan_requests(requests).map(|(total, _)| total)
    }

    /// [`Jobs::check_requests`], keeping the planned requests.
    fn plan_requests(
        &self,
        requests: &[JobRequest],
    ) -> Result<(usize, Vec<Planned>), ServiceError> {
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
        spec::plan_requests(requests, &self.limits.budget, active, self.limits.queue)
    }

    /// Loads the stored jobs: unfinished ones are queued again (they run to the end,
    /// skipping outputs already written).
    pub fn load(
        store: JobStore,
        limits: JobLimits,
        sessions: Arc<Sessions>,
        metrics: Arc<Metrics>,
        fetch: Arc<crate::service::fetch::FetchPolicy>,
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
            stopping: Arc::new(AtomicBool::new(false)),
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

    /// Accepts a job: checked, stored whole, queued.
    pub fn submit(&self, spec: JobSpec) -> Result<JobView, ServiceError> {
        let session = Id::parse(&spec.session).map_err(|e| ServiceError::BadId(e.to_string()))?;
        let s = self.sessions.get(session)?;
        if s.status() == SessionStatus::Failed {
            return Err(ServiceError::SessionFailed(format!(
                "session {session} failed; it cannot serve a job"
            )));
        }
        let (total, planned) = self.plan_requests(&spec.requests)?;
        spec::check_output_size(&planned, &s.meta().stats, &self.limits.budget)?;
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

    pub fn get(&self, id: Id) -> Result<JobView, ServiceError> {
        let j = self.find(id)?;
        Ok(self.view(&j))
    }

    /// Every job this replica knows, oldest first.
    pub fn list(&self) -> Vec<JobView> {
        let mut all: Vec<Arc<Job>> = self.map.iter().map(|e| e.value().clone()).collect();
        all.sort_by_key(|j| j.state.lock().map(|s| s.created_ms).unwrap_or(0));
        all.iter().map(|j| self.view(j)).collect()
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
        JobStatus::ALL.map(|st| {
            let n = self
                .map
                .iter()
                .filter(|e| e.value().state.lock().is_ok_and(|s| s.status == st))
                .count();
            (st.name(), n)
        })
    }

    /// How `job`'s solver work runs: on the bulk pool (a job is batch work), stopped
    /// when the job or its session is deleted or this replica shuts down.
    fn solver_run(
        &self,
        job: &Job,
        prep: &crate::service::sessions::Prepared,
    ) -> crate::service::frames::Run {
        crate::service::frames::Run {
            lane: crate::service::work::Lane::Bulk,
            cancel: crate::interp::Cancel::never()
                .with(job.cancelled.clone())
                .with(prep.deleted.clone())
                .with(self.stopping.clone()),
        }
    }

    /// Stops the runner for shutdown: no new job is taken, the running one stops within
    /// a slice and releases its lease (another replica takes it over at once, its
    /// finished chunks kept). Returns once no job runs here, or after `wait`.
    pub async fn release(&self, wait: Duration) {
        self.stopping.store(true, Relaxed);
        let until = std::time::Instant::now() + wait;
        while self
            .map
            .iter()
            .any(|e| e.value().running_here.load(Relaxed))
            && std::time::Instant::now() < until
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// This replica's lease owner name (also in `/healthz`).
    pub fn owner(&self) -> &str {
        &self.owner
    }

    fn view(&self, j: &Job) -> JobView {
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
        JobView::of(j, s, runner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_status_names_are_their_serialized_form() {
        for st in JobStatus::ALL {
            assert_eq!(serde_json::to_value(st).unwrap(), st.name());
        }
    }
}
