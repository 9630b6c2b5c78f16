//! Session routes: create (an upload), list, get, delete, components, mesh.

use std::collections::HashMap;

use axum::body::Body;
use axum::extract::{Path, Query, Request, State};
use axum::http::{header, HeaderMap, Response, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use serde::Deserialize;

use super::request::{accepted, parse_id};
use super::upload::{accept_upload, upload_parts};
use super::views::{ComponentsView, MeshView, SessionList};
use super::{ApiError, AppState};
use crate::service::sessions::SessionView;

/// `POST /v1/sessions`: an upload (see [`upload_parts`]), imported now, extracted later.
pub async fn create_session(
    State(st): State<AppState>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    req: Request,
) -> Result<Response<Body>, ApiError> {
    let parts = upload_parts(&st, query, &headers, req).await?;
    let s = accept_upload(&st, parts).await?;
    Ok(accepted(
        st.sessions.view(&s),
        Some(&format!("/v1/sessions/{}", s.id)),
    ))
}

pub async fn list_sessions(State(st): State<AppState>) -> Json<SessionList> {
    let sessions = st
        .sessions
        .list()
        .iter()
        .map(|s| st.sessions.view(s))
        .collect();
    Json(SessionList { sessions })
}

pub async fn get_session(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<SessionView>, ApiError> {
    let s = st.sessions.get(parse_id(&id)?)?;
    Ok(Json(st.sessions.view(&s)))
}

pub async fn delete_session(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let id = parse_id(&id)?;
    let sessions = st.sessions.clone();
    tokio::task::spawn_blocking(move || sessions.delete(id))
        .await
        .map_err(|e| ApiError::internal(format!("delete task: {e}")))??;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Deserialize)]
pub struct ComponentsQuery {
    format: Option<String>,
}

pub async fn components(
    State(st): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<ComponentsQuery>,
) -> Result<Response<Body>, ApiError> {
    let s = st.sessions.get(parse_id(&id)?)?;
    let p = st.sessions.prepared(&s).await?;
    match q.format.as_deref().unwrap_or("json") {
        "json" => Ok(Json(ComponentsView::of(&p.config)).into_response()),
        "glb" => {
            let bytes = tokio::task::spawn_blocking(move || p.config.colors_glb(&p.set))
                .await
                .map_err(|e| ApiError::internal(format!("export task: {e}")))?;
            Ok(([(header::CONTENT_TYPE, "model/gltf-binary")], bytes).into_response())
        }
        other => Err(ApiError::bad_request(format!(
            "format '{other}': expected json or glb"
        ))),
    }
}

/// `GET /v1/sessions/{id}/mesh`: the uploaded connectivity and each triangle's part (the
/// web viewer draws frames with it).
pub async fn mesh(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response<Body>, ApiError> {
    let s = st.sessions.get(parse_id(&id)?)?;
    let p = st.sessions.prepared(&s).await?;
    Ok(Json(MeshView::of(&p.set, &p.config)).into_response())
}
