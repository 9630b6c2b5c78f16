//! The HTTP handlers: thin layers over the library calls, through [`Sessions`].

use std::collections::HashMap;
use std::sync::atomic::Ordering::Relaxed;

use axum::body::{Body, Bytes};
use axum::extract::{FromRequest, Multipart, Path, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Response, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use serde::Deserialize;
use serde_json::{json, Value};

use super::{ApiError, AppState};
use crate::mesh::import::ImportOptions;
use crate::mms::ExtractParams;
use crate::service::error::ServiceError;
use crate::service::frames::{self, AnimationPlan, FrameFormat, FramePlan};
use crate::service::id::Id;
use crate::service::sessions::{accept, check_buffer_name, Upload};

pub async fn healthz(State(st): State<AppState>) -> Json<Value> {
    Json(json!({"status": "ok", "replica": st.jobs.owner()}))
}

pub async fn readyz(State(st): State<AppState>) -> Result<Json<Value>, ApiError> {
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
    Ok(Json(json!({"status": "ready"})))
}

pub async fn metrics(State(st): State<AppState>) -> impl IntoResponse {
    let body = st.metrics.render(
        &st.sessions.counts(),
        &st.jobs.counts(),
        st.sessions.cache_bytes(),
        st.sessions.cached_count(),
    );
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body)
}

pub async fn openapi() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/yaml")],
        crate::service::OPENAPI,
    )
}

fn parse_id(s: &str) -> Result<Id, ApiError> {
    Id::parse(s).map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, "bad_id", e.to_string()))
}

// ---------------------------------------------------------------- session options

fn list<T: std::str::FromStr>(name: &str, v: &str) -> Result<Vec<T>, ApiError> {
    v.split(',')
        .map(|x| {
            x.trim()
                .parse()
                .map_err(|_| ApiError::bad_request(format!("{name}: '{x}' is not a valid number")))
        })
        .collect()
}

fn number<T: std::str::FromStr>(name: &str, v: &str) -> Result<T, ApiError> {
    v.trim()
        .parse()
        .map_err(|_| ApiError::bad_request(format!("{name}: '{v}' is not a valid number")))
}

/// Session options (query or form fields), named as the CLI flags with `_`.
fn session_options(
    fields: &HashMap<String, String>,
    limits: &crate::service::limits::Limits,
) -> Result<(ImportOptions, ExtractParams), ApiError> {
    let mut import = ImportOptions {
        limits: limits.import,
        ..ImportOptions::default()
    };
    let mut extract = ExtractParams::default();
    for (k, v) in fields {
        match k.as_str() {
            "reference" => import.reference = number(k, v)?,
            "mesh" => import.mesh = Some(v.clone()),
            "targets" => import.targets = Some(list(k, v)?),
            "anim_times" => import.anim_times = Some(list(k, v)?),
            "animation" => import.animation = Some(v.clone()),
            "method" => extract.method = v.parse().map_err(ApiError::bad_request)?,
            "levels" => extract.levels = number(k, v)?,
            "coarsest" => extract.coarsest = number(k, v)?,
            "epsilon" => extract.epsilon = number(k, v)?,
            "core_radius" => extract.core_radius = number(k, v)?,
            "erosion" => extract.erosion = v.parse().map_err(ApiError::bad_request)?,
            other => {
                return Err(ApiError::bad_request(format!(
                    "unknown option '{other}' (options: reference, mesh, targets, anim_times, animation, method, levels, coarsest, epsilon, core_radius, erosion)"
                )))
            }
        }
    }
    // Extraction's own checks, answered before the upload is stored; the service also
    // caps the levels (each level costs a QEM pass of every pose).
    crate::mms::check_params(&extract).map_err(|e| ApiError::bad_request(e.to_string()))?;
    if extract.levels > 12 {
        return Err(ApiError::bad_request(format!(
            "levels = {}: expected 1 to 12",
            extract.levels
        )));
    }
    Ok((import, extract))
}

// ---------------------------------------------------------------- uploads

fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
    let status = e.status();
    let code = if status == StatusCode::PAYLOAD_TOO_LARGE {
        "payload_too_large"
    } else {
        "bad_multipart"
    };
    ApiError::new(status, code, format!("multipart body: {}", e.body_text()))
}

/// The poses of an upload as `POST /v1/sessions` takes them: multipart `pose` parts (+
/// `buffer` parts, `url` fields, option fields), or one glTF/glb body. Text fields other
/// than `url` are in `fields` (with the query's).
struct UploadParts {
    poses: Vec<Upload>,
    buffers: HashMap<String, Vec<u8>>,
    fields: HashMap<String, String>,
}

