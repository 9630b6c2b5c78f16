//! `shapeshift serve`'s flags (clap, defaults from [`config::DEFAULTS`]), read into a
//! [`ServeConfig`]. The CLI parses them; the service tests run the service in process
//! from the same flags.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::config::{self, parse_duration, Defaults, ServeConfig};
use super::limits::Limits;
use crate::mesh::import::ImportLimits;

/// Flags of `serve`.
#[derive(clap::Args, Clone, Debug)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free port; the bound address is printed).
    #[arg(long, env = "SHAPESHIFT_ADDR", default_value = CONFIG.addr)]
    pub addr: SocketAddr,
    /// The disk store: every session's inputs, options and pose configuration.
    #[arg(long, env = "SHAPESHIFT_DATA_DIR", default_value = CONFIG.data_dir)]
    pub data_dir: PathBuf,
    /// Memory for prepared sessions (LRU by bytes held), MiB.
    #[arg(long, env = "SHAPESHIFT_CACHE_MB", default_value_t = CONFIG.cache_mb)]
    pub cache_mb: usize,
    /// Sessions unused this long are removed: 90s, 30m, 24h, 7d (or seconds).
    #[arg(long, env = "SHAPESHIFT_SESSION_TTL", default_value = CONFIG.session_ttl, value_parser = parse_duration)]
    pub session_ttl: Duration,
    /// Largest request body, MiB.
    #[arg(long, env = "SHAPESHIFT_MAX_UPLOAD_MB", default_value_t = CONFIG.max_upload_mb)]
    pub max_upload_mb: usize,
    /// Allowed CORS origin (repeat, or comma separated; '*' for any).
    #[arg(long, env = "SHAPESHIFT_CORS_ORIGIN", value_delimiter = ',')]
    pub cors_origin: Vec<String>,
    /// Bearer token required on every route but /healthz and /readyz.
    #[arg(long, env = "SHAPESHIFT_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Extractions running at once (each uses both cores in parts).
    #[arg(long, default_value_t = CONFIG.extract_workers)]
    pub extract_workers: usize,
    /// Threads of the async runtime (HTTP and I/O only: frames are solved on a pool
    /// of one thread per core, extractions on the blocking pool).
    #[arg(long, env = "SHAPESHIFT_ASYNC_WORKERS", default_value_t = CONFIG.async_workers)]
    pub async_workers: usize,
    /// Sessions queued or extracting before uploads are answered 429.
    #[arg(long, default_value_t = CONFIG.queue)]
    pub queue: usize,
    /// Time limit to a response's head (streams then go on), e.g. 60s.
    #[arg(long, default_value = CONFIG.request_timeout, value_parser = parse_duration)]
    pub request_timeout: Duration,
    /// Do not create the demo session (the synthetic biped) in an empty store.
    #[arg(long)]
    pub no_demo: bool,
    /// Jobs queued or running before submissions are answered 429.
    #[arg(long, default_value_t = CONFIG.job_queue)]
    pub job_queue: usize,
    /// A job lease's life without renewal: a job whose runner died is taken over after it.
    #[arg(long, env = "SHAPESHIFT_JOB_LEASE", default_value = CONFIG.job_lease, value_parser = parse_duration)]
    pub job_lease: Duration,
    /// Hosts that input URLs and job callbacks may reach: names, `*.suffix`, `*`, or IP
    /// literals (repeat or comma separated). Hosts matched by name or pattern must
    /// resolve to public addresses; an IP literal listed here is allowed as written.
    #[arg(long, env = "SHAPESHIFT_ALLOW_FETCH", value_delimiter = ',')]
    pub allow_fetch: Vec<String>,
    /// Key for the HMAC-SHA256 signature of job callbacks (header X-Shapeshift-Signature).
    #[arg(long, env = "SHAPESHIFT_CALLBACK_SECRET", hide_env_values = true)]
    pub callback_secret: Option<String>,
    /// Keep sessions and jobs in object storage: `s3://bucket/prefix` (settings from the
    /// AWS_* variables: credentials, AWS_REGION, AWS_ENDPOINT, AWS_ALLOW_HTTP) or
    /// `file:///dir`; --data-dir then caches inputs and job results.
    #[arg(long, env = "SHAPESHIFT_STORE_URL")]
    pub store_url: Option<String>,
    /// Most poses of one upload (files, morph targets + base, or animation samples).
    #[arg(long, env = "SHAPESHIFT_MAX_POSES", default_value_t = DEFAULTS.import.max_poses)]
    pub max_poses: usize,
    /// Most poses × vertices of one upload (extraction memory grows with it: about
    /// 150 bytes each).
    #[arg(long, env = "SHAPESHIFT_MAX_POSE_VERTICES", default_value_t = DEFAULTS.import.max_pose_vertices)]
    pub max_pose_vertices: usize,
    /// Most corners of one OBJ polygon.
    #[arg(long, default_value_t = DEFAULTS.import.max_polygon)]
    pub max_polygon: usize,
    /// Most frames of one frames or blend request (HTTP or job).
    #[arg(long, env = "SHAPESHIFT_MAX_FRAMES", default_value_t = DEFAULTS.max_frames)]
    pub max_frames: usize,
    /// Most keys of one animation.
    #[arg(long, default_value_t = DEFAULTS.max_keys)]
    pub max_keys: usize,
    /// Largest animation glb (built whole in memory: frames × vertices × 24 bytes), MiB.
    #[arg(long, env = "SHAPESHIFT_MAX_ANIMATION_MB", default_value_t = DEFAULTS.max_animation_bytes >> 20)]
    pub max_animation_mb: u64,
    /// Largest total output of one job in the store (its result tar as much again), MiB.
    #[arg(long, env = "SHAPESHIFT_MAX_JOB_MB", default_value_t = DEFAULTS.max_job_bytes >> 20)]
    pub max_job_mb: u64,
    /// Wall time of one extraction, after which it fails with the reason (e.g. 10m).
    #[arg(long, env = "SHAPESHIFT_EXTRACT_TIMEOUT", default_value = CONFIG.extract_timeout, value_parser = parse_duration)]
    pub extract_timeout: Duration,
    /// Most work of one frames, blend, animation or rig request, in millions of
    /// vertex-solves (a frame of V vertices is V; a refinement of n steps about
    /// V × (25 + 3n); ~0.4 s a million on one core): over it, 413.
    #[arg(long, env = "SHAPESHIFT_MAX_REQUEST_WORK", default_value_t = DEFAULTS.max_request_work / 1_000_000)]
    pub max_request_work: u64,
    /// Most work one client (peer address) may have running at once, millions of
    /// vertex-solves: over it, 429 until one ends.
    #[arg(long, env = "SHAPESHIFT_MAX_CLIENT_WORK", default_value_t = DEFAULTS.max_client_work / 1_000_000)]
    pub max_client_work: u64,
    /// Time a connection has to complete a request head (from its opening, or from the
    /// first byte of a later request): slow and silent clients are closed after it.
    #[arg(long, env = "SHAPESHIFT_HEADER_TIMEOUT", default_value = CONFIG.header_timeout, value_parser = parse_duration)]
    pub header_timeout: Duration,
    /// Time a keep-alive connection may wait for its next request.
    #[arg(long, env = "SHAPESHIFT_KEEP_ALIVE_TIMEOUT", default_value = CONFIG.keep_alive_timeout, value_parser = parse_duration)]
    pub keep_alive_timeout: Duration,
    /// Time a connection may move no byte either way during a request (a stalled
    /// upload, a client that stopped reading).
    #[arg(long, env = "SHAPESHIFT_IDLE_TIMEOUT", default_value = CONFIG.idle_timeout, value_parser = parse_duration)]
    pub idle_timeout: Duration,
    /// Open connections served (kept below the file-descriptor limit); a few more
    /// are answered on /healthz and /readyz only, the rest closed at once.
    #[arg(long, env = "SHAPESHIFT_MAX_CONNECTIONS", default_value_t = CONFIG.max_connections)]
    pub max_connections: usize,
    /// After SIGTERM, how long open requests may take before streams are cut (running
    /// jobs release their leases at once).
    #[arg(long, env = "SHAPESHIFT_SHUTDOWN_TIMEOUT", default_value = CONFIG.shutdown_timeout, value_parser = parse_duration)]
    pub shutdown_timeout: Duration,
    /// Input URLs fetched at once (others wait for a slot); each body is written to
    /// disk as it arrives.
    #[arg(long, env = "SHAPESHIFT_MAX_FETCHES", default_value_t = CONFIG.max_fetches)]
    pub max_fetches: usize,
    /// Most parts of one multipart upload (poses, glTF buffers, fields): over it, 413.
    #[arg(long, env = "SHAPESHIFT_MAX_PARTS", default_value_t = DEFAULTS.max_parts)]
    pub max_parts: usize,
    /// Most work of one job (all its requests), millions of vertex-solves.
    #[arg(long, env = "SHAPESHIFT_MAX_JOB_WORK", default_value_t = DEFAULTS.max_job_work / 1_000_000)]
    pub max_job_work: u64,
}

