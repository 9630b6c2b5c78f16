//! What the caller chooses and what can go wrong: the interpolation method and the
//! interpolator's errors.

use super::poisson::PoissonError;

/// How in-betweens are made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InterpMethod {
    /// The paper: hierarchical pose transformation + local detail + Poisson (§5).
    #[default]
    Mms,
    /// Vertex lerp (the shrinking baseline of Fig. 1).
    Linear,
    /// Xu et al. 2005: per-triangle slerp/lerp of the polar factors, same Poisson solve,
    /// no components.
    Gradient,
}

impl std::str::FromStr for InterpMethod {
    type Err = String;
    /// The CLI's and the service's spelling: `mms`, `linear` or `gradient`.
    fn from_str(s: &str) -> Result<InterpMethod, String> {
        match s {
            "mms" => Ok(InterpMethod::Mms),
            "linear" => Ok(InterpMethod::Linear),
            "gradient" => Ok(InterpMethod::Gradient),
            _ => Err(format!(
                "unknown method '{s}': expected mms, linear or gradient"
            )),
        }
    }
}

/// What a caller chooses for a frame: the method and how many near-isometric
/// refinement iterations follow its solve (`interp::refine`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Interpolation {
    pub method: InterpMethod,
    pub refine: usize,
}

impl Interpolation {
    /// Refinement iterations when the caller gives none: none, so a caller who does
    /// not ask gets the paper's frames. A pair's first refined frame builds two grid
    /// nodes (~90 ms on the cat at 16 iterations, seconds at a million triangles;
    /// docs/decisions.md, "Near-isometric refinement"); it is the caller's choice.
    pub const DEFAULT_REFINE: usize = 0;
    /// Most refinement iterations a frame may ask for (a node of 64 takes ~190 ms on
    /// the cat, one thread).
    pub const MAX_REFINE: usize = 64;

    /// `method` (absent: mms) with `refine` iterations (absent: [`Self::DEFAULT_REFINE`]
    /// for mms; the baselines stay unrefined unless asked).
    pub fn new(method: Option<InterpMethod>, refine: Option<usize>) -> Result<Self, String> {
        let method = method.unwrap_or_default();
        let refine = match (refine, method) {
            (Some(n), _) => n,
            (None, InterpMethod::Mms) => Self::DEFAULT_REFINE,
            (None, _) => 0,
        };
        if refine > Self::MAX_REFINE {
            return Err(format!(
                "refine = {refine}: at most {} refinement iterations",
                Self::MAX_REFINE
            ));
        }
        Ok(Interpolation { method, refine })
    }
}

impl From<InterpMethod> for Interpolation {
    /// The method unrefined.
    fn from(method: InterpMethod) -> Self {
        Interpolation { method, refine: 0 }
    }
}

/// Why an interpolator could not be built or a frame asked for is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InterpError {
    #[error(transparent)]
    Poisson(#[from] PoissonError),
    #[error("the pose configuration is for {found} triangles and {poses} poses, the pose set has {expected} triangles and {set_poses} poses")]
    ConfigMismatch {
        found: usize,
        poses: usize,
        expected: usize,
        set_poses: usize,
    },
    #[error("invalid pose configuration: {0}")]
    InvalidConfig(String),
    #[error("pose {pose} does not exist: there are {count}")]
    NoSuchPose { pose: usize, count: usize },
    #[error("δ = {0} is not a finite number")]
    BadDelta(f64),
    #[error("blend weights: {0}")]
    BadWeights(String),
    #[error("keyframes: {0}")]
    BadKeys(String),
    #[error(transparent)]
    Cancelled(#[from] super::Cancelled),
}
