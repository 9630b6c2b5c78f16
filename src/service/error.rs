//! Why the service refuses a request or fails at it, as sessions, jobs, frames and
//! fetching see it. The HTTP layer gives each kind its status and code
//! (`http/error.rs`); nothing else knows status codes.

/// A refusal or a failure of a service operation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServiceError {
    /// The request is malformed or asks for something out of range.
    #[error("{0}")]
    BadRequest(String),
    /// Not an id of ours.
    #[error("{0}")]
    BadId(String),
    /// The input cannot be used (a bad mesh, a file that cannot be read).
    #[error("{0}")]
    BadInput(String),
    /// A file in a format the service does not read.
    #[error("{0}")]
    Unsupported(String),
    /// Over a budget; the message names the setting that sets it.
    #[error("{0}")]
    TooLarge(String),
    /// A body fetched from a URL is over the upload limit.
    #[error("{0}")]
    FetchTooLarge(String),
    /// A URL the fetch rules refuse, or one that cannot be fetched.
    #[error("{0}")]
    FetchRefused(String),
    /// No such session or job.
    #[error("{0}")]
    NotFound(String),
    /// The session is not ready for frames.
    #[error("{0}")]
    NotReady(String),
    /// The session failed: it cannot serve a job.
    #[error("{0}")]
    SessionFailed(String),
    /// The job has no result yet.
    #[error("{0}")]
    NotDone(String),
    /// A queue is full; try again after `retry_after` seconds.
    #[error("{message}")]
    Busy { message: String, retry_after: u64 },
    /// A failure of ours: the detail goes to the log, never to a client.
    #[error("{0}")]
    Internal(String),
    /// The work was stopped: its client went away, its deadline passed, or its
    /// session or job was deleted (nobody reads this answer).
    #[error("{0}")]
    Cancelled(String),
}

impl ServiceError {
    pub fn bad_request(message: impl Into<String>) -> Self {
        ServiceError::BadRequest(message.into())
    }
    pub fn bad_input(message: impl Into<String>) -> Self {
        ServiceError::BadInput(message.into())
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        ServiceError::NotFound(message.into())
    }
    pub fn internal(message: impl Into<String>) -> Self {
        ServiceError::Internal(message.into())
    }
    /// Over the budget `flag` sets.
    pub fn too_large(what: impl std::fmt::Display, flag: &str) -> Self {
        ServiceError::TooLarge(format!("{what} ({flag})"))
    }

    /// The same error, its message prefixed with where it happened ("request 2: …").
    pub fn context(self, place: impl std::fmt::Display) -> Self {
        use ServiceError::*;
        let at = |m: String| format!("{place}: {m}");
        match self {
            BadRequest(m) => BadRequest(at(m)),
            BadId(m) => BadId(at(m)),
            BadInput(m) => BadInput(at(m)),
            Unsupported(m) => Unsupported(at(m)),
            TooLarge(m) => TooLarge(at(m)),
            FetchTooLarge(m) => FetchTooLarge(at(m)),
            FetchRefused(m) => FetchRefused(at(m)),
            NotFound(m) => NotFound(at(m)),
            NotReady(m) => NotReady(at(m)),
            SessionFailed(m) => SessionFailed(at(m)),
            NotDone(m) => NotDone(at(m)),
            Busy {
                message,
                retry_after,
            } => Busy {
                message: at(message),
                retry_after,
            },
            Internal(m) => Internal(at(m)),
            Cancelled(m) => Cancelled(at(m)),
        }
    }
}
