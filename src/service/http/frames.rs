//! Frame routes: in-betweens of two poses, blends, keyframe animations.

use axum::body::{Body, Bytes};
use std::net::{IpAddr, Ipv4Addr};

use axum::extract::{Extension, Path, Query, State};
use axum::http::{header, Response};
use axum::response::IntoResponse;
use serde::Deserialize;

use super::request::{json_body, list, number, parse_id};
use super::{ApiError, AppState, Peer};
use crate::interp::{Cancel, CancelOnDrop};
use crate::service::frames::{self, AnimationPlan, FrameFormat, FramePlan, RigPlan, Run};
use crate::service::sessions::Prepared;
use crate::service::work::{self, Hold};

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
    peer: Option<Extension<Peer>>,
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
    let (run, hold) = admit(
        &st,
        peer,
        &p,
        work::frames_work(&p, &plan, method),
        "the request",
    )?;
    super::stream::stream(p, st.metrics.clone(), plan, method, format, run, hold).await
}

/// A request's work priced against `--max-request-work`, booked for its client against
/// `--max-client-work`, and the run it goes on (its lane by size; stopped when the
/// session is deleted or the returned token raised).
fn admit(
    st: &AppState,
    peer: Option<Extension<Peer>>,
    p: &Prepared,
    work: u64,
    what: &str,
) -> Result<(Run, Hold), ApiError> {
    work::check_request(work, st.limits.max_request_work, what)?;
    let client = peer.map_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED), |Extension(Peer(ip))| ip);
    let hold = st.ledger.hold(client, work)?;
    let cancel = Cancel::new().with(p.deleted.clone());
    Ok((Run::new(work, cancel), hold))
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
    peer: Option<Extension<Peer>>,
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
    let (run, hold) = admit(
        &st,
        peer,
        &p,
        work::frames_work(&p, &plan, method),
        "the blend",
    )?;
    super::stream::stream(p, st.metrics.clone(), plan, method, format, run, hold).await
}

/// `POST /v1/sessions/{id}/animation`: keyframes → one glb with a morph animation.
pub async fn animation(
    State(st): State<AppState>,
    peer: Option<Extension<Peer>>,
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
    let work = work::animation_work(&p, &plan, method);
    let (run, _hold) = admit(&st, peer, &p, work, "the animation")?;
    let metrics = st.metrics.clone();
    // Dropped with this future (the client went away, the deadline passed): the
    // render stops at its next frame or refinement step.
    let _stop = CancelOnDrop(run.cancel.clone());
    let cancel = run.cancel;
    let glb = frames::on_lane(run.lane, move || plan.render(&p, method, &metrics, &cancel)).await?;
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
    peer: Option<Extension<Peer>>,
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
    let work = work::rig_work(p.interp.vertex_count(), p.interp.pose_count());
    let (run, _hold) = admit(&st, peer, &p, work, "the rig")?;
    let _stop = CancelOnDrop(run.cancel.clone());
    let cancel = run.cancel;
    let glb = frames::on_lane(run.lane, move || plan.render(&p, &cancel)).await?;
    Ok(([(header::CONTENT_TYPE, "model/gltf-binary")], glb).into_response())
}
