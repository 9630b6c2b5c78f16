//! Uploads as `POST /v1/sessions` and multipart jobs take them: pose parts, glTF buffer
//! parts, `url` fields fetched under the rules, option fields; imported at once.

use std::collections::HashMap;

use axum::body::Bytes;
use axum::extract::{FromRequest, Multipart, Request};
use axum::http::{header, HeaderMap, StatusCode};

use super::request::{list, number};
use super::{ApiError, AppState};
use crate::interp::{Cancel, CancelOnDrop};
use crate::mesh::import::ImportOptions;
use crate::mms::ExtractParams;
use crate::service::limits::MAX_LEVELS;
use crate::service::sessions::{accept, check_buffer_name, Upload};

/// Session options (query or form fields), named as the CLI flags with `_`.
pub(super) fn session_options(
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
    if extract.levels > MAX_LEVELS {
        return Err(ApiError::bad_request(format!(
            "levels = {}: expected 1 to {MAX_LEVELS}",
            extract.levels
        )));
    }
    Ok((import, extract))
}

pub(super) fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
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
pub(super) struct UploadParts {
    pub(super) poses: Vec<Upload>,
    pub(super) buffers: HashMap<String, Vec<u8>>,
    pub(super) fields: HashMap<String, String>,
}

pub(super) async fn upload_parts(
    st: &AppState,
    query: HashMap<String, String>,
    headers: &HeaderMap,
    req: Request,
) -> Result<UploadParts, ApiError> {
    let mut parts = UploadParts {
        poses: Vec::new(),
        buffers: HashMap::new(),
        fields: query,
    };
    let ctype = content_type(headers);
    let mut urls = Vec::new();
    if ctype.starts_with("multipart/form-data") {
        urls = read_multipart(st, req, &mut parts).await?;
    } else if ctype.starts_with("model/gltf-binary")
        || ctype.starts_with("model/gltf+json")
        || ctype.starts_with("application/octet-stream")
        || ctype.starts_with("application/json")
    {
        parts.poses.push(read_gltf_body(st, req, &ctype).await?);
    } else {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!(
                "content type '{ctype}': send multipart/form-data with 'pose' parts, or one model/gltf-binary body"
            ),
        ));
    }
    if !parts.poses.is_empty() && !urls.is_empty() {
        return Err(ApiError::bad_request(
            "give poses as 'pose' parts or as 'url' fields, not both",
        ));
    }
    parts.poses.extend(fetch_poses(st, &urls).await?);
    if parts.poses.is_empty() {
        return Err(ApiError::bad_request(
            "no poses: send 'pose' parts (one file each, in order), 'url' fields, or one glTF/glb body",
        ));
    }
    Ok(parts)
}

/// A multipart upload's parts into `parts` (poses, buffers, option fields); returns its
/// `url` fields, fetched once the whole body is read.
async fn read_multipart(
    st: &AppState,
    req: Request,
    parts: &mut UploadParts,
) -> Result<Vec<String>, ApiError> {
    let mut mp = Multipart::from_request(req, st)
        .await
        .map_err(|e| ApiError::new(e.status(), "bad_multipart", e.body_text()))?;
    let read = read_fields(st, &mut mp, parts).await;
    if read.is_err() {
        drain(&mut mp).await;
    }
    read
}

/// Longest a refused multipart body is read on after its refusal.
const DRAIN: std::time::Duration = std::time::Duration::from_secs(2);

/// Reads what is left of a refused multipart body (at most [`DRAIN`]; the body is
/// bounded by --max-upload-mb as well), discarding it: a client still writing it then
/// reads the refusal instead of a broken pipe.
async fn drain(mp: &mut Multipart) {
    let _ = tokio::time::timeout(DRAIN, async {
        while let Ok(Some(_)) = mp.next_field().await {}
    })
    .await;
}

