//! Frame routes: in-betweens of two poses, blends, keyframe animations.

use axum::body::{Body, Bytes};
use axum::extract::{Path, Query, State};
use axum::http::{header, Response};
use axum::response::IntoResponse;
use serde::Deserialize;

use super::request::{json_body, list, number, parse_id};
use super::{ApiError, AppState};
use crate::service::frames::{self, AnimationPlan, FrameFormat, FramePlan, RigPlan};

#[derive(Deserialize)]
pub struct FramesQuery {
    from: Option<String>,
    to: Option<String>,
    deltas: Option<String>,
    count: Option<String>,
    method: Option<String>,
    refine: Option<String>,
    format: Option<String>,
}

/// `GET /v1/sessions/{id}/frames?from=&to=&deltas=|count=&method=&refine=&format=`.
pub async fn frames(
    State(st): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<FramesQuery>,
) -> Result<Response<Body>, ApiError> {
    let id = parse_id(&id)?;
    // An empty value (`deltas=`) is an absent one, as forms send them.
    let given = |v: Option<String>| v.filter(|v| !v.is_empty());
    let q = FramesQuery {
        from: given(q.from),
        to: given(q.to),
        deltas: given(q.deltas),
        count: given(q.count),
        method: given(q.method),
        refine: given(q.refine),
        format: given(q.format),
    };
    let refine = q
        .refine
        .as_deref()
        .map(|r| number::<usize>("refine", r))
        .transpose()?;
    let method = frames::parse_interpolation(q.method.as_deref(), refine)?;
    let format = FrameFormat::parse(q.format.as_deref())?;
    let need = |name: &str, v: &Option<String>| {
        v.as_deref()
            .ok_or_else(|| ApiError::bad_request(format!("'{name}' is required")))
            .and_then(|v| number::<usize>(name, v))
    };
    let (from, to) = (need("from", &q.from)?, need("to", &q.to)?);
    let count = q
        .count
        .as_deref()
        .map(|c| number::<usize>("count", c))
        .transpose()?;
    let listed = q
        .deltas
        .as_deref()
        .map(|d| list::<f64>("deltas", d))
        .transpose()?;
    let deltas = frames::pair_deltas(count, listed, st.limits.max_frames)?;
    let s = st.sessions.get(id)?;
    let p = st.sessions.prepared(&s).await?;
    let plan = FramePlan::Pair { from, to, deltas };
    plan.check(p.interp.pose_count(), st.limits.max_frames)?;
    super::stream::stream(p, st.metrics.clone(), plan, method, format).await
}

/// One weight vector or a list of them.
#[derive(Deserialize)]
#[serde(untagged)]
pub enum Weights {
    One(Vec<f64>),
    Many(Vec<Vec<f64>>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlendBody {
    weights: Weights,
    method: Option<String>,
    #[serde(default, deserialize_with = "crate::service::integral::optional")]
    refine: Option<usize>,
    format: Option<String>,
}

pub async fn blend(
    State(st): State<AppState>,
    Path(id): Path<String>,
    body: Bytes,
) -> Result<Response<Body>, ApiError> {
    let id = parse_id(&id)?;
    let b: BlendBody = json_body(&body)?;
    let method = frames::parse_interpolation(b.method.as_deref(), b.refine)?;
    let format = FrameFormat::parse(b.format.as_deref())?;
    let weights = match b.weights {
        Weights::One(w) => vec![w],
        Weights::Many(w) => w,
    };
    let s = st.sessions.get(id)?;
    let p = st.sessions.prepared(&s).await?;
    let plan = FramePlan::Blend { weights };
    plan.check(p.interp.pose_count(), st.limits.max_frames)?;
    super::stream::stream(p, st.metrics.clone(), plan, method, format).await
}

/// `POST /v1/sessions/{id}/animation`: keyframes → one glb with a morph animation.
pub async fn animation(
    State(st): State<AppState>,
    Path(id): Path<String>,
    body: Bytes,
) -> Result<Response<Body>, ApiError> {
    let id = parse_id(&id)?;
    let plan: AnimationPlan = json_body(&body)?;
    let method = plan.check(&st.limits)?;
    let s = st.sessions.get(id)?;
    let p = st.sessions.prepared(&s).await?;
    let layout = p.set.layout();
    plan.check_session(
        p.interp.pose_count(),
        layout.vertex_count,
        layout.triangles.len() * 3,
        &st.limits,
    )?;
    let metrics = st.metrics.clone();
    let never = std::sync::atomic::AtomicBool::new(false);
    let glb = tokio::task::spawn_blocking(move || plan.render(&p, method, &metrics, &never))
        .await
        .map_err(|e| ApiError::internal(format!("animation task: {e}")))??
        .unwrap_or_default();
    Ok(([(header::CONTENT_TYPE, "model/gltf-binary")], glb).into_response())
}

#[derive(Deserialize)]
pub struct RigQuery {
    keys: Option<String>,
    frames: Option<String>,
    fps: Option<String>,
}

/// `GET /v1/sessions/{id}/rig?keys=&frames=&fps=`: the rig glb.
pub async fn rig(
    State(st): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<RigQuery>,
) -> Result<Response<Body>, ApiError> {
    let id = parse_id(&id)?;
    let keys = q
        .keys
        .as_deref()
        .filter(|k| !k.is_empty())
        .ok_or_else(|| ApiError::bad_request("'keys' is required"))?;
    let plan = RigPlan {
        keys: list::<usize>("keys", keys)?,
        frames: match q.frames.as_deref().filter(|f| !f.is_empty()) {
            Some(f) => number::<usize>("frames", f)?,
            None => return Err(ApiError::bad_request("'frames' is required")),
        },
        fps: q
            .fps
            .as_deref()
            .filter(|f| !f.is_empty())
            .map(|f| number::<f64>("fps", f))
            .transpose()?,
    };
    plan.check(&st.limits)?;
    let s = st.sessions.get(id)?;
    let p = st.sessions.prepared(&s).await?;
    plan.check_session(p.interp.pose_count())?;
    let glb = tokio::task::spawn_blocking(move || plan.render(&p))
        .await
        .map_err(|e| ApiError::internal(format!("rig task: {e}")))??;
    Ok(([(header::CONTENT_TYPE, "model/gltf-binary")], glb).into_response())
}
