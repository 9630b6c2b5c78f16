//! Job routes: submit (over a session, input URLs or an upload), list, get, result,
//! delete.

use std::collections::HashMap;

use axum::body::{Body, Bytes};
use axum::extract::{FromRequest, Path, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Response, StatusCode};
use axum::Json;
use serde::Deserialize;

use super::request::{accepted, json_body, parse_id};
use super::upload::{
    accept_upload, content_type, fetch_poses, session_options, upload_parts, UploadParts,
};
use super::views::JobList;
use super::{ApiError, AppState};
use crate::service::error::ServiceError;
use crate::service::id::Id;
use crate::service::jobs::JobView;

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

/// `POST /v1/jobs`: a batch over a session (an existing one, or one made from input
/// URLs or an upload); 202 with the job.
pub async fn create_job(
    State(st): State<AppState>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    req: Request,
) -> Result<Response<Body>, ApiError> {
    let (sub, upload) = read_submission(&st, query, &headers, req).await?;
    if let Some(cb) = &sub.callback {
        st.jobs.check_callback(cb).await?;
    }
    // Everything about a job is checked before a session is made for it (over an
    // existing session, `submit` checks it, after the session).
    if upload.is_some() || sub.inputs.is_some() {
        st.jobs.check_requests(&sub.requests)?;
    }
    let (session, made) = job_session(&st, upload, sub.session, sub.inputs).await?;
    let spec = crate::service::jobs::JobSpec {
        session,
        requests: sub.requests,
        callback: sub.callback,
    };
    let sessions = st.sessions.clone();
    let v = with_jobs(&st, move |j| {
        let submitted = j.submit(spec);
        // What only the session can tell (its pose count) is checked at submit; a job
        // refused there leaves no session of its own behind.
        if let (Err(_), Some(id)) = (&submitted, made) {
            let _ = sessions.delete(id);
        }
        submitted
    })
    .await?;
    let location = format!("/v1/jobs/{}", v.id);
    Ok(accepted(v, Some(&location)))
}

/// The submission: JSON over a session or input URLs; or multipart, an upload as
/// `POST /v1/sessions` takes it with the job (requests, callback) as its `job` field.
async fn read_submission(
    st: &AppState,
    query: HashMap<String, String>,
    headers: &HeaderMap,
    req: Request,
) -> Result<(JobSubmission, Option<UploadParts>), ApiError> {
    if !content_type(headers).starts_with("multipart/form-data") {
        let body = Bytes::from_request(req, st)
            .await
            .map_err(|e| ApiError::new(e.status(), "bad_body", e.body_text()))?;
        return Ok((json_body::<JobSubmission>(&body)?, None));
    }
    let mut parts = upload_parts(st, query, headers, req).await?;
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
    Ok((sub, Some(parts)))
}

/// The job's session id, and the session this request made for it (`made`) if it
/// brought poses: an upload's, or one fetched from input URLs and imported as an
/// upload would be.
async fn job_session(
    st: &AppState,
    upload: Option<UploadParts>,
    session: Option<String>,
    inputs: Option<JobInputs>,
) -> Result<(String, Option<Id>), ApiError> {
    let parts = match (upload, session, inputs) {
        (Some(parts), None, None) => parts,
        (None, Some(id), None) => return Ok((id, None)),
        (None, None, Some(inputs)) => {
            if inputs.urls.is_empty() {
                return Err(ApiError::bad_request("inputs.urls: give at least one URL"));
            }
            session_options(&inputs.options, &st.limits)?; // refused before anything is fetched
            UploadParts {
                poses: fetch_poses(st, &inputs.urls).await?,
                buffers: HashMap::new(),
                fields: inputs.options,
            }
        }
        _ => {
            return Err(ApiError::bad_request(
                "give exactly one of 'session' (an id) or 'inputs' ({\"urls\": [...], \"options\": {...}}), or send the poses as multipart with the job as its 'job' field",
            ))
        }
    };
    let id = accept_upload(st, parts).await?.id;
    Ok((id.to_string(), Some(id)))
}

/// Runs `f` on the jobs from the blocking pool: their store may be object storage, and a
/// status poll or a result download must not stall the async worker.
pub(super) async fn with_jobs<T: Send + 'static>(
    st: &AppState,
    f: impl FnOnce(&crate::service::jobs::Jobs) -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ApiError> {
    let jobs = st.jobs.clone();
    tokio::task::spawn_blocking(move || f(&jobs))
        .await
        .map_err(|e| ApiError::internal(format!("job task: {e}")))?
        .map_err(ApiError::from)
}

pub async fn list_jobs(State(st): State<AppState>) -> Result<Json<JobList>, ApiError> {
    let jobs = with_jobs(&st, |j| Ok(j.list())).await?;
    Ok(Json(JobList { jobs }))
}

pub async fn get_job(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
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
