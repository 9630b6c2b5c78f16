//! Why extraction refused to run or stopped: its one error type, in a file of its own so
//! that every stage can return it without importing the pipeline that calls them.

/// Why extraction refused to run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtractError {
    #[error("extraction needs at least 2 poses, got {0}")]
    TooFewPoses(usize),
    #[error("invalid parameter {name} = {value}: {why}")]
    Params {
        name: &'static str,
        value: f64,
        why: String,
    },
    #[error("cancelled")]
    Cancelled,
    #[error("ran out of time: the extraction budget is {seconds} s (--extract-timeout)")]
    OutOfTime { seconds: f64 },
}
