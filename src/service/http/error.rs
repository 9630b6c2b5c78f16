//! JSON errors: `{"error": {"code", "message"}}` with a fitting status, for handlers
//! and (through [`json_errors`]) for the framework's own 404/405/413/408 answers. The
//! one map from the domain's [`ServiceError`] to a status and code is here. A 500 says
//! "internal error" and the request id; its detail goes to the log under that id
//! ([`super::middleware::observe`]).

use axum::body::Body;
use axum::http::{header, HeaderValue, Response, StatusCode};
use axum::response::IntoResponse;

use crate::service::error::ServiceError;

/// An error answered to a client.
#[derive(Debug, Clone)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
    /// Seconds, for 429/503.
    pub retry_after: Option<u64>,
    /// What went wrong in a 500, for the log only.
    pub detail: Option<String>,
}

/// The detail of a 500, carried on the response to the middleware that logs it with
/// the request id.
#[derive(Clone, Debug)]
pub struct InternalDetail(pub String);

/// The message a client gets for any 500.
pub const INTERNAL_MESSAGE: &str = "internal error";

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError {
            status,
            code,
            message: message.into(),
            retry_after: None,
            detail: None,
        }
    }
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }
    pub fn unprocessable(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, "bad_input", message)
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }
    /// A failure of ours: `detail` is logged, the client reads "internal error".
    pub fn internal(detail: impl Into<String>) -> Self {
        let mut e = Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            INTERNAL_MESSAGE,
        );
        e.detail = Some(detail.into());
        e
    }
    /// The same error, its message prefixed with where it happened ("request 2: …").
    pub fn context(mut self, place: impl std::fmt::Display) -> Self {
        self.message = format!("{place}: {}", self.message);
        self
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}: {}",
            self.status.as_u16(),
            self.code,
            self.message
        )
    }
}

impl std::error::Error for ApiError {}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> ApiError {
        use ServiceError::*;
        let (status, code) = match &e {
            BadRequest(_) => (StatusCode::BAD_REQUEST, "bad_request"),
            BadId(_) => (StatusCode::BAD_REQUEST, "bad_id"),
            BadInput(_) => (StatusCode::UNPROCESSABLE_ENTITY, "bad_input"),
            FetchRefused(_) => (StatusCode::UNPROCESSABLE_ENTITY, "fetch_refused"),
            Unsupported(_) => (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_format"),
            TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "too_large"),
            FetchTooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large"),
            NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            NotReady(_) => (StatusCode::CONFLICT, "not_ready"),
            SessionFailed(_) => (StatusCode::CONFLICT, "session_failed"),
            NotDone(_) => (StatusCode::CONFLICT, "not_done"),
            Busy { .. } => (StatusCode::TOO_MANY_REQUESTS, "queue_full"),
            Internal(detail) => return ApiError::internal(detail.clone()),
            // Only a DELETE stops work whose client still waits: the session is gone.
            Cancelled(_) => (StatusCode::NOT_FOUND, "cancelled"),
        };
        let mut out = ApiError::new(status, code, e.to_string());
        if let Busy { retry_after, .. } = e {
            out.retry_after = Some(retry_after);
        }
        out
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> axum::response::Response {
        let body = super::views::ErrorBody {
            error: super::views::ErrorDetail {
                code: self.code,
                message: &self.message,
            },
        };
        let mut r = (self.status, axum::Json(body)).into_response();
        if let Some(d) = self.detail {
            r.extensions_mut().insert(InternalDetail(d));
        }
        if self.status == StatusCode::PAYLOAD_TOO_LARGE {
            // The rest of the body was not read: the connection cannot be reused.
            r.headers_mut()
                .insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        if let Some(s) = self.retry_after {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        r
    }
}

/// The code of a framework error status.
fn code_of(status: StatusCode) -> &'static str {
    match status.as_u16() {
        400 => "bad_request",
        401 => "unauthorized",
        404 => "not_found",
        405 => "method_not_allowed",
        408 => "timeout",
        413 => "payload_too_large",
        415 => "unsupported_media_type",
        422 => "bad_input",
        429 => "too_many_requests",
        503 => "unavailable",
        s if s >= 500 => "internal",
        _ => "error",
    }
}

/// Rewrites error responses that are not JSON (axum's rejections, the fallback of a
/// method router, tower-http's 408) into the JSON error shape.
pub async fn json_errors(response: Response<Body>) -> Response<Body> {
    let status = response.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if is_json {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, 64 * 1024)
        .await
        .map(|b| String::from_utf8_lossy(&b).trim().to_string())
        .unwrap_or_default();
    let message = if text.is_empty() {
        status
            .canonical_reason()
            .unwrap_or("error")
            .to_ascii_lowercase()
    } else {
        text
    };
    let mut out = ApiError::new(status, code_of(status), message).into_response();
    for (k, v) in parts.headers.iter() {
        if k != header::CONTENT_TYPE && k != header::CONTENT_LENGTH {
            out.headers_mut().insert(k.clone(), v.clone());
        }
    }
    out
}
