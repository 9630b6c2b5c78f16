//! Budgets every request and upload is sized against before the work (and memory)
//! that depends on it is started. Each is a `serve` flag; the defaults live here and
//! nowhere else (clap reads them from [`Limits::default`]).

use std::time::Duration;

use super::error::ServiceError;
use crate::mesh::import::ImportLimits;

/// The service's budgets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Poses, poses × vertices, OBJ polygon size of an upload.
    pub import: ImportLimits,
    /// Frames of one frames or blend request (streamed, so this bounds time, not memory).
    pub max_frames: usize,
    /// Keys of one animation.
    pub max_keys: usize,
    /// Bytes of one animation glb, which is built whole in memory (frames × vertices ×
    /// 24 bytes of positions and normals, plus the index buffer).
    pub max_animation_bytes: u64,
    /// Bytes a job's outputs may take in the store (its result tar takes as much again).
    pub max_job_bytes: u64,
    /// Wall time of one extraction; it fails with a reason when it runs out.
    pub extract_timeout: Duration,
    /// Work of one frames, blend, animation or rig request, vertex-solves
    /// ([`super::work`]).
    pub max_request_work: u64,
    /// Work one client may have in flight at once, vertex-solves.
    pub max_client_work: u64,
    /// Work of one job (all its requests), vertex-solves.
    pub max_job_work: u64,
    /// Parts of one multipart upload (poses, buffers, fields).
    pub max_parts: usize,
}

impl Limits {
    /// The defaults (also `serve`'s flag defaults).
    pub const DEFAULT: Limits = Limits {
        import: ImportLimits::DEFAULT,
        max_frames: 100_000,
        max_keys: 1_000,
        max_animation_bytes: 256 << 20,
        max_job_bytes: 4 << 30,
        // `serve --extract-timeout` writes it as config::DEFAULTS.extract_timeout (10m).
        extract_timeout: Duration::from_secs(600),
        // ~30 s of one core (0.38 µs a vertex-solve): 690 frames of the cat ×16, or 9
        // refined at 16 steps outside the δ grid, or 3 at 64.
        max_request_work: 80_000_000,
        // Two such requests at once per client.
        max_client_work: 160_000_000,
        // A render-farm job may run for an hour on one core.
        max_job_work: 25_000_000_000,
        // The most poses, a buffer per pose and room for the option fields.
        max_parts: 600,
    };
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}

/// Most levels of an extraction the service runs (each level costs a QEM pass over every
/// pose; extraction itself takes up to `mms::MAX_LEVELS`).
pub const MAX_LEVELS: usize = 12;

/// `Retry-After` of a full extraction queue, seconds: an extraction takes seconds.
pub const SESSION_RETRY_AFTER_S: u64 = 5;

/// `Retry-After` of a full job queue, seconds: a job holds its place for longer.
pub const JOB_RETRY_AFTER_S: u64 = 10;

/// δ outside [0, 1] extrapolates the motion (a limb swings past its end pose); this
/// far is accepted, further is refused.
pub const DELTA_RANGE: (f64, f64) = (-1.0, 2.0);

/// A blend weight, after normalization to sum 1, may lie this far outside [0, 1]
/// (negative weights extrapolate away from a pose).
pub const WEIGHT_RANGE: (f64, f64) = (-1.0, 2.0);

/// Over the budget `flag` sets.
pub fn too_large(what: String, flag: &str) -> ServiceError {
    ServiceError::too_large(what, flag)
}

impl Limits {
    /// Checks the bytes of an animation glb of `frames` frames over `vertices` uploaded
    /// vertices and `indices` indices.
    pub fn check_animation(
        &self,
        frames: usize,
        vertices: usize,
        indices: usize,
    ) -> Result<(), ServiceError> {
        let bytes = animation_bytes(frames, vertices, indices);
        if bytes > self.max_animation_bytes {
            return Err(too_large(
                format!(
                    "an animation of {frames} frames over {vertices} vertices is {} MiB; at most {} MiB",
                    bytes >> 20,
                    self.max_animation_bytes >> 20
                ),
                "--max-animation-mb",
            ));
        }
        Ok(())
    }
}

/// Size of an animation glb: per frame a POSITION and a NORMAL target of 12 bytes per
/// vertex, the indices once, and the animation's times and weights (frames² floats
/// for a one-hot weight channel).
pub fn animation_bytes(frames: usize, vertices: usize, indices: usize) -> u64 {
    let (f, v, i) = (frames as u64, vertices as u64, indices as u64);
    f.saturating_mul(v)
        .saturating_mul(24)
        .saturating_add(i.saturating_mul(4))
        .saturating_add(f.saturating_mul(f).saturating_mul(4))
}
