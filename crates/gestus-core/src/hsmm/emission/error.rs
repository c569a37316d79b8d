//! Why an emission model could not be built, trained or loaded.

use crate::hsmm::gmm::error::GmmError;

/// Why an emission model could not be built, trained or loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EmissionError {
    #[error(
        "unknown emission structure `{0}` (known: p, a, ap, p|a, p|ahat, and p|X or p|Xhat \
         with X one of A, V, D, AV, AD, VD)"
    )]
    UnknownStructure(String),
    /// One class's mixture could not be fitted or is invalid.
    #[error("emission of gesture class {class}: {source}")]
    Class {
        class: usize,
        #[source]
        source: GmmError,
    },
    /// The parameters do not fit the structure (class count, dimensions,
    /// covariance form), or a model cannot be derived from another.
    #[error("emission model: {0}")]
    Invalid(String),
    /// The training frames are inconsistent with the segments.
    #[error("emission training frames: {0}")]
    InvalidFrames(String),
}
