//! Stopping work that nobody waits for any more: a client that went away, a request
//! past its deadline, a deleted session. The work checks its [`Cancel`] at points a
//! fraction of a second apart (between refinement iterations, between frames, between
//! a rig's fitting steps) and returns [`InterpError::Cancelled`](super::InterpError).

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;

/// A set of flags; the work stops when any is raised. Cheap to clone (shared flags).
#[derive(Clone, Debug, Default)]
pub struct Cancel {
    flags: Vec<Arc<AtomicBool>>,
}

impl Cancel {
    /// A token that is never raised.
    pub fn never() -> Cancel {
        Cancel::default()
    }

    /// A token with a flag of its own ([`Cancel::cancel`] raises it).
    pub fn new() -> Cancel {
        Cancel {
            flags: vec![Arc::new(AtomicBool::new(false))],
        }
    }

    /// This token, also raised by `flag` (e.g. the session's, raised when it is deleted).
    pub fn with(mut self, flag: Arc<AtomicBool>) -> Cancel {
        self.flags.push(flag);
        self
    }

    /// Raises the token's own flag (the first).
    pub fn cancel(&self) {
        if let Some(f) = self.flags.first() {
            f.store(true, Relaxed);
        }
    }

    pub fn is_cancelled(&self) -> bool {
        self.flags.iter().any(|f| f.load(Relaxed))
    }

    /// `Err(Cancelled)` once raised.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.is_cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}

/// The work was stopped by its [`Cancel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("stopped: the request was cancelled")]
pub struct Cancelled;

/// Raises a token when dropped: held by a request's future, so a client that goes
/// away or a deadline that drops the future stops the work it started.
pub struct CancelOnDrop(pub Cancel);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_flag_raises_it_and_drop_raises_its_own() {
        let session = Arc::new(AtomicBool::new(false));
        let c = Cancel::new().with(session.clone());
        assert!(c.check().is_ok());
        session.store(true, Relaxed);
        assert_eq!(c.check(), Err(Cancelled));
        let d = Cancel::new();
        drop(CancelOnDrop(d.clone()));
        assert!(d.is_cancelled());
        assert!(!Cancel::never().is_cancelled());
    }
}