const DEFAULTS: Limits = Limits::DEFAULT;
const CONFIG: Defaults = config::DEFAULTS;

impl ServeArgs {
    fn limits(&self) -> Limits {
        Limits {
            import: ImportLimits {
                max_poses: self.max_poses.max(2),
                max_pose_vertices: self.max_pose_vertices,
                max_polygon: self.max_polygon.max(3),
            },
            max_frames: self.max_frames.max(1),
            max_keys: self.max_keys.max(2),
            max_animation_bytes: self.max_animation_mb.saturating_mul(1 << 20),
            max_job_bytes: self.max_job_mb.saturating_mul(1 << 20),
            extract_timeout: self.extract_timeout,
            max_request_work: self.max_request_work.max(1).saturating_mul(1_000_000),
            max_client_work: self.max_client_work.max(1).saturating_mul(1_000_000),
            max_job_work: self.max_job_work.max(1).saturating_mul(1_000_000),
            max_parts: self.max_parts.max(3),
        }
    }

    /// The service's settings from the flags (counts that must be positive at least 1).
    pub fn config(&self) -> Result<ServeConfig, FlagError> {
        if self.cache_mb == 0 && self.max_upload_mb == 0 {
            return Err(FlagError::Zero(
                "--cache-mb and --max-upload-mb must be positive",
            ));
        }
        Ok(ServeConfig {
            addr: self.addr,
            data_dir: self.data_dir.clone(),
            cache_mb: self.cache_mb,
            session_ttl: self.session_ttl,
            max_upload_mb: self.max_upload_mb,
            cors_origins: self.cors_origin.clone(),
            token: self.token.clone().filter(|t| !t.is_empty()),
            extract_workers: self.extract_workers.max(1),
            queue: self.queue.max(1),
            request_timeout: self.request_timeout,
            demo: !self.no_demo,
            job_queue: self.job_queue.max(1),
            job_lease: self.job_lease,
            allow_fetch: self.allow_fetch.clone(),
            callback_secret: self.callback_secret.clone().filter(|s| !s.is_empty()),
            store_url: self.store_url.clone().filter(|s| !s.is_empty()),
            limits: self.limits(),
            max_fetches: self.max_fetches.max(1),
            connections: crate::service::http::ConnLimits {
                header_timeout: self.header_timeout,
                keep_alive_timeout: self.keep_alive_timeout,
                idle_timeout: self.idle_timeout,
                max_connections: self.max_connections.max(1),
                shutdown_timeout: self.shutdown_timeout,
            },
        })
    }
}

/// Flags that cannot be served with.
#[derive(Debug, thiserror::Error)]
pub enum FlagError {
    #[error("{0}")]
    Zero(&'static str),
}
