//! The end-of-job notice: POSTed to the callback URL under the fetch rules, signed with
//! HMAC-SHA256, retried with backoff.

use std::sync::Arc;
use std::time::Duration;

use super::view::EndNotice;

use super::{Job, Jobs};
use crate::service::error::ServiceError;

impl Jobs {
    /// A callback URL given with a job: needs the secret and the fetch rules' blessing.
    pub async fn check_callback(&self, url: &str) -> Result<(), ServiceError> {
        if self.callback_secret.is_none() {
            return Err(ServiceError::bad_request(
                "callbacks need the server to have a --callback-secret (they are signed)",
            ));
        }
        self.fetch.allowed(url).await
    }

    /// POSTs the job's end notice, signed, retrying with backoff (0.5 s doubling, 6 tries).
    pub(super) fn spawn_callback(self: &Arc<Self>, job: Arc<Job>) {
        let (Some(url), Some(secret)) = (job.spec.callback.clone(), self.callback_secret.clone())
        else {
            return;
        };
        let this = self.clone();
        tokio::spawn(async move {
            let body = {
                let s = job.state.lock().expect("job state").clone();
                serde_json::to_vec(&EndNotice::of(&job, &s)).expect("a notice serializes")
            };
            let signature = {
                use hmac::Mac;
                let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes())
                    .expect("HMAC takes any key length");
                mac.update(&body);
                format!("sha256={}", hex::encode(mac.finalize().into_bytes()))
            };
            let mut wait = CALLBACK_FIRST_WAIT;
            for attempt in 1..=CALLBACK_TRIES {
                let status = this
                    .fetch
                    .post(
                        &url,
                        body.clone(),
                        &[("x-shapeshift-signature", signature.clone())],
                    )
                    .await;
                let code = status.as_ref().ok().copied();
                this.update(&job, |s| {
                    s.callback_attempts = attempt;
                    s.callback_status = code;
                });
                match status {
                    Ok(c) if (200..300).contains(&c) => {
                        tracing::info!(job = %job.id, attempt, "callback delivered");
                        return;
                    }
                    Ok(c) => tracing::warn!(job = %job.id, attempt, status = c, "callback refused"),
                    Err(e) => tracing::warn!(job = %job.id, attempt, error = %e, "callback failed"),
                }
                tokio::time::sleep(wait).await;
                wait *= 2;
            }
        });
    }
}

/// Deliveries of a callback tried before giving up, the first wait between two, and
/// doubling after each (0.5 + 1 + 2 + 4 + 8 s: a receiver down for ~15 s still gets it).
const CALLBACK_TRIES: u32 = 6;
const CALLBACK_FIRST_WAIT: Duration = Duration::from_millis(500);
