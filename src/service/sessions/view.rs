//! What `GET /v1/sessions/{id}` says about a session (`Session` in api/openapi.yaml).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::mesh::import::ImportOptions;
use crate::mms::ExtractParams;

use super::super::storage::{SessionStats, Status};

#[derive(Clone, Debug, Serialize)]
pub struct SessionView {
    pub id: String,
    pub status: Status,
    /// Why a failed session failed.
    pub error: Option<String>,
    pub progress: Progress,
    pub stats: SessionStats,
    pub timings_ms: BTreeMap<String, f64>,
    /// The uploaded file names.
    pub inputs: Vec<String>,
    pub warnings: Vec<String>,
    pub options: SessionOptions,
    pub created_ms: u64,
    pub last_used_ms: u64,
    /// When the session expires unless used again.
    pub expires_ms: u64,
    pub requeued: u32,
    /// Whether the prepared session is in memory, and the bytes it holds.
    pub cached: bool,
    pub memory_bytes: Option<usize>,
}

/// The extraction's stage and its fraction done.
#[derive(Clone, Debug, Serialize)]
pub struct Progress {
    pub stage: String,
    pub fraction: f64,
}

/// The options the session was made with.
#[derive(Clone, Debug, Serialize)]
pub struct SessionOptions {
    pub import: ImportOptions,
    pub extract: ExtractParams,
}