async fn upload_parts(
    st: &AppState,
    query: HashMap<String, String>,
    headers: &HeaderMap,
    req: Request,
) -> Result<UploadParts, ApiError> {
    let mut fields = query;
    let mut poses: Vec<Upload> = Vec::new();
    let mut urls: Vec<String> = Vec::new();
    let mut buffers: HashMap<String, Vec<u8>> = HashMap::new();
    let ctype = content_type(headers);
    if ctype.starts_with("multipart/form-data") {
        let mut mp = Multipart::from_request(req, st)
            .await
            .map_err(|e| ApiError::new(e.status(), "bad_multipart", e.body_text()))?;
        while let Some(field) = mp.next_field().await.map_err(multipart_error)? {
            let name = field.name().unwrap_or("").to_string();
            let file = field.file_name().map(str::to_string);
            match name.as_str() {
                "pose" => {
                    let n = file.unwrap_or_else(|| format!("pose {}", poses.len()));
                    let bytes = field.bytes().await.map_err(multipart_error)?.to_vec();
                    poses.push(Upload { name: n, bytes });
                }
                "buffer" => {
                    let n = file.ok_or_else(|| {
                        ApiError::bad_request(
                            "a buffer part needs a file name: the URI the glTF uses",
                        )
                    })?;
                    check_buffer_name(&n)?;
                    let bytes = field.bytes().await.map_err(multipart_error)?.to_vec();
                    buffers.insert(n, bytes);
                }
                "url" if file.is_none() => {
                    urls.push(field.text().await.map_err(multipart_error)?);
                }
                _ if file.is_none() => {
                    let text = field.text().await.map_err(multipart_error)?;
                    fields.insert(name, text);
                }
                other => {
                    return Err(ApiError::bad_request(format!(
                        "unexpected file part '{other}': expected 'pose' or 'buffer'"
                    )))
                }
            }
        }
    } else if ctype.starts_with("model/gltf-binary")
        || ctype.starts_with("model/gltf+json")
        || ctype.starts_with("application/octet-stream")
        || ctype.starts_with("application/json")
    {
        let body = Bytes::from_request(req, st)
            .await
            .map_err(|e| ApiError::new(e.status(), "bad_body", e.body_text()))?;
        let name = if ctype.starts_with("model/gltf-binary") || body.starts_with(b"glTF") {
            "upload.glb"
        } else {
            "upload.gltf"
        };
        poses.push(Upload {
            name: name.into(),
            bytes: body.to_vec(),
        });
    } else {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!(
                "content type '{ctype}': send multipart/form-data with 'pose' parts, or one model/gltf-binary body"
            ),
        ));
    }
    if !poses.is_empty() && !urls.is_empty() {
        return Err(ApiError::bad_request(
            "give poses as 'pose' parts or as 'url' fields, not both",
        ));
    }
    poses.extend(fetch_poses(st, &urls).await?);
    if poses.is_empty() {
        return Err(ApiError::bad_request(
            "no poses: send 'pose' parts (one file each, in order), 'url' fields, or one glTF/glb body",
        ));
    }
    Ok(UploadParts {
        poses,
        buffers,
        fields,
    })
}

/// Pose files by URL, fetched under the server's rules (--allow-fetch), in order.
async fn fetch_poses(st: &AppState, urls: &[String]) -> Result<Vec<Upload>, ApiError> {
    let mut poses = Vec::with_capacity(urls.len());
    for u in urls {
        let bytes = st.fetch.get(u).await?;
        poses.push(Upload {
            name: url_file_name(u),
            bytes,
        });
    }
    Ok(poses)
}

fn content_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Imports an upload (bad input is answered at once) and accepts it as a new session,
/// extracted later.
async fn accept_upload(
    st: &AppState,
    parts: UploadParts,
) -> Result<std::sync::Arc<crate::service::sessions::Session>, ApiError> {
    let UploadParts {
        poses,
        buffers,
        fields,
    } = parts;
    let (import, extract) = session_options(&fields, &st.limits)?;
    // Import on the blocking pool: parsing and welding are CPU work.
    let new = tokio::task::spawn_blocking(move || accept(poses, buffers, import, extract))
        .await
        .map_err(|e| ApiError::internal(format!("import task: {e}")))??;
    Ok(st.sessions.create(new)?)
}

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

