//! Stopping a running extraction: a cancel flag (the session was deleted) and a wall
//! time budget, checked between levels, mean-shift batches and QEM collapses — often
//! enough that a stop takes effect well within a second.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::time::{Duration, Instant};

use super::error::ExtractError;

/// When an extraction must give up.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stop<'a> {
    cancelled: Option<&'a AtomicBool>,
    deadline: Option<(Instant, Duration)>,
}

impl<'a> Stop<'a> {
    /// Never stops.
    pub fn never() -> Stop<'static> {
        Stop::default()
    }

    /// Stops when `cancelled` is set or `budget` has passed since now.
    pub fn new(cancelled: Option<&'a AtomicBool>, budget: Option<Duration>) -> Stop<'a> {
        Stop {
            cancelled,
            deadline: budget.map(|b| (Instant::now() + b, b)),
        }
    }

    /// `Err` once the extraction should stop.
    pub fn check(&self) -> Result<(), ExtractError> {
        if self.cancelled.is_some_and(|c| c.load(Relaxed)) {
            return Err(ExtractError::Cancelled);
        }
        match self.deadline {
            Some((at, budget)) if Instant::now() >= at => Err(ExtractError::OutOfTime {
                seconds: budget.as_secs_f64(),
            }),
            _ => Ok(()),
        }
    }
}
