//! What the service says about a job: `GET /v1/jobs/{id}` (`Job` in api/openapi.yaml),
//! the callback's end notice, and the result's manifest.

use serde::Serialize;

use super::{Job, JobRequest, JobState, JobStatus};

#[derive(Clone, Debug, Serialize)]
pub struct JobView {
    pub id: String,
    pub session: String,
    pub status: JobStatus,
    pub error: Option<String>,
    pub progress: JobProgress,
    /// How many requests the job has.
    pub requests: usize,
    pub outputs: Vec<String>,
    pub attempts: u32,
    /// While the job runs, the replica running it.
    pub runner: Option<String>,
    pub callback: Option<CallbackView>,
    pub created_ms: u64,
    pub started_ms: Option<u64>,
    pub finished_ms: Option<u64>,
    /// The result's path once done.
    pub result: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct JobProgress {
    pub frames_done: usize,
    pub frames_total: usize,
    pub fraction: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct CallbackView {
    pub url: String,
    pub attempts: u32,
    /// The last answer's status (2xx: delivered).
    pub status: Option<u16>,
}

/// The body POSTed to a job's callback when it ends.
#[derive(Debug, Serialize)]
pub struct EndNotice<'a> {
    pub job: String,
    pub session: &'a str,
    pub status: JobStatus,
    pub error: Option<&'a str>,
    pub outputs: &'a [String],
    pub result: Option<String>,
    pub finished_ms: Option<u64>,
}

/// `manifest.json` in a job's result tar.
#[derive(Debug, Serialize)]
pub struct Manifest<'a> {
    pub job: String,
    pub session: &'a str,
    pub requests: &'a [JobRequest],
    pub outputs: &'a [String],
}

impl JobView {
    pub(super) fn of(j: &Job, s: JobState, runner: Option<String>) -> JobView {
        JobView {
            id: j.id.to_string(),
            session: j.spec.session.clone(),
            status: s.status,
            error: s.error,
            progress: JobProgress {
                frames_done: s.frames_done,
                frames_total: s.frames_total,
                fraction: if s.frames_total == 0 {
                    1.0
                } else {
                    s.frames_done as f64 / s.frames_total as f64
                },
            },
            requests: j.spec.requests.len(),
            outputs: s.outputs,
            attempts: s.attempts,
            runner,
            callback: j.spec.callback.as_ref().map(|url| CallbackView {
                url: url.clone(),
                attempts: s.callback_attempts,
                status: s.callback_status,
            }),
            created_ms: s.created_ms,
            started_ms: s.started_ms,
            finished_ms: s.finished_ms,
            result: result_path(j, s.status),
        }
    }
}

impl<'a> EndNotice<'a> {
    pub(super) fn of(j: &'a Job, s: &'a JobState) -> EndNotice<'a> {
        EndNotice {
            job: j.id.to_string(),
            session: &j.spec.session,
            status: s.status,
            error: s.error.as_deref(),
            outputs: &s.outputs,
            result: result_path(j, s.status),
            finished_ms: s.finished_ms,
        }
    }
}

/// Where a done job's result is served.
fn result_path(j: &Job, status: JobStatus) -> Option<String> {
    (status == JobStatus::Done).then(|| format!("/v1/jobs/{}/result", j.id))
}
