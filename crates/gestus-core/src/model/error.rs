//! Why a model could not be read, written or used.

use std::path::PathBuf;

/// Why a model could not be read, written or used. Nothing here panics on
/// file data.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Any other error, about the file `path`.
    #[error("{}: {source}", path.display())]
    InFile {
        path: PathBuf,
        source: Box<ModelError>,
    },
    #[error("not a gestus model: not gzip-compressed (a model is gzip-compressed JSON)")]
    NotGzip,
    #[error("damaged or truncated model: {0}")]
    Decompress(std::io::Error),
    #[error("cannot compress the model: {0}")]
    Compress(std::io::Error),
    #[error("not a gestus model: {0}")]
    NotAModel(String),
    #[error(
        "model version {found} was made by a newer gestus (this one reads version {supported})"
    )]
    NewerVersion { found: u64, supported: u32 },
    #[error("model version {found} is not supported (this gestus reads version {supported})")]
    UnsupportedVersion { found: u64, supported: u32 },
    #[error("malformed model JSON: {0}")]
    Json(String),
    #[error("invalid model: {part}: {problem}")]
    Invalid { part: String, problem: String },
}
