//! What every handler reads and answers alike: ids, numbers and lists in queries,
//! JSON bodies (no `null`), 202 with a `Location`, unknown routes.

use axum::body::Body;
use axum::extract::Request;
use axum::http::{header, HeaderValue, Response, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use serde_json::Value;

use super::ApiError;
use crate::service::id::Id;

pub(super) fn parse_id(s: &str) -> Result<Id, ApiError> {
    Id::parse(s).map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, "bad_id", e.to_string()))
}

pub(super) fn list<T: std::str::FromStr>(name: &str, v: &str) -> Result<Vec<T>, ApiError> {
    v.split(',')
        .map(|x| {
            x.trim()
                .parse()
                .map_err(|_| ApiError::bad_request(format!("{name}: '{x}' is not a valid number")))
        })
        .collect()
}

pub(super) fn number<T: std::str::FromStr>(name: &str, v: &str) -> Result<T, ApiError> {
    v.trim()
        .parse()
        .map_err(|_| ApiError::bad_request(format!("{name}: '{v}' is not a valid number")))
}

/// A JSON request body. `null` is no value in this API: an optional field is left out
/// for its default (the contract gives every field one type).
pub(super) fn json_body<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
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

/// 202 with `body`, and `Location` where the new resource is.
pub(super) fn accepted(body: impl serde::Serialize, location: Option<&str>) -> Response<Body> {
    let mut r = (StatusCode::ACCEPTED, Json(body)).into_response();
    if let Some(l) = location {
        r.headers_mut()
            .insert(header::LOCATION, HeaderValue::from_str(l).expect("ascii"));
    }
    r
}

/// Answers unknown paths.
pub async fn fallback(req: Request) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        "no_such_route",
        format!("no route {} {}", req.method(), req.uri().path()),
    )
}
