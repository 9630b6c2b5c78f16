//! Why a Poisson system could not be built.

/// Why the system could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoissonError {
    #[error("the mesh has no triangle with non-zero area in the reference pose")]
    NoArea,
    #[error("sparse Cholesky failed: {0}")]
    Factorization(String),
}
