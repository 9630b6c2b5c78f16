//! Accepting connections and running them under the connection settings: a time to
//! send each request head, a time a keep-alive connection may wait for its next
//! request, a time a connection may move no byte while a request is open, a cap on open connections
//! below the file-descriptor limit (with a few more kept for the probes), and a
//! deadline on shutdown after which open streams are cut.

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::Body;
use axum::http::{header, HeaderValue, Request, Response, StatusCode};
use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio::task::{AbortHandle, JoinSet};
use tower::ServiceExt as _;

use super::conn::{JsonParseErrors, Listener};
use super::Peer;

/// The connection settings (`serve` flags).
#[derive(Clone, Copy, Debug)]
pub struct ConnLimits {
    /// Time a connection has to complete a request head: from its opening for the
    /// first, from the head's first byte for the next ones.
    pub header_timeout: Duration,
    /// Time a connection may stay open between requests without a byte.
    pub keep_alive_timeout: Duration,
    /// Time a connection may move no byte either way while a request is open.
    pub idle_timeout: Duration,
    /// Open connections served; beyond them a few more are answered only on
    /// `/healthz` and `/readyz` and the rest closed at once.
    pub max_connections: usize,
    /// After a shutdown signal, how long open requests may take before they are cut.
    pub shutdown_timeout: Duration,
}

/// Connections past the cap that still get an answer: the probes', one request each.
pub const PROBE_CONNECTIONS: usize = 32;

/// The header timeout of a connection past the cap: a probe sends its request at
/// once, and a silent connection must not keep a probe's place for long.
const PROBE_HEADER_TIMEOUT: Duration = Duration::from_millis(500);

/// Pause after a failed accept (out of descriptors: let connections close first).
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// Connections closed between allocator trims (a flood's buffers go back to the system).
const TRIM_EVERY: usize = 512;

/// The most connections this process can hold: `wanted`, below the descriptor limit
/// with room for the store's files and the solvers.
pub fn connection_cap(wanted: usize) -> usize {
    const RESERVED: u64 = 256;
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct it is given.
    let soft = if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } == 0 {
        lim.rlim_cur
    } else {
        1024
    };
    let fits = soft
        .saturating_sub(RESERVED + PROBE_CONNECTIONS as u64)
        .max(16) as usize;
    wanted.min(fits)
}

