//! `shapeshift serve`: the HTTP service (DESIGN "HTTP service"; the contract is
//! `api/openapi.yaml`). Sessions live in a disk store under `--data-dir` and in a
//! bounded cache of prepared sessions; frames are solved on the blocking pool and
//! streamed as they are done.

mod conn;
mod error;
mod fetch;
mod frames;
mod id;
mod integral;
mod jobs;
pub mod limits;
mod memory;
mod metrics;
mod routes;
mod sessions;
mod storage;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post, MethodRouter};
use axum::Router;
use tower_http::compression::predicate::{NotForContentType, Predicate, SizeAbove};
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};

pub use error::ApiError;
pub use id::Id;
pub use metrics::Metrics;
pub use sessions::{SessionLimits, Sessions};
pub use storage::{SessionStore, Status, StoreError};

/// The OpenAPI document, served at `/v1/openapi.yaml`.
pub const OPENAPI: &str = include_str!("../../api/openapi.yaml");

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

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub sessions: Arc<Sessions>,
    pub fetch: Arc<fetch::FetchPolicy>,
    pub jobs: Arc<jobs::Jobs>,
    pub metrics: Arc<Metrics>,
    pub token: Option<Arc<str>>,
    pub draining: Arc<AtomicBool>,
    /// This replica's name (as in `/healthz`), sent with every response.
    pub replica: HeaderValue,
    pub limits: limits::Limits,
}

/// The response header that names the replica that answered: behind a load balancer it
/// shows where a session's queries land.
pub const REPLICA_HEADER: &str = "x-shapeshift-replica";

/// Every route: (method, path, handler). The router is built from this table and the
/// OpenAPI test reads it, so the two cannot drift apart silently.
fn endpoints() -> Vec<(Method, &'static str, MethodRouter<AppState>)> {
    use routes::*;
    vec![
        (Method::GET, "/healthz", get(healthz)),
        (Method::GET, "/readyz", get(readyz)),
        (Method::GET, "/metrics", get(metrics)),
        (Method::GET, "/v1/openapi.yaml", get(openapi)),
        (Method::GET, "/v1/sessions", get(list_sessions)),
        (Method::POST, "/v1/sessions", post(create_session)),
        (Method::GET, "/v1/sessions/{id}", get(get_session)),
        (Method::DELETE, "/v1/sessions/{id}", delete(delete_session)),
        (Method::GET, "/v1/sessions/{id}/components", get(components)),
        (Method::GET, "/v1/sessions/{id}/frames", get(frames)),
        (Method::POST, "/v1/sessions/{id}/blend", post(blend)),
        (Method::POST, "/v1/sessions/{id}/animation", post(animation)),
        (Method::GET, "/v1/jobs", get(list_jobs)),
        (Method::POST, "/v1/jobs", post(create_job)),
        (Method::GET, "/v1/jobs/{id}", get(get_job)),
        (Method::DELETE, "/v1/jobs/{id}", delete(delete_job)),
        (Method::GET, "/v1/jobs/{id}/result", get(job_result)),
    ]
}

/// The (method, path) pairs the router serves, as in `api/openapi.yaml`.
pub fn route_table() -> Vec<(String, String)> {
    endpoints()
        .into_iter()
        .map(|(m, p, _)| (m.as_str().to_ascii_lowercase(), p.to_string()))
        .collect()
}

/// Paths open without the bearer token (probes).
const OPEN_PATHS: [&str; 2] = ["/healthz", "/readyz"];

async fn auth(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let Some(token) = &st.token else {
        return next.run(req).await;
    };
    if OPEN_PATHS.contains(&req.uri().path()) || req.method() == Method::OPTIONS {
        return next.run(req).await;
    }
    let given = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    if given.is_some_and(|g| constant_time_eq(g.as_bytes(), token.as_bytes())) {
        return next.run(req).await;
    }
    let mut r = ApiError::new(
        StatusCode::UNAUTHORIZED,
        "unauthorized",
        "a valid 'Authorization: Bearer <token>' header is required",
    )
    .into_response();
    r.headers_mut()
        .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    r
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Counts and times every request, inside a tracing span.
async fn observe(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let method = req.method().as_str().to_string();
    let route = metrics::route_label(req.uri().path());
    let span = tracing::info_span!("request", %method, path = %req.uri().path());
    let t = Instant::now();
    let mut r = {
        let _e = span.enter();
        tracing::debug!("started");
        drop(_e);
        use tracing::Instrument;
        next.run(req).instrument(span.clone()).await
    };
    let secs = t.elapsed().as_secs_f64();
    st.metrics
        .request(&method, route, r.status().as_u16(), secs);
    span.in_scope(|| tracing::info!(status = r.status().as_u16(), ms = secs * 1e3, "answered"));
    r.headers_mut().insert(REPLICA_HEADER, st.replica.clone());
    r
}

/// Refuses a body whose announced length is over the limit before reading any of it.
async fn announced_length(req: Request, next: Next, limit: usize) -> Response {
    let announced = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    match announced {
        Some(n) if n > limit as u64 => ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "payload_too_large",
            format!("the body has {n} bytes; the limit is {limit} (--max-upload-mb)"),
        )
        .into_response(),
        _ => next.run(req).await,
    }
}