/// 202 with `body`, and `Location` where the new resource is.
fn accepted(body: Value, location: Option<&str>) -> Response<Body> {
    let mut r = (StatusCode::ACCEPTED, Json(body)).into_response();
    if let Some(l) = location {
        r.headers_mut()
            .insert(header::LOCATION, HeaderValue::from_str(l).expect("ascii"));
    }
    r
}

// ---------------------------------------------------------------- session routes

pub async fn list_sessions(State(st): State<AppState>) -> Json<Value> {
    let all: Vec<Value> = st
        .sessions
        .list()
        .iter()
        .map(|s| st.sessions.view(s))
        .collect();
    Json(json!({"sessions": all}))
}

pub async fn get_session(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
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
        "json" => {
            let c = &p.config;
            Ok(Json(json!({
                "components": c.components,
                "triangles": c.triangles,
                "labels": c.labels,
                "parents": c.parents,
                "roots": c.roots,
                "joint_centres": c.joint_centres,
                "timings_ms": c.timings_ms,
            }))
            .into_response())
        }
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

#[derive(Deserialize)]
pub struct FramesQuery {
    from: Option<String>,
    to: Option<String>,
    deltas: Option<String>,
    count: Option<String>,
    method: Option<String>,
    format: Option<String>,
}

/// `GET /v1/sessions/{id}/frames?from=&to=&deltas=|count=&method=&format=`.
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
        format: given(q.format),
    };
    let method = frames::parse_method(q.method.as_deref())?;
    let format = FrameFormat::parse(q.format.as_deref())?;
    let need = |name: &str, v: &Option<String>| {
        v.as_deref()
            .ok_or_else(|| ApiError::bad_request(format!("'{name}' is required")))
            .and_then(|v| number::<usize>(name, v))
    };
    let (from, to) = (need("from", &q.from)?, need("to", &q.to)?);
    let deltas = match (&q.deltas, &q.count) {
        (Some(d), None) => list::<f64>("deltas", d)?,
        (None, Some(c)) => {
            let n: usize = number("count", c)?;
            if n == 0 {
                return Err(ApiError::bad_request("count = 0: expected at least 1"));
            }
            frames::check_frame_count(n, st.limits.max_frames)?;
            crate::interp::even_deltas(n)
        }
        _ => {
            return Err(ApiError::bad_request(
                "give exactly one of 'deltas' (comma separated) or 'count'",
            ))
        }
    };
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
    format: Option<String>,
}

/// A JSON request body. `null` is no value in this API: an optional field is left out
/// for its default (the contract gives every field one type).
fn json_body<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let bad = |e: String| ApiError::unprocessable(format!("request body: {e}"));
    let v: Value = serde_json::from_slice(bytes).map_err(|e| bad(e.to_string()))?;
    if let Some(path) = crate::service::integral::first_null(&v) {
        let at = if path.is_empty() {
            "the body".to_string()
        } else {
            format!("'{path}'")
        };
        return Err(bad(format!(
            "{at} is null; leave an optional field out for its default"
        )));
    }
    serde_json::from_value(v).map_err(|e| bad(e.to_string()))
}