/// Serves `app` on `listener` until `shutdown`; then stops accepting, lets open
/// requests finish for `limits.shutdown_timeout`, and cuts what is left (returning
/// whether anything was cut).
pub async fn serve(
    listener: Listener,
    app: Router,
    limits: ConnLimits,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<bool> {
    let open = Arc::new(AtomicUsize::new(0));
    let closed = Arc::new(AtomicUsize::new(0));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut conns = JoinSet::new();
    let mut silent = Silent::new();
    let cap = connection_cap(limits.max_connections);
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        while conns.try_join_next().is_some() {}
        let (tcp, addr) = tokio::select! {
            a = listener.inner.accept() => match a {
                Ok(a) => a,
                Err(e) => {
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let n = open.load(Relaxed);
        let probes_only = n >= cap;
        if probes_only && !make_room(&mut silent, n >= cap + PROBE_CONNECTIONS) {
            drop(tcp);
            continue;
        }
        let heard = probes_only.then(|| Arc::new(AtomicBool::new(false)));
        let io = listener.wrap(tcp);
        let conn = Conn {
            app: app.clone(),
            peer: Peer(addr.ip()),
            heard: heard.clone(),
            limits,
            count: Counted::new(&open, &closed),
        };
        let handle = conns.spawn(conn.run(io, stop_rx.clone()));
        if let Some(heard) = heard {
            silent.push_back((handle, heard));
        }
    }
    drop(listener);
    tracing::info!(
        open = open.load(Relaxed),
        seconds = limits.shutdown_timeout.as_secs_f64(),
        "shutting down: finishing open requests"
    );
    let _ = stop_tx.send(true);
    let finished = tokio::time::timeout(limits.shutdown_timeout, async {
        while conns.join_next().await.is_some() {}
    })
    .await;
    if finished.is_err() {
        tracing::warn!(
            open = open.load(Relaxed),
            "shutdown deadline passed: cutting the open connections"
        );
        conns.abort_all();
        while conns.join_next().await.is_some() {}
    }
    Ok(finished.is_err())
}

/// Connections past the cap that have sent nothing yet, oldest first, with the flag
/// their first byte sets.
type Silent = VecDeque<(AbortHandle, Arc<AtomicBool>)>;

/// Whether a connection past the cap may be served: while the probe slots are not
/// all taken (`full` false), or by taking the place of the oldest that has not said a
/// word, so that a flood of silent connections cannot keep a probe behind it out.
fn make_room(silent: &mut Silent, full: bool) -> bool {
    silent.retain(|(h, heard)| !h.is_finished() && !heard.load(Relaxed));
    if !full {
        return true;
    }
    match silent.pop_front() {
        Some((oldest, _)) => {
            oldest.abort();
            true
        }
        None => false,
    }
}

/// Whether a connection past the cap sends a byte within its header timeout
/// (peeked: it stays queued for hyper); until it does it may be closed for a newer one.
async fn speaks(tcp: &TcpStream) -> bool {
    let mut first = [0u8; 1];
    let heard = tokio::time::timeout(PROBE_HEADER_TIMEOUT, tcp.peek(&mut first)).await;
    matches!(heard, Ok(Ok(n)) if n > 0)
}

/// One accepted connection and what it needs to run.
struct Conn {
    app: Router,
    peer: Peer,
    /// Past the cap (served the probes only): set when it has sent its first byte.
    heard: Option<Arc<AtomicBool>>,
    limits: ConnLimits,
    /// Counted open from its accept (so that one aborted before it ran is counted out).
    count: Counted,
}

impl Conn {
    async fn run(
        self,
        io: JsonParseErrors<TcpStream>,
        mut stop: tokio::sync::watch::Receiver<bool>,
    ) {
        let Conn {
            app,
            peer,
            heard,
            limits,
            count: _count,
        } = self;
        let start = tokio::time::Instant::now();
        let probes_only = heard.is_some();
        if let Some(heard) = heard {
            if !speaks(io.get_ref()).await {
                return;
            }
            heard.store(true, Relaxed);
        }
        let phase = Arc::new(Phase::default());
        let counted = phase.clone();
        let service = hyper::service::service_fn(move |mut req: Request<Incoming>| {
            let active = Active::new(counted.clone(), start);
            req.extensions_mut().insert(peer);
            let app = app.clone();
            async move {
                let r = if probes_only && !matches!(req.uri().path(), "/healthz" | "/readyz") {
                    over_capacity()
                } else {
                    match app.oneshot(req.map(Body::new)).await {
                        Ok(r) => r,
                        Err(never) => match never {},
                    }
                };
                Ok::<_, std::convert::Infallible>(r.map(|inner| Counting {
                    inner,
                    _active: active,
                }))
            }
        });
        let mut builder = hyper::server::conn::http1::Builder::new();
        // The header timeout is [`Timed`]'s (hyper's would run from the end of the
        // previous answer and so close idle keep-alive connections at it).
        builder.timer(TokioTimer::new()).keep_alive(!probes_only);
        builder.header_read_timeout(None);
        let limits = if probes_only {
            ConnLimits {
                header_timeout: PROBE_HEADER_TIMEOUT,
                ..limits
            }
        } else {
            limits
        };
        let io = Timed::new(io, limits, phase, start);
        let conn = builder.serve_connection(TokioIo::new(io), service);
        let mut conn = std::pin::pin!(conn);
        loop {
            tokio::select! {
                r = conn.as_mut() => {
                    if let Err(e) = r {
                        tracing::debug!(error = %e, "connection ended");
                    }
                    return;
                }
                changed = stop.changed() => {
                    if changed.is_err() || *stop.borrow() {
                        conn.as_mut().graceful_shutdown();
                        // Then only the connection's own end is awaited.
                        if let Err(e) = conn.as_mut().await {
                            tracing::debug!(error = %e, "connection ended");
                        }
                        return;
                    }
                }
            }
        }
    }
}

/// The answer past the connection cap to anything but the probes.
fn over_capacity() -> Response<Body> {
    let body = serde_json::json!({"error": {
        "code": "too_many_connections",
        "message": "the server holds as many connections as --max-connections allows; retry shortly",
    }})
    .to_string();
    let mut r = Response::new(Body::from(body));
    *r.status_mut() = StatusCode::SERVICE_UNAVAILABLE;
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    h.insert(header::RETRY_AFTER, HeaderValue::from(1));
    h.insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}

/// Counts a connection open while it lives; every [`TRIM_EVERY`] closes returns
/// freed memory to the system.
struct Counted {
    open: Arc<AtomicUsize>,
    closed: Arc<AtomicUsize>,
}

impl Counted {
    fn new(open: &Arc<AtomicUsize>, closed: &Arc<AtomicUsize>) -> Counted {
        open.fetch_add(1, Relaxed);
        Counted {
            open: open.clone(),
            closed: closed.clone(),
        }
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.open.fetch_sub(1, Relaxed);
        if self.closed.fetch_add(1, Relaxed) % TRIM_EVERY == TRIM_EVERY - 1 {
            tokio::task::spawn_blocking(crate::service::memory::trim);
        }
    }
}

/// Where a connection is between its requests: how many are open (the service
/// counts them in, their answers' bodies count them out when dropped) and when the
/// last one ended. [`Timed`] reads it to pick the timeout that applies.
#[derive(Default)]
struct Phase {
    active: AtomicUsize,
    /// Microseconds since the connection's start when the last request ended (0:
    /// none has yet).
    idle_since_us: std::sync::atomic::AtomicU64,
    /// The connection's task, woken when a request ends so that its timer is set to
    /// the phase it is in now.
    waker: futures_util::task::AtomicWaker,
}

/// Counts a request open until its answer's body is dropped (written or abandoned).
struct Active {
    phase: Arc<Phase>,
    start: tokio::time::Instant,
}

impl Active {
    fn new(phase: Arc<Phase>, start: tokio::time::Instant) -> Active {
        phase.active.fetch_add(1, Relaxed);
        Active { phase, start }
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        let us = self.start.elapsed().as_micros() as u64;
        self.phase.idle_since_us.store(us.max(1), Relaxed);
        self.phase.active.fetch_sub(1, Relaxed);
        self.phase.waker.wake();
    }
}

/// A response body that keeps its request counted as open while it lives.
struct Counting {
    inner: Body,
    _active: Active,
}

impl http_body::Body for Counting {
    type Data = bytes::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// A connection that fails with `TimedOut` when the timeout of its phase passes: with
/// a request open, `idle` without a byte either way; between requests, `keep_alive`
/// without a byte, or `header` from the first byte of the next request without its
/// head being complete (hyper calls the service once it is).
struct Timed<T> {
    inner: T,
    limits: ConnLimits,
    phase: Arc<Phase>,
    start: tokio::time::Instant,
    /// The last byte moved, and the first byte read since the connection went idle.
    last_byte: tokio::time::Instant,
    head_started: Option<tokio::time::Instant>,
    sleep: Pin<Box<tokio::time::Sleep>>,
}

impl<T> Timed<T> {
    fn new(
        inner: T,
        limits: ConnLimits,
        phase: Arc<Phase>,
        start: tokio::time::Instant,
    ) -> Timed<T> {
        Timed {
            inner,
            limits,
            phase,
            start,
            last_byte: start,
            head_started: None,
            sleep: Box::pin(tokio::time::sleep_until(start + limits.header_timeout)),
        }
    }

    /// The deadline of the phase the connection is in.
    fn deadline(&mut self) -> tokio::time::Instant {
        if self.phase.active.load(Relaxed) > 0 {
            self.head_started = None;
            return self.last_byte + self.limits.idle_timeout;
        }
        let since_us = self.phase.idle_since_us.load(Relaxed);
        let idle_since = self.start + Duration::from_micros(since_us);
        match self.head_started {
            Some(t) if t >= idle_since => t + self.limits.header_timeout,
            // A fresh connection has the header timeout to send its first head.
            _ if since_us == 0 => self.start + self.limits.header_timeout,
            _ => {
                self.head_started = None;
                idle_since.max(self.last_byte) + self.limits.keep_alive_timeout
            }
        }
    }

    fn read_bytes(&mut self) {
        let now = tokio::time::Instant::now();
        self.last_byte = now;
        if self.phase.active.load(Relaxed) == 0 && self.head_started.is_none() {
            self.head_started = Some(now);
        }
    }

    /// A write's outcome: bytes written count as movement; `Pending` waits under the
    /// phase's deadline.
    fn wrote(
        &mut self,
        r: Poll<std::io::Result<usize>>,
        cx: &mut Context<'_>,
    ) -> Poll<std::io::Result<usize>> {
        match r {
            Poll::Ready(r) => {
                if matches!(r, Ok(n) if n > 0) {
                    self.last_byte = tokio::time::Instant::now();
                }
                Poll::Ready(r)
            }
            Poll::Pending => self.pending(cx),
        }
    }

    /// `Pending` from the inner stream: an error once the phase's deadline passed.
    fn pending<R>(&mut self, cx: &mut Context<'_>) -> Poll<std::io::Result<R>> {
        self.phase.waker.register(cx.waker());
        let deadline = self.deadline();
        if self.sleep.deadline() != deadline {
            self.sleep.as_mut().reset(deadline);
        }
        match self.sleep.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "the connection's header, keep-alive or idle timeout passed",
            ))),
            Poll::Pending => Poll::Pending,
        }
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Timed<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.inner).poll_read(cx, buf) {
            Poll::Ready(r) => {
                if buf.filled().len() > before {
                    self.read_bytes();
                }
                Poll::Ready(r)
            }
            Poll::Pending => self.pending(cx),
        }
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Timed<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, buf);
        self.wrote(r, cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        self.wrote(r, cx)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match Pin::new(&mut self.inner).poll_flush(cx) {
            Poll::Ready(r) => Poll::Ready(r),
            Poll::Pending => self.pending(cx),
        }
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}
