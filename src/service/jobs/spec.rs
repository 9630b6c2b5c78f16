//! What a client submits (the spec, kept as accepted) and its requests checked and
//! planned: sizes against the budgets before anything of that size is allocated.

use serde::{Deserialize, Serialize};

use crate::service::error::ServiceError;
use crate::service::frames::{self, AnimationPlan, FrameFormat, FramePlan, RigPlan};
use crate::service::integral;
use crate::service::limits::Limits;
use crate::service::storage::SessionStats;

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
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            deserialize_with = "integral::optional"
        )]
        refine: Option<usize>,
        format: Option<String>,
    },
    /// Blends, one weight vector per frame (as `POST …/blend`).
    Blend {
        weights: Vec<Vec<f64>>,
        method: Option<String>,
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            deserialize_with = "integral::optional"
        )]
        refine: Option<usize>,
        format: Option<String>,
    },
    /// A keyframe animation glb (as `POST …/animation`).
    Animation(AnimationPlan),
    /// A rig glb (as `GET …/rig`).
    Rig(RigPlan),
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

/// A request, checked and ready to run.
pub(super) enum Planned {
    Frames(FramePlan, crate::interp::Interpolation, FrameFormat),
    Animation(AnimationPlan, crate::interp::Interpolation),
    Rig(RigPlan),
}

impl JobRequest {
    /// Checks what needs no session (sizes before any allocation that depends on them)
    /// and plans the request.
    pub(super) fn plan(&self, limits: &Limits) -> Result<Planned, ServiceError> {
        match self {
            JobRequest::Frames {
                from,
                to,
                count,
                deltas,
                method,
                refine,
                format,
            } => {
                let deltas = frames::pair_deltas(*count, deltas.clone(), limits.max_frames)?;
                Ok(Planned::Frames(
                    FramePlan::Pair {
                        from: *from,
                        to: *to,
                        deltas,
                    },
                    frames::parse_interpolation(method.as_deref(), *refine)?,
                    FrameFormat::parse(format.as_deref())?,
                ))
            }
            JobRequest::Blend {
                weights,
                method,
                refine,
                format,
            } => Ok(Planned::Frames(
                FramePlan::Blend {
                    weights: weights.clone(),
                },
                frames::parse_interpolation(method.as_deref(), *refine)?,
                FrameFormat::parse(format.as_deref())?,
            )),
            JobRequest::Animation(a) => {
                let m = a.check(limits)?;
                Ok(Planned::Animation(a.clone(), m))
            }
            JobRequest::Rig(r) => {
                r.check(limits)?;
                Ok(Planned::Rig(r.clone()))
            }
        }
    }
}

impl Planned {
    pub(super) fn frames(&self) -> usize {
        match self {
            Planned::Frames(p, ..) => p.len(),
            Planned::Animation(a, _) => a.frames,
            // One output, no frames: it counts as one in the job's progress.
            Planned::Rig(_) => 1,
        }
    }

    /// Bytes of the output over `vertices` uploaded vertices and `indices` indices.
    pub(super) fn bytes(&self, vertices: usize, indices: usize) -> u64 {
        match self {
            Planned::Frames(p, _, f) => p.bytes(*f, vertices, indices),
            Planned::Animation(a, _) => {
                crate::service::limits::animation_bytes(a.frames, vertices, indices)
            }
            Planned::Rig(r) => r.bytes(vertices, indices),
        }
    }

    /// Work of the request over `vertices` welded vertices and `poses` poses, before the
    /// session is in memory ([`crate::service::work`]).
    pub(super) fn work(&self, vertices: usize, poses: usize) -> u64 {
        use crate::service::work;
        match self {
            Planned::Frames(p, how, _) => work::planned_work(vertices, p, *how),
            Planned::Animation(a, how) => work::planned_animation_work(vertices, a, *how),
            Planned::Rig(_) => work::rig_work(vertices, poses),
        }
    }

    /// Checks the request against its session: pose indices (and weight vectors) within
    /// `poses`, an animation's glb within the budget over `vertices` uploaded vertices
    /// and `indices` indices.
    pub(super) fn check_session(
        &self,
        poses: usize,
        vertices: usize,
        indices: usize,
        budget: &Limits,
    ) -> Result<(), ServiceError> {
        match self {
            Planned::Frames(plan, ..) => plan.check(poses, usize::MAX),
            Planned::Animation(a, _) => a.check_session(poses, vertices, indices, budget),
            Planned::Rig(rig) => rig.check_session(poses),
        }
    }

    pub(super) fn file_name(&self, k: usize) -> String {
        match self {
            Planned::Frames(FramePlan::Pair { .. }, _, f) => format!("{k:03}-frames.{}", f.ext()),
            Planned::Frames(FramePlan::Blend { .. }, _, f) => format!("{k:03}-blend.{}", f.ext()),
            Planned::Animation(..) => format!("{k:03}-animation.glb"),
            Planned::Rig(_) => format!("{k:03}-rig.glb"),
        }
    }
}

/// A job's requests checked against `budget`, and the queue (`active` jobs queued or
/// running, at most `queue`) checked for room: the frame count and the planned
/// requests (sized once, reused by [`check_output_size`]).
pub(super) fn plan_requests(
    requests: &[JobRequest],
    budget: &Limits,
    active: usize,
    queue: usize,
) -> Result<(usize, Vec<Planned>), ServiceError> {
    if requests.is_empty() {
        return Err(ServiceError::bad_request(
            "a job needs at least one request",
        ));
    }
    let mut total = 0;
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
    if active >= queue {
        return Err(ServiceError::Busy {
            message: format!("{active} jobs are queued or running (limit {queue}); retry later"),
            retry_after: crate::service::limits::JOB_RETRY_AFTER_S,
        });
    }
    Ok((total, planned))
}

/// Refuses a job that names poses the session does not have, whose outputs would not
/// fit the disk budget, or with an animation over the memory budget of one glb (sized
/// from the session's vertex count).
pub(super) fn check_output_size(
    planned: &[Planned],
    stats: &SessionStats,
    budget: &Limits,
) -> Result<(), ServiceError> {
    let (vertices, indices) = (stats.uploaded_vertices, stats.triangles * 3);
    let mut bytes = 0u64;
    for (k, p) in planned.iter().enumerate() {
        p.check_session(stats.poses, vertices, indices, budget)
            .map_err(|e| e.context(format!("request {k}")))?;
        bytes = bytes.saturating_add(p.bytes(vertices, indices));
    }
    let work = planned.iter().fold(0u64, |w, p| {
        w.saturating_add(p.work(stats.vertices, stats.poses))
    });
    if work > budget.max_job_work {
        return Err(crate::service::limits::too_large(
            format!(
                "the job is {} M vertex-solves of work (about {:.0} s on one core); at most {} M",
                work / 1_000_000,
                crate::service::work::seconds(work),
                budget.max_job_work / 1_000_000
            ),
            "--max-job-work",
        ));
    }
    if bytes > budget.max_job_bytes {
        return Err(crate::service::limits::too_large(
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
