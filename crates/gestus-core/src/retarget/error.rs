//! Why a [`super::Retargeter`] could not be built. Not a stage (no delay).

use crate::animation::AnimationError;
use crate::model::ModelError;

/// The model's skeleton gives no geometry to retarget from.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RetargetError {
    #[error("the model's skeleton is invalid: {0}")]
    Model(#[from] ModelError),
    #[error("the target skeleton has no frame: {0}")]
    Frame(#[from] AnimationError),
    #[error("the skeleton's left and right upper arms are at the same place (across its up axis), so its left cannot be told")]
    NoShoulderSpan,
    #[error("the skeleton's {bone} has no child joint or end site to point along")]
    NoBoneDirection { bone: &'static str },
}
