//! The HTTP layer: the router and its endpoint table, middleware, the JSON error shape,
//! and the handlers — thin layers over sessions, jobs and frames. Only this layer knows
//! HTTP status codes.

mod conn;
mod error;
mod frames;
mod jobs;
mod listen;
mod middleware;
mod probes;
mod request;
mod sessions;
mod state;
mod stream;
mod upload;
mod viewer;
mod views;

use axum::extract::DefaultBodyLimit;
use axum::http::{header, HeaderValue, Method};
use axum::middleware as mw;
use axum::routing::{delete, get, post, MethodRouter};
use axum::Router;
use tower_http::compression::predicate::{NotForContentType, Predicate, SizeAbove};
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};

pub use conn::Listener;
pub use error::ApiError;
pub use listen::{serve as serve_connections, ConnLimits};
pub use state::{AppState, Peer, REPLICA_HEADER};

use super::config::ServeConfig;

/// Every route: (method, path, handler). The router is built from this table and the
/// OpenAPI test reads it, so the two cannot drift apart silently.
fn endpoints() -> Vec<(Method, &'static str, MethodRouter<AppState>)> {
    use frames::*;
    use jobs::*;
    use probes::*;
    use sessions::*;
    vec![
        (Method::GET, "/", get(viewer::page)),
        (Method::GET, "/viewer/{*path}", get(viewer::asset)),
        (Method::GET, "/healthz", get(healthz)),
        (Method::GET, "/readyz", get(readyz)),
        (Method::GET, "/metrics", get(metrics)),
        (Method::GET, "/v1/openapi.yaml", get(openapi)),
        (Method::GET, "/v1/sessions", get(list_sessions)),
        (Method::POST, "/v1/sessions", post(create_session)),
        (Method::GET, "/v1/sessions/{id}", get(get_session)),
        (Method::DELETE, "/v1/sessions/{id}", delete(delete_session)),
        (Method::GET, "/v1/sessions/{id}/components", get(components)),
        (Method::GET, "/v1/sessions/{id}/mesh", get(mesh)),
        (Method::GET, "/v1/sessions/{id}/frames", get(frames)),
        (Method::POST, "/v1/sessions/{id}/blend", post(blend)),
        (Method::POST, "/v1/sessions/{id}/animation", post(animation)),
        (Method::GET, "/v1/sessions/{id}/rig", get(rig)),
        (Method::GET, "/v1/jobs", get(list_jobs)),
        (Method::POST, "/v1/jobs", post(create_job)),
        (Method::GET, "/v1/jobs/{id}", get(get_job)),
        (Method::DELETE, "/v1/jobs/{id}", delete(delete_job)),
        (Method::GET, "/v1/jobs/{id}/result", get(job_result)),
    ]
}

/// The (method, path) pairs the router serves, as in `api/openapi.yaml` (which writes
/// the router's catch-all `{*path}` as `{path}`).
pub fn route_table() -> Vec<(String, String)> {
    endpoints()
        .into_iter()
        .map(|(m, p, _)| (m.as_str().to_ascii_lowercase(), p.replace("{*", "{")))
        .collect()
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
        .fallback(request::fallback)
        .layer(DefaultBodyLimit::max(max_body))
        .layer(mw::from_fn(move |req, next| {
            middleware::announced_length(req, next, max_body)
        }))
        .layer(mw::from_fn(move |req, next| {
            middleware::timeout_json(req, next, limit)
        }))
        .layer(mw::from_fn_with_state(state.clone(), middleware::auth))
        .layer(mw::from_fn(middleware::header_size))
        .layer(mw::map_response(error::json_errors))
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
    app.layer(mw::from_fn_with_state(state.clone(), middleware::observe))
        .with_state(state)
}
