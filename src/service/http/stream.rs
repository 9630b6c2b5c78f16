//! Frame responses: frames solved on the solver pool (alone or in batches) and
//! streamed when done (the request was checked first, so errors are 4xx before the
//! first byte).

use std::sync::Arc;

use axum::body::Body;
use axum::http::{header, HeaderValue, Response};
use bytes::Bytes;
use tokio_stream::wrappers::ReceiverStream;

use super::ApiError;
use crate::interp::Interpolation;
use crate::service::frames::{run_length, solve_frame, solve_run, FrameFormat, FramePlan};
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
        // One solver job in flight per request, FIFO with all requests' jobs for the
        // cores (a long stream does not starve single frames), no thread blocks, and a
        // slow client only slows its own stream. A job is a batch where batches serve
        // (eight frames for about the cost of three), after the first frame alone (the
        // first bytes come at one frame's latency).
        let step = run_length(&solving, &plan);
        let mut k = 0;
        while k < count {
            let ks = k..(k + if k == 0 { 1 } else { step }).min(count);
            k = ks.end;
            let run = solve_run(
                solving.clone(),
                plan.clone(),
                ks,
                method,
                format,
                metrics.clone(),
            );
            let bufs = match run.await {
                Ok(b) => b,
                Err(e) => {
                    // Checked up front; a failure here is a bug: end the stream broken.
                    tracing::error!(error = %e, "frame failed after the checks");
                    let _ = tx.send(Err(std::io::Error::other(e))).await;
                    return;
                }
            };
            for buf in bufs {
                if tx.send(Ok(Bytes::from(buf))).await.is_err() {
                    return; // the client went away
                }
                metrics.frames_served.inc_by(1);
            }
        }
    });
    let mut r = Response::new(Body::from_stream(ReceiverStream::new(rx)));
    headers(&mut r);
    Ok(r)
}
