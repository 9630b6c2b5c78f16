//! Frame responses: each frame solved on the solver pool and streamed when done (the
//! request was checked first, so errors are 4xx before the first byte).

use std::sync::Arc;

use axum::body::Body;
use axum::http::{header, HeaderValue, Response};
use bytes::Bytes;
use tokio_stream::wrappers::ReceiverStream;

use super::ApiError;
use crate::interp::Interpolation;
use crate::service::frames::{solve_frame, FrameFormat, FramePlan};
use crate::service::metrics::Metrics;
use crate::service::sessions::Prepared;

/// Streams the frames of `plan` (checked) as they are solved; a single frame is
/// answered whole (with its length, no streaming task).
pub async fn stream(
    prep: Arc<Prepared>,
    metrics: Arc<Metrics>,
    plan: FramePlan,
    method: Interpolation,
    format: FrameFormat,
) -> Result<Response<Body>, ApiError> {
    let count = plan.len();
    let vertices = prep.set.layout().vertex_count;
    let plan = Arc::new(plan);
    let headers = move |r: &mut Response<Body>| {
        let h = r.headers_mut();
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static(format.content_type()),
        );
        h.insert("x-frame-count", HeaderValue::from(count));
        h.insert("x-vertex-count", HeaderValue::from(vertices));
    };
    if count == 1 {
        let buf = solve_frame(prep, plan, 0, method, format, metrics.clone())
            .await
            .map_err(|e| {
                // Checked up front; a failure here is a bug.
                tracing::error!(error = %e, "frame failed after the checks");
                ApiError::internal(e)
            })?;
        metrics.frames_served.inc_by(1);
        let mut r = Response::new(Body::from(buf));
        headers(&mut r);
        return Ok(r);
    }
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Bytes, std::io::Error>>(4);
    let solving = prep.clone();
    tokio::spawn(async move {
        // One solver job per frame, one frame in flight per request: frames of all
        // requests queue FIFO for the cores (a long stream does not starve single
        // frames), no thread blocks, and a slow client only slows its own stream.
        for k in 0..count {
            let frame = solve_frame(
                solving.clone(),
                plan.clone(),
                k,
                method,
                format,
                metrics.clone(),
            )
            .await;
            let buf = match frame {
                Ok(b) => b,
                Err(e) => {
                    // Checked up front; a failure here is a bug: end the stream broken.
                    tracing::error!(error = %e, "frame failed after the checks");
                    let _ = tx.send(Err(std::io::Error::other(e))).await;
                    return;
                }
            };
            if tx.send(Ok(Bytes::from(buf))).await.is_err() {
                return; // the client went away
            }
            metrics.frames_served.inc_by(1);
        }
    });
    let mut r = Response::new(Body::from_stream(ReceiverStream::new(rx)));
    headers(&mut r);
    Ok(r)
}
