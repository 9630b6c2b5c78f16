//! The running service: the store opened, sessions and jobs loaded and resumed, the
//! periodic store tasks, and the socket.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;

use axum::http::HeaderValue;
use axum::Router;

use super::config::ServeConfig;
use super::error::ServiceError;
use super::http::{self, AppState};
use super::storage::{self, SessionStore, StoreError};
use super::{fetch, jobs, memory, sessions, Id, Metrics, SessionLimits, Sessions};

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
    pub async fn start(config: &ServeConfig) -> Result<Service, ServeError> {
        memory::tune();
        let metrics = Arc::new(Metrics::default());
        let backend = {
            let (root, url) = (config.data_dir.clone(), config.store_url.clone());
            tokio::task::spawn_blocking(move || storage::open(&root, url.as_deref())).await??
        };
        let store = SessionStore::open(backend.clone(), config.data_dir.join("cache"))?;
        let limits = SessionLimits::of(config);
        let sessions = {
            let (store, limits, metrics) = (store.clone(), limits.clone(), metrics.clone());
            tokio::task::spawn_blocking(move || Sessions::load(store, limits, metrics)).await??
        };
        sessions.resume();
        let demo = if config.demo && sessions.list().is_empty() {
            let s = sessions.clone();
            let new = tokio::task::spawn_blocking(sessions::demo_session).await?;
            Some(
                s.create(new.map_err(ServeError::Demo)?)
                    .map_err(ServeError::Demo)?
                    .id,
            )
        } else {
            None
        };
        let fetch = Arc::new(fetch::FetchPolicy {
            allow: config.allow_fetch.clone(),
            max_bytes: config.max_upload_mb.saturating_mul(1 << 20),
            timeout: fetch::FETCH_TIMEOUT,
            slots: Some(Arc::new(tokio::sync::Semaphore::new(
                config.max_fetches.max(1),
            ))),
            spool: Some(config.data_dir.join("cache").join("fetch")),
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
            .map_err(ServeError::Jobs)?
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
            ledger: super::work::Ledger::new(config.limits.max_client_work),
        };
        let claims = periodically(
            (config.job_lease / 3).max(MIN_TICK),
            sessions.clone(),
            |s| s.tend_extractions(),
        );
        let sweeper = periodically(
            (config.session_ttl / 10).clamp(Duration::from_millis(200), Duration::from_secs(60)),
            sessions.clone(),
            |s| s.sweep(),
        );
        let router = http::router(state.clone(), config);
        Ok(Service {
            state,
            router,
            demo,
            tasks: vec![claims, sweeper],
        })
    }
}

/// Why the service could not start or stopped serving.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("the store: {0}")]
    Store(#[from] StoreError),
    #[error("the job store: {0}")]
    Jobs(String),
    #[error("the demo session: {0}")]
    Demo(ServiceError),
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("serving: {0}")]
    Io(#[from] std::io::Error),
    #[error("a start-up task failed: {0}")]
    Task(#[from] tokio::task::JoinError),
}

/// Connections the kernel completes ahead of `accept`: a burst (a flood, many clients
/// at once) waits there instead of having its SYNs dropped and resent a second later
/// (the kernel caps it at `net.core.somaxconn`).
const ACCEPT_BACKLOG: u32 = 1024;

fn bind(addr: std::net::SocketAddr) -> std::io::Result<tokio::net::TcpListener> {
    let socket = if addr.is_ipv4() {
        tokio::net::TcpSocket::new_v4()?
    } else {
        tokio::net::TcpSocket::new_v6()?
    };
    socket.set_reuseaddr(true)?;
    socket.bind(addr)?;
    socket.listen(ACCEPT_BACKLOG)
}

/// Runs the service on `config.addr` until SIGTERM/SIGINT, and prints
/// `listening on http://ADDR` on stdout once it serves (tests and scripts wait for that
/// line), then the viewer's link: to the demo session if one was made.
pub async fn serve(config: ServeConfig) -> Result<(), ServeError> {
    let listener = bind(config.addr).map_err(|source| ServeError::Listen {
        addr: config.addr,
        source,
    })?;
    let service = Service::start(&config).await?;
    let addr = listener.local_addr()?;
    {
        use std::io::Write;
        let mut out = std::io::stdout();
        let _ = writeln!(out, "listening on http://{addr}");
        match service.demo {
            Some(id) => writeln!(
                out,
                "viewer: http://{addr}/#session={id} (the demo session, a synthetic biped; \
                 its JSON: http://{addr}/v1/sessions/{id})"
            ),
            None => writeln!(out, "viewer: http://{addr}/"),
        }
        .ok();
        let _ = out.flush();
    }
    service.run(listener, &config, shutdown_signal()).await
}

/// Runs the service on `listener` until `shutdown` resolves, then finishes the open
/// requests (tests run it in process on 127.0.0.1:0).
pub async fn serve_on(
    listener: tokio::net::TcpListener,
    config: &ServeConfig,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    Service::start(config)
        .await?
        .run(listener, config, shutdown)
        .await
}

impl Service {
    /// Serves on `listener` until `shutdown`, then finishes the open requests and stops
    /// the periodic tasks.
    async fn run(
        self,
        listener: tokio::net::TcpListener,
        config: &ServeConfig,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> Result<(), ServeError> {
        let Service {
            state,
            router: app,
            tasks,
            ..
        } = self;
        let addr = listener.local_addr()?;
        tracing::info!(%addr, data_dir = %config.data_dir.display(), "serving");
        let (draining, jobs) = (state.draining.clone(), state.jobs.clone());
        let listener = http::Listener {
            inner: listener,
            replica: state.jobs.owner().to_string(),
        };
        let limits = config.connections;
        let signalled = async move {
            shutdown.await;
            draining.store(true, Relaxed);
            // A running job stops at once and releases its lease: another replica
            // takes it over instead of waiting for the lease to expire.
            tokio::spawn(async move { jobs.release(limits.shutdown_timeout).await });
        };
        let cut = http::serve_connections(listener, app, limits, signalled).await?;
        if cut {
            tracing::warn!("stopped at the shutdown deadline");
        }
        state.jobs.release(RELEASE_WAIT).await;
        for t in tasks {
            t.abort();
        }
        Ok(())
    }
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

/// How long a stopped service waits for its running job to release its lease (the
/// job stops within one slice of its work).
const RELEASE_WAIT: Duration = Duration::from_secs(2);

/// The shortest period of the store tasks (claims are renewed every third of the lease;
/// a test's lease of a few hundred milliseconds must not spin them).
const MIN_TICK: Duration = Duration::from_millis(100);

impl SessionLimits {
    /// The session manager's part of the settings.
    fn of(config: &ServeConfig) -> SessionLimits {
        SessionLimits {
            cache_bytes: config.cache_mb.saturating_mul(1 << 20),
            ttl: config.session_ttl,
            extract_workers: config.extract_workers,
            queue: config.queue,
            lease: config.job_lease,
            import: config.limits.import,
            extract_timeout: config.limits.extract_timeout,
        }
    }
}
