//! Middleware of the router: the bearer token, request spans and metrics, body and
//! header sizes, the time to the response head.

use std::time::{Duration, Instant};

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::{InternalDetail, INTERNAL_MESSAGE};
use super::{ApiError, AppState, REPLICA_HEADER};
use crate::service::{metrics, Id};

/// Paths open without the bearer token: the probes and the web viewer's page (which
/// holds no data; it asks for the token and sends it with its API calls).
const OPEN_PATHS: [&str; 3] = ["/healthz", "/readyz", "/"];
const OPEN_PREFIX: &str = "/viewer/";

pub(super) async fn auth(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let Some(token) = &st.token else {
        return next.run(req).await;
    };
    let path = req.uri().path();
    if OPEN_PATHS.contains(&path)
        || path.starts_with(OPEN_PREFIX)
        || req.method() == Method::OPTIONS
    {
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

/// The response header with the request's id (also in its log lines).
pub const REQUEST_ID_HEADER: &str = "x-request-id";

/// Counts and times every request, inside a tracing span that carries its id; a 500's
/// detail is logged under that id and the client is told the id, not the detail.
pub(super) async fn observe(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let method = req.method().as_str().to_string();
    let route = metrics::route_label(req.uri().path());
    let id = Id::random().to_string();
    let span = tracing::info_span!("request", %method, path = %req.uri().path(), request_id = %id);
    let t = Instant::now();
    let mut r = {
        let _e = span.enter();
        tracing::debug!("started");
        drop(_e);
        use tracing::Instrument;
        next.run(req).instrument(span.clone()).await
    };
    if let Some(InternalDetail(detail)) = r.extensions_mut().remove::<InternalDetail>() {
        span.in_scope(|| tracing::error!(%detail, "internal error"));
        r = with_request_id(r, &id);
    }
    let secs = t.elapsed().as_secs_f64();
    st.metrics
        .request(&method, route, r.status().as_u16(), secs);
    span.in_scope(|| tracing::info!(status = r.status().as_u16(), ms = secs * 1e3, "answered"));
    let h = r.headers_mut();
    h.insert(REPLICA_HEADER, st.replica.clone());
    if let Ok(v) = HeaderValue::from_str(&id) {
        h.insert(REQUEST_ID_HEADER, v);
    }
    r
}

/// A 500 answered anew with the request id in its message (its headers kept).
fn with_request_id(r: Response, id: &str) -> Response {
    let message = format!("{INTERNAL_MESSAGE} (request id {id}; the detail is in the server log)");
    let mut out = ApiError::new(r.status(), "internal", message).into_response();
    for (k, v) in r.headers() {
        if k != header::CONTENT_TYPE && k != header::CONTENT_LENGTH && k != header::CONTENT_ENCODING
        {
            out.headers_mut().insert(k.clone(), v.clone());
        }
    }
    out
}

/// Refuses a body whose announced length is over the limit before reading any of it.
pub(super) async fn announced_length(req: Request, next: Next, limit: usize) -> Response {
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

pub(super) async fn header_size(req: Request, next: Next) -> Response {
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

pub(super) async fn timeout_json(req: Request, next: Next, limit: Duration) -> Response<Body> {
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
