//! Errors of the clustering stage: bad parameters (caught once, by
//! [`ClusterConfig::check`](super::params::ClusterConfig::check)) and bad input data
//! (caught before any fitting starts). Nothing in `cluster` panics on input.

/// Why clustering could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ClusterError {
    /// A parameter is out of its valid range.
    #[error("invalid clustering parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The field of [`ClusterConfig`](super::params::ClusterConfig).
        name: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
    /// `fit` was given no sessions.
    #[error("no feature sessions to cluster")]
    NoSessions,
    /// A session has no feature columns, or not as many as the others.
    #[error("session {session} has {found} feature columns, expected {expected}")]
    DimensionMismatch {
        /// Index of the session in the input.
        session: usize,
        /// The column count of the first session (or of the model).
        expected: usize,
        /// This session's column count.
        found: usize,
    },
    /// A velocity column index is not a column of the features.
    #[error("velocity column {column} is out of range for {dims} feature columns")]
    VelocityColumnOutOfRange {
        /// The offending column index.
        column: usize,
        /// The number of feature columns.
        dims: usize,
    },
    /// A feature is NaN or infinite.
    #[error("session {session} has a non-finite feature at frame {frame}, column {column}")]
    NonFinite {
        /// Index of the session.
        session: usize,
        /// Frame index within the session.
        frame: usize,
        /// Column index.
        column: usize,
    },
    /// A session cannot hold even one gesture segment of the minimum length.
    #[error(
        "session {session} has {frames} frames, shorter than the minimum segment of \
         {min_segment_frames} frames"
    )]
    SessionTooShort {
        /// Index of the session.
        session: usize,
        /// Its length in frames.
        frames: usize,
        /// The effective minimum segment length in frames.
        min_segment_frames: usize,
    },
    /// The initial segmentation produced fewer segments than classes.
    #[error(
        "{classes} gesture classes requested but the data gives only {segments} initial segments"
    )]
    TooFewSegments {
        /// The number of classes M.
        classes: usize,
        /// The number of initial speed-minimum segments.
        segments: usize,
    },
}
