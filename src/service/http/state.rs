//! What every handler reads: the service's shared state, the peer a request came from,
//! and the header naming the replica that answered.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use axum::http::HeaderValue;

use crate::service::{fetch, limits, Metrics, Sessions};

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub sessions: Arc<Sessions>,
    pub fetch: Arc<fetch::FetchPolicy>,
    pub jobs: Arc<crate::service::jobs::Jobs>,
    pub metrics: Arc<Metrics>,
    pub token: Option<Arc<str>>,
    pub draining: Arc<AtomicBool>,
    /// This replica's name (as in `/healthz`), sent with every response.
    pub replica: HeaderValue,
    pub limits: limits::Limits,
    /// Each client's work in flight (`--max-client-work`).
    pub ledger: Arc<crate::service::work::Ledger>,
}

/// The address a request's connection came from (the listener sets it; requests
/// handled in process have none and share one account).
#[derive(Clone, Copy, Debug)]
pub struct Peer(pub std::net::IpAddr);

/// The response header that names the replica that answered: behind a load balancer it
/// shows where a session's queries land.
pub const REPLICA_HEADER: &str = "x-shapeshift-replica";
