//! The server's start-up and serving errors.

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Vmc(#[from] super::vmc::VmcError),
    #[error("model: {0}")]
    Load(#[from] super::live::LoadError),
    #[error("recordings: {0}")]
    Record(#[from] super::record::RecordError),
    #[error("cluster: {0}")]
    Nats(#[from] async_nats::ConnectError),
}
