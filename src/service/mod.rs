//! `shapeshift serve`: the HTTP service (DESIGN "HTTP service"; the contract is
//! `api/openapi.yaml`). Sessions live in a disk store under `--data-dir` and in a
//! bounded cache of prepared sessions; frames are solved on the blocking pool and
//! streamed as they are done.

pub mod config;
mod error;
mod fetch;
pub mod flags;
mod frames;
mod http;
mod id;
mod integral;
mod jobs;
mod lane;
pub mod limits;
mod memory;
mod metrics;
mod server;
mod sessions;
mod storage;
pub mod work;

pub use config::ServeConfig;
pub use error::ServiceError;
pub use http::{route_table, ApiError, AppState, REPLICA_HEADER};
pub use id::Id;
pub use metrics::Metrics;
pub use server::{runtime, serve, serve_on, ServeError, Service};
pub use sessions::{SessionLimits, Sessions};
pub use storage::{SessionStore, Status, StoreError};

/// The OpenAPI document, served at `/v1/openapi.yaml`.
pub const OPENAPI: &str = include_str!("../../api/openapi.yaml");