/// Most bytes of a request's header fields. hyper refuses a head over its read buffer
/// (~400 KiB) only when the head arrives in pieces; this makes the limit exact.
const MAX_HEADER_BYTES: usize = 64 << 10;

async fn header_size(req: Request, next: Next) -> Response {
    let bytes: usize = req
        .headers()
        .iter()
        .map(|(k, v)| k.as_str().len() + v.len() + 4)
        .sum();
    if bytes > MAX_HEADER_BYTES {
        return ApiError::new(
            StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            "headers_too_large",
            format!(
                "the header fields take {bytes} bytes; at most {} KiB",
                MAX_HEADER_BYTES >> 10
            ),
        )
        .into_response();
    }
    next.run(req).await
}

async fn timeout_json(req: Request, next: Next, limit: Duration) -> Response<Body> {
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(r) => r,
        Err(_) => ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "timeout",
            format!("the request took longer than {} s", limit.as_secs_f64()),
        )
        .into_response(),
    }
}

/// The full router with its middleware, over `state`.
pub fn router(state: AppState, config: &ServeConfig) -> Router {
    let mut r: Router<AppState> = Router::new();
    for (_, path, handler) in endpoints() {
        r = r.route(path, handler);
    }
    let limit = config.request_timeout;
    let max_body = config.max_upload_mb.saturating_mul(1 << 20);
    let compress = SizeAbove::new(1024)
        .and(NotForContentType::new("application/octet-stream"))
        .and(NotForContentType::new("model/gltf-binary"));
    let mut app = r
        .fallback(routes::fallback)
        .layer(DefaultBodyLimit::max(max_body))
        .layer(middleware::from_fn(move |req, next| {
            announced_length(req, next, max_body)
        }))
        .layer(middleware::from_fn(move |req, next| {
            timeout_json(req, next, limit)
        }))
        .layer(middleware::from_fn_with_state(state.clone(), auth))
        .layer(middleware::from_fn(header_size))
        .layer(middleware::map_response(error::json_errors))
        .layer(CompressionLayer::new().gzip(true).compress_when(compress));
    if !config.cors_origins.is_empty() {
        let origins = if config.cors_origins.iter().any(|o| o == "*") {
            AllowOrigin::any()
        } else {
            AllowOrigin::list(
                config
                    .cors_origins
                    .iter()
                    .filter_map(|o| HeaderValue::from_str(o).ok()),
            )
        };
        app = app.layer(
            CorsLayer::new()
                .allow_origin(origins)
                .allow_methods([Method::GET, Method::POST, Method::DELETE])
                .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE])
                .expose_headers([
                    header::LOCATION,
                    header::HeaderName::from_static("x-frame-count"),
                    header::HeaderName::from_static("x-vertex-count"),
                    header::HeaderName::from_static(REPLICA_HEADER),
                ]),
        );
    }
    app.layer(middleware::from_fn_with_state(state.clone(), observe))
        .with_state(state)
}

/// The runtime `serve` runs on: `async_workers` threads for HTTP and I/O. One is
/// the default: the heavy work is elsewhere (frames on the per-core solver pool,
/// extraction on the blocking pool), and on two cores a second async worker only
/// competes with the solvers (`serve_bench`, single frames: 1,727–1,900/s, p99
/// 22.2–26.0 ms over five runs with one, 1,732–1,865/s, p99 22.9–26.3 ms over ten with
/// two; docs/decisions.md).
pub fn runtime(async_workers: usize) -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(async_workers.max(1))
        .enable_all()
        .build()
}

/// Runs `f(sessions)` on the blocking pool every `period` (store work: file or object
/// requests).
fn periodically(
    period: Duration,
    sessions: Arc<Sessions>,
    f: fn(&Arc<Sessions>),
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            let s = sessions.clone();
            let _ = tokio::task::spawn_blocking(move || f(&s)).await;
        }
    })
}

