//! Why a mixture could not be fitted or is not valid.

/// Why a mixture could not be fitted or is not valid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GmmError {
    /// A fitting parameter is out of range.
    #[error("invalid GMM parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The field of [`GmmConfig`](super::fit::GmmConfig).
        name: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
    /// A mixture's parameters are inconsistent (dimensions, weights,
    /// covariances that are not positive definite, non-finite values).
    #[error("invalid Gaussian mixture: {0}")]
    InvalidMixture(String),
    /// The data cannot be fitted: wrong dimensions, too few frames, a
    /// non-finite value.
    #[error("GMM data: {0}")]
    InvalidData(String),
}

pub(super) fn invalid_mixture(reason: impl Into<String>) -> GmmError {
    GmmError::InvalidMixture(reason.into())
}
