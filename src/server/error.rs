//! The server's start-up and serving errors.

use crate::pipeline::PipelineError;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("model: {0}")]
    Model(#[from] PipelineError),
    #[error(transparent)]
    Vmc(#[from] super::vmc::VmcError),
    #[error("recordings: {0}")]
    Record(#[from] super::record::RecordError),
}
