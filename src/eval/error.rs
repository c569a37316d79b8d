//! The evaluation's errors (its own file so that the submodules that
//! return them, [`super::calibrate`] among them, need not import the module
//! that imports them).

use crate::animation::AnimationError;
use crate::cluster::ClusterError;
use crate::corpus::CorpusError;
use crate::hsmm::decode::DecodeError;
use crate::hsmm::emission::Structure;
use crate::model::ModelError;
use crate::train::TrainError;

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
    Affect(#[from] crate::affect::AffectError),
    #[error("{}: {source}", path.display())]
    Write {
        path: std::path::PathBuf,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("evaluation: {0}")]
    Invalid(String),
}
