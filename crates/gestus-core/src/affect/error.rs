//! What can go wrong in affect training and estimation.

/// Why affect could not be trained or estimated. Nothing in `affect`
/// panics on input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AffectError {
    #[error("invalid affect parameter `{name}`: {reason}")]
    InvalidParameter { name: &'static str, reason: String },
    #[error("no training frames for the affect SVRs")]
    EmptyTrainingSet,
    #[error("session {session}: {what} has {found} values per frame/frames, expected {expected}")]
    DimensionMismatch {
        session: String,
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("session {session}: non-finite {what} at frame {frame}, column {column}")]
    NonFinite {
        session: String,
        what: &'static str,
        frame: usize,
        column: usize,
    },
    #[error("prosody frame {frame}: non-finite feature in column {column}")]
    NonFiniteInput { frame: u64, column: usize },
    #[error("SVR solver did not converge within {iterations} iterations")]
    NotConverged { iterations: usize },
    #[error("invalid affect model ({what}): {problem}")]
    InvalidModel { what: &'static str, problem: String },
}
