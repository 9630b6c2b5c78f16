//! The service's settings (the `serve` flags) and their defaults.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::limits;

/// Settings of the service (the `serve` flags).
#[derive(Clone, Debug)]
pub struct ServeConfig {
    pub addr: SocketAddr,
    pub data_dir: PathBuf,
    pub cache_mb: usize,
    pub session_ttl: Duration,
    pub max_upload_mb: usize,
    /// Allowed CORS origins; `*` allows any; empty sends no CORS headers.
    pub cors_origins: Vec<String>,
    pub token: Option<String>,
    pub extract_workers: usize,
    pub queue: usize,
    /// Time to the response head of one request (streams then go on).
    pub request_timeout: Duration,
    /// Create the demo session (the synthetic biped) when the store is empty.
    pub demo: bool,
    /// Jobs queued or running before submissions get 429.
    pub job_queue: usize,
    /// A job lease's life without renewal (a dead runner's job is taken over after it).
    pub job_lease: Duration,
    /// Hosts input URLs and callbacks may reach (see `fetch`); empty: none.
    pub allow_fetch: Vec<String>,
    /// Key of the HMAC-SHA256 signature on job callbacks.
    pub callback_secret: Option<String>,
    /// Sessions and jobs in object storage (`s3://bucket/prefix`, `file:///dir`)
    /// instead of `data_dir`, which then caches inputs and job results.
    pub store_url: Option<String>,
    /// Request, upload and job budgets.
    pub limits: limits::Limits,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: PathBuf::from("./shapeshift-data"),
            cache_mb: 1024,
            session_ttl: Duration::from_secs(24 * 3600),
            max_upload_mb: 256,
            cors_origins: Vec::new(),
            token: None,
            extract_workers: 1,
            queue: 16,
            request_timeout: Duration::from_secs(60),
            demo: false,
            job_queue: 64,
            job_lease: Duration::from_secs(30),
            allow_fetch: Vec::new(),
            callback_secret: None,
            store_url: None,
            limits: limits::Limits::default(),
        }
    }
}
