//! The evaluation's errors (its own file so that the submodules that
//! return them, [`super::calibrate`] among them, need not import the module
//! that imports them).

use crate::cluster::ClusterError;
use crate::corpus::CorpusError;
use crate::train::TrainError;
use gestus_core::animation::AnimationError;
use gestus_core::hsmm::decode::DecodeError;
use gestus_core::hsmm::Structure;
use gestus_core::model::ModelError;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    #[error(transparent)]
    Corpus(#[from] CorpusError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error("clustering: {0}")]
    Cluster(#[from] ClusterError),
    #[error("fold model: {0}")]
    Model(#[from] ModelError),
    #[error("held-out session `{session}`, structure `{structure}`: {source}")]
    Decode {
        session: String,
        structure: Structure,
        source: DecodeError,
    },
    #[error("motion figures: {0}")]
    Motion(#[from] super::motion::MotionError),
    #[error("animation: {0}")]
    Animation(#[from] AnimationError),
    #[error("affect estimate: {0}")]
    Affect(#[from] gestus_core::affect::AffectError),
    #[error("{}: {source}", path.display())]
    Write {
        path: std::path::PathBuf,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("evaluation: {0}")]
    Invalid(String),
}