/// The service without its listener: the state, the router over it, the periodic store
/// tasks, and the demo session if one was made. [`serve`] puts it on a socket; tests and
/// the fuzzer call the router in process.
pub struct Service {
    pub state: AppState,
    pub router: Router,
    /// Created because the store was empty (`ServeConfig::demo`).
    pub demo: Option<Id>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Service {
    /// Opens the store, loads sessions and jobs, resumes their work and starts the
    /// periodic tasks (on the current runtime).
    pub async fn start(config: &ServeConfig) -> anyhow::Result<Service> {
        memory::tune();
        let metrics = Arc::new(Metrics::default());
        let backend = {
            let (root, url) = (config.data_dir.clone(), config.store_url.clone());
            tokio::task::spawn_blocking(move || storage::open(&root, url.as_deref())).await??
        };
        let store = SessionStore::open(backend.clone(), config.data_dir.join("cache"))?;
        let limits = SessionLimits {
            cache_bytes: config.cache_mb.saturating_mul(1 << 20),
            ttl: config.session_ttl,
            extract_workers: config.extract_workers,
            queue: config.queue,
            lease: config.job_lease,
            import: config.limits.import,
            extract_timeout: config.limits.extract_timeout,
        };
        let sessions = {
            let (store, limits, metrics) = (store.clone(), limits.clone(), metrics.clone());
            tokio::task::spawn_blocking(move || Sessions::load(store, limits, metrics)).await??
        };
        sessions.resume();
        let demo = if config.demo && sessions.list().is_empty() {
            let s = sessions.clone();
            let new = tokio::task::spawn_blocking(sessions::demo_session).await??;
            Some(
                s.create(new)
                    .map_err(|e| anyhow::anyhow!("demo session: {e}"))?
                    .id,
            )
        } else {
            None
        };
        let fetch = Arc::new(fetch::FetchPolicy {
            allow: config.allow_fetch.clone(),
            max_bytes: config.max_upload_mb.saturating_mul(1 << 20),
            timeout: Duration::from_secs(30),
        });
        let jobs = {
            let (root, sessions, metrics) =
                (config.data_dir.clone(), sessions.clone(), metrics.clone());
            let (fetch, secret) = (fetch.clone(), config.callback_secret.clone());
            let limits = jobs::JobLimits {
                queue: config.job_queue,
                lease: config.job_lease,
                budget: config.limits,
            };
            tokio::task::spawn_blocking(move || {
                let store = storage::JobStore::open(backend, root.join("cache").join("jobs"))
                    .map_err(|e| e.to_string())?;
                jobs::Jobs::load(store, limits, sessions, metrics, fetch, secret)
            })
            .await?
            .map_err(|e| anyhow::anyhow!("job store: {e}"))?
        };
        jobs.start();
        let state = AppState {
            sessions: sessions.clone(),
            fetch,
            metrics,
            token: config.token.as_deref().map(Arc::from),
            draining: Arc::new(AtomicBool::new(false)),
            replica: HeaderValue::from_str(jobs.owner()).expect("a replica name is hex"),
            jobs,
            limits: config.limits,
        };
        let claims = periodically(
            (config.job_lease / 3).max(Duration::from_millis(100)),
            sessions.clone(),
            |s| s.tend_extractions(),
        );
        let sweeper = periodically(
            (config.session_ttl / 10).clamp(Duration::from_millis(200), Duration::from_secs(60)),
            sessions.clone(),
            |s| s.sweep(),
        );
        let router = router(state.clone(), config);
        Ok(Service {
            state,
            router,
            demo,
            tasks: vec![claims, sweeper],
        })
    }
}

/// Runs the service until SIGTERM/SIGINT. Prints `listening on http://ADDR` on stdout
/// once the socket is bound (tests and scripts wait for that line).
pub async fn serve(config: ServeConfig) -> anyhow::Result<()> {
    let service = Service::start(&config).await?;
    let Service {
        state,
        router: app,
        demo,
        tasks,
    } = service;
    let jobs_owner = state.jobs.owner().to_string();
    let listener = tokio::net::TcpListener::bind(config.addr)
        .await
        .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", config.addr))?;
    let addr = listener.local_addr()?;
    {
        use std::io::Write;
        let mut out = std::io::stdout();
        let _ = writeln!(out, "listening on http://{addr}");
        if let Some(id) = demo {
            let _ = writeln!(
                out,
                "demo session (synthetic biped): http://{addr}/v1/sessions/{id}"
            );
        }
        let _ = out.flush();
    }
    tracing::info!(%addr, data_dir = %config.data_dir.display(), "serving");
    let draining = state.draining.clone();
    let listener = conn::Listener {
        inner: listener,
        replica: jobs_owner,
    };
    axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            shutdown_signal().await;
            draining.store(true, Relaxed);
            tracing::info!("shutting down: finishing open requests");
        })
        .await?;
    for t in tasks {
        t.abort();
    }
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
