//! Frame responses: frames solved on the solver pool (alone or in batches) and
//! streamed when done (the request was checked first, so errors are 4xx before the
//! first byte).

use std::sync::Arc;

use axum::body::Body;
use axum::http::{header, HeaderValue, Response};
use bytes::Bytes;
use tokio_stream::wrappers::ReceiverStream;

use super::ApiError;
use crate::interp::{CancelOnDrop, Interpolation};
use crate::service::error::ServiceError;
use crate::service::frames::{solve_frame, FrameFormat, FramePlan, Run, SolveAhead};
use crate::service::metrics::Metrics;
use crate::service::sessions::Prepared;
use crate::service::work::{self, Hold, Lane};

/// Streams the frames of `plan` (checked, its work booked as `hold`) as they are
/// solved; a single frame is answered whole (with its length, no streaming task). The
/// work stops within one solver job when the client goes away, the request's future is
/// dropped (its deadline), or the session is deleted (`run.cancel`).
pub async fn stream(
    prep: Arc<Prepared>,
    metrics: Arc<Metrics>,
    plan: FramePlan,
    method: Interpolation,
    format: FrameFormat,
    run: Run,
    hold: Hold,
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
    let stop = CancelOnDrop(run.cancel.clone());
    if count == 1 {
        // Beside a stream's batches, not behind them (`Lane::for_lone_frame`).
        let run = Run {
            lane: Lane::for_lone_frame(work::frames_work(&prep, &plan, method)),
            ..run
        };
        let buf = solve_frame(prep, plan, 0, method, format, metrics.clone(), &run)
            .await
            .inspect_err(|e| {
                if !matches!(e, ServiceError::Cancelled(_) | ServiceError::BadInput(_)) {
                    // Checked up front; a failure here is a bug.
                    tracing::error!(error = %e, "frame failed after the checks");
                }
            })?;
        metrics.frames_served.inc_by(1);
        drop((stop, hold));
        let mut r = Response::new(Body::from(buf));
        headers(&mut r);
        return Ok(r);
    }
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Bytes, std::io::Error>>(4);
    // Runs solved ahead on the lane's pool while the previous ones are sent; a slow
    // client only slows its own stream (the channel and the runs in flight bound what
    // waits for it).
    let ahead = SolveAhead::new(
        prep.clone(),
        plan,
        0..count,
        method,
        format,
        metrics.clone(),
        run,
        true,
    );
    // Held until the stream ends: the client's booked work, and the token the stream's
    // solver jobs stop at when it is dropped.
    tokio::spawn(send_ahead(ahead, tx, metrics, (stop, hold)));
    let mut r = Response::new(Body::from_stream(ReceiverStream::new(rx)));
    headers(&mut r);
    Ok(r)
}

/// Sends the frames `ahead` solves, in order, until the last or until the client goes
/// away (the token in `_held` is raised as it drops, stopping the runs in flight).
async fn send_ahead(
    mut ahead: SolveAhead,
    tx: tokio::sync::mpsc::Sender<Result<Bytes, std::io::Error>>,
    metrics: Arc<Metrics>,
    _held: (CancelOnDrop, Hold),
) {
    loop {
        let bufs = tokio::select! {
            r = ahead.next() => match r {
                Some(r) => r,
                None => return,
            },
            () = tx.closed() => return,
        };
        let bufs = match bufs {
            Ok(b) => b,
            Err(ServiceError::Cancelled(_)) => return,
            Err(e) => {
                // Checked up front; a failure here is a bug (or a frame the motion
                // carried past f32): end the stream broken.
                tracing::error!(error = %e, "frame failed after the checks");
                let _ = tx.send(Err(std::io::Error::other(e.to_string()))).await;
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
}