/// The fields of a multipart upload into `parts`; returns its `url` fields.
async fn read_fields(
    st: &AppState,
    mp: &mut Multipart,
    parts: &mut UploadParts,
) -> Result<Vec<String>, ApiError> {
    let mut urls = Vec::new();
    let max_parts = st.limits.max_parts;
    let mut count = 0;
    while let Some(field) = mp.next_field().await.map_err(multipart_error)? {
        count += 1;
        if count > max_parts {
            return Err(crate::service::limits::too_large(
                format!("the upload has more than {max_parts} parts"),
                "--max-parts",
            )
            .into());
        }
        let name = field.name().unwrap_or("").to_string();
        let file = field.file_name().map(str::to_string);
        match name.as_str() {
            "pose" => {
                let n = file.unwrap_or_else(|| format!("pose {}", parts.poses.len()));
                let bytes = field.bytes().await.map_err(multipart_error)?.to_vec();
                parts.poses.push(Upload { name: n, bytes });
            }
            "buffer" => {
                let n = file.ok_or_else(|| {
                    ApiError::bad_request("a buffer part needs a file name: the URI the glTF uses")
                })?;
                check_buffer_name(&n)?;
                let bytes = field.bytes().await.map_err(multipart_error)?.to_vec();
                parts.buffers.insert(n, bytes);
            }
            "url" if file.is_none() => {
                urls.push(field.text().await.map_err(multipart_error)?);
            }
            _ if file.is_none() => {
                let text = field.text().await.map_err(multipart_error)?;
                parts.fields.insert(name, text);
            }
            other => {
                return Err(ApiError::bad_request(format!(
                    "unexpected file part '{other}': expected 'pose' or 'buffer'"
                )))
            }
        }
    }
    Ok(urls)
}

/// A glTF or glb sent as the whole body.
/// Its name is the `Content-Disposition` header's `filename` when given (as `curl -H
/// 'content-disposition: attachment; filename="fox.glb"'` sends it), else `upload.glb`.
async fn read_gltf_body(st: &AppState, req: Request, ctype: &str) -> Result<Upload, ApiError> {
    let given = req
        .headers()
        .get(header::CONTENT_DISPOSITION)
        .and_then(|v| v.to_str().ok())
        .and_then(disposition_file_name);
    let body = Bytes::from_request(req, st)
        .await
        .map_err(|e| ApiError::new(e.status(), "bad_body", e.body_text()))?;
    let ext = if ctype.starts_with("model/gltf-binary") || body.starts_with(b"glTF") {
        "glb"
    } else {
        "gltf"
    };
    let name = match given {
        Some(n) if n.to_ascii_lowercase().ends_with(&format!(".{ext}")) => n,
        Some(n) => format!("{n}.{ext}"),
        None => format!("upload.{ext}"),
    };
    Ok(Upload {
        name,
        bytes: body.to_vec(),
    })
}

/// The file name of a `Content-Disposition` value (`filename="…"` or `filename=…`): its
/// last path segment, printable characters only, at most 128; None when empty.
fn disposition_file_name(value: &str) -> Option<String> {
    let at = value.to_ascii_lowercase().find("filename=")?;
    let rest = value[at + "filename=".len()..].trim_start();
    let raw = match rest.strip_prefix('"') {
        Some(quoted) => quoted.split('"').next().unwrap_or(""),
        None => rest.split(';').next().unwrap_or("").trim(),
    };
    let base = raw.rsplit(['/', '\\']).next().unwrap_or("");
    let name: String = base.chars().filter(|c| !c.is_control()).take(128).collect();
    let name = name.trim().to_string();
    (!name.is_empty() && name != "." && name != "..").then_some(name)
}

/// Pose files by URL, fetched under the server's rules (--allow-fetch), in order.
pub(super) async fn fetch_poses(st: &AppState, urls: &[String]) -> Result<Vec<Upload>, ApiError> {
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

pub(super) fn content_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Imports an upload (bad input is answered at once) and accepts it as a new session,
/// extracted later.
pub(super) async fn accept_upload(
    st: &AppState,
    parts: UploadParts,
) -> Result<std::sync::Arc<crate::service::sessions::Session>, ApiError> {
    let UploadParts {
        poses,
        buffers,
        fields,
    } = parts;
    let (import, extract) = session_options(&fields, &st.limits)?;
    // Raised if the request is dropped (its deadline, its client gone) while the
    // blocking work runs: the session is then not created.
    let cancel = Cancel::new();
    let _stop = CancelOnDrop(cancel.clone());
    // Import on the blocking pool: parsing and welding are CPU work.
    let new = tokio::task::spawn_blocking(move || accept(poses, buffers, import, extract))
        .await
        .map_err(|e| ApiError::internal(format!("import task: {e}")))??;
    // Storing writes every input file: blocking work too, off the async workers that
    // answer everyone else.
    let sessions = st.sessions.clone();
    let created = tokio::task::spawn_blocking(move || {
        cancel.check().map_err(crate::service::frames::cancelled)?;
        sessions.create(new)
    })
    .await
    .map_err(|e| ApiError::internal(format!("store task: {e}")))??;
    Ok(created)
}

/// The file name of a URL (for messages and format detection).
pub(super) fn url_file_name(u: &str) -> String {
    u.split(['?', '#'])
        .next()
        .and_then(|p| p.rsplit('/').next())
        .filter(|n| !n.is_empty())
        .unwrap_or("download")
        .to_string()
}
