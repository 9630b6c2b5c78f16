//! Probes and documents: `/healthz`, `/readyz`, `/metrics`, `/v1/openapi.yaml`.

use std::sync::atomic::Ordering::Relaxed;

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use axum::Json;

use super::views::{Health, Ready};
use super::{ApiError, AppState};

pub async fn healthz(State(st): State<AppState>) -> Json<Health> {
    Json(Health {
        status: "ok",
        replica: st.jobs.owner().to_string(),
    })
}

pub async fn readyz(State(st): State<AppState>) -> Result<Json<Ready>, ApiError> {
    if st.draining.load(Relaxed) {
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "draining",
            "shutting down",
        ));
    }
    let store = st.sessions.store().clone();
    let ok = tokio::task::spawn_blocking(move || store.writable())
        .await
        .unwrap_or(false);
    if !ok {
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "store_unwritable",
            "the data directory does not accept writes",
        ));
    }
    Ok(Json(Ready { status: "ready" }))
}

pub async fn metrics(State(st): State<AppState>) -> impl IntoResponse {
    let body = st.metrics.render(
        &st.sessions.counts(),
        &st.jobs.counts(),
        st.sessions.cache_bytes(),
        st.sessions.cached_count(),
    );
    (
        [(header::CONTENT_TYPE, crate::service::metrics::CONTENT_TYPE)],
        body,
    )
}

pub async fn openapi() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/yaml")],
        crate::service::OPENAPI,
    )
}