pub async fn blend(
    State(st): State<AppState>,
    Path(id): Path<String>,
    body: Bytes,
) -> Result<Response<Body>, ApiError> {
    let id = parse_id(&id)?;
    let b: BlendBody = json_body(&body)?;
    let method = frames::parse_method(b.method.as_deref())?;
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

// ---------------------------------------------------------------- jobs

/// A job as submitted: over an existing session, or over input URLs (a new session).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSubmission {
    session: Option<String>,
    inputs: Option<JobInputs>,
    requests: Vec<crate::service::jobs::JobRequest>,
    callback: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobInputs {
    urls: Vec<String>,
    #[serde(default)]
    options: HashMap<String, String>,
}

/// The file name of a URL (for messages and format detection).
fn url_file_name(u: &str) -> String {
    u.split(['?', '#'])
        .next()
        .and_then(|p| p.rsplit('/').next())
        .filter(|n| !n.is_empty())
        .unwrap_or("download")
        .to_string()
}

/// `POST /v1/jobs`: a batch over a session (an existing one, or one made from input
/// URLs or an upload); 202 with the job.
pub async fn create_job(
    State(st): State<AppState>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    req: Request,
) -> Result<Response<Body>, ApiError> {
    // JSON over a session or input URLs; or multipart: an upload as POST /v1/sessions
    // takes it, with the job (requests, callback) as its `job` field.
    let (sub, upload) = if content_type(&headers).starts_with("multipart/form-data") {
        let mut parts = upload_parts(&st, query, &headers, req).await?;
        let job = parts.fields.remove("job").ok_or_else(|| {
            ApiError::bad_request(
                "a multipart job needs a 'job' field: {\"requests\": [...], \"callback\": ...}",
            )
        })?;
        let sub: JobSubmission = json_body(job.as_bytes()).map_err(|mut e| {
            e.message = format!("field 'job': {}", e.message);
            e
        })?;
        if sub.session.is_some() || sub.inputs.is_some() {
            return Err(ApiError::bad_request(
                "a multipart job brings its poses: its 'job' field gives no 'session' or 'inputs'",
            ));
        }
        (sub, Some(parts))
    } else {
        let body = Bytes::from_request(req, &st)
            .await
            .map_err(|e| ApiError::new(e.status(), "bad_body", e.body_text()))?;
        (json_body::<JobSubmission>(&body)?, None)
    };
    if let Some(cb) = &sub.callback {
        st.jobs.check_callback(cb).await?;
    }
    // Everything about a job is checked before a session is made for it (over an
    // existing session, `submit` checks it, after the session).
    if upload.is_some() || sub.inputs.is_some() {
        st.jobs.check_requests(&sub.requests)?;
    }
    let session = match (upload, sub.session, sub.inputs) {
        (Some(parts), None, None) => accept_upload(&st, parts).await?.id.to_string(),
        (None, Some(id), None) => id,
        (None, None, Some(inputs)) => {
            // Input URLs: a new session, fetched and imported as an upload would be.
            if inputs.urls.is_empty() {
                return Err(ApiError::bad_request("inputs.urls: give at least one URL"));
            }
            session_options(&inputs.options, &st.limits)?; // refused before anything is fetched
            let parts = UploadParts {
                poses: fetch_poses(&st, &inputs.urls).await?,
                buffers: HashMap::new(),
                fields: inputs.options,
            };
            accept_upload(&st, parts).await?.id.to_string()
        }
        _ => {
            return Err(ApiError::bad_request(
                "give exactly one of 'session' (an id) or 'inputs' ({\"urls\": [...], \"options\": {...}}), or send the poses as multipart with the job as its 'job' field",
            ))
        }
    };
    let spec = crate::service::jobs::JobSpec {
        session,
        requests: sub.requests,
        callback: sub.callback,
    };
    let v = with_jobs(&st, move |j| j.submit(spec)).await?;
    let location = v["id"].as_str().map(|id| format!("/v1/jobs/{id}"));
    Ok(accepted(v, location.as_deref()))
}

/// Runs `f` on the jobs from the blocking pool: their store may be object storage, and a
/// status poll or a result download must not stall the async worker.
async fn with_jobs<T: Send + 'static>(
    st: &AppState,
    f: impl FnOnce(&crate::service::jobs::Jobs) -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ApiError> {
    let jobs = st.jobs.clone();
    tokio::task::spawn_blocking(move || f(&jobs))
        .await
        .map_err(|e| ApiError::internal(format!("job task: {e}")))?
        .map_err(ApiError::from)
}

pub async fn list_jobs(State(st): State<AppState>) -> Result<Json<Value>, ApiError> {
    Ok(Json(with_jobs(&st, |j| Ok(j.list())).await?))
}

pub async fn get_job(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = parse_id(&id)?;
    Ok(Json(with_jobs(&st, move |j| j.get(id)).await?))
}

/// `GET /v1/jobs/{id}/result`: the tar (manifest.json + one file per request).
pub async fn job_result(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response<Body>, ApiError> {
    let id = parse_id(&id)?;
    let path = with_jobs(&st, move |j| j.result_path(id)).await?;
    let file = tokio::fs::File::open(&path)
        .await
        .map_err(|e| ApiError::internal(format!("result: {e}")))?;
    let len = file.metadata().await.map(|m| m.len()).ok();
    let mut r = Response::new(Body::from_stream(tokio_util::io::ReaderStream::new(file)));
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/x-tar"),
    );
    if let Some(n) = len {
        r.headers_mut()
            .insert(header::CONTENT_LENGTH, HeaderValue::from(n));
    }
    Ok(r)
}

pub async fn delete_job(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let id = parse_id(&id)?;
    with_jobs(&st, move |j| j.delete(id)).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Answers unknown paths.
pub async fn fallback(req: Request) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        "no_such_route",
        format!("no route {} {}", req.method(), req.uri().path()),
    )
}
