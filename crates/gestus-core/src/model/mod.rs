//! The model bundle: everything `synth` and `serve` need, in one versioned
//! file — the prosody settings, the affect SVRs, the HSMM (Π, A, D), the
//! emission models of every trained structure, the gesture pool for unit
//! selection, and the skeleton to animate. Not a streaming stage.
//!
//! [`Model`] is the content; its fields are plain serialisable data (no −∞:
//! probabilities, not logs), so the JSON form documented in
//! `proto/model.schema.json` can be read by other tools.
//!
//! # The file ([`file`](mod@file))
//! Gzip-compressed JSON: any tool can read it (`zcat m.gestus | jq`), it is
//! a few MB for a full model, and JSON keeps every `f64` and `f32` exact
//! (shortest round-trip printing). The JSON object opens with
//! `"format": "gestus-model"` and `"version"`, so a wrong file or one from a
//! newer gestus is named as such rather than as a parse error.
//!
//! # Validation ([`Model::validate`], run by every load and save)
//! - `version` is [`MODEL_VERSION`] (a newer one: "made by a newer
//!   gestus"), `fps` is [`crate::clock::FPS`];
//! - the HSMM through [`Hsmm::new`] (Π, the rows of A and of D sum to 1, A's
//!   diagonal is zero);
//! - every emission model through [`EmissionParameters::validate`]
//!   (weights, positive-definite covariances) with M classes, no structure
//!   twice;
//! - the SVRs through [`AffectModel::validate`], the prosody settings
//!   through [`ProsodyConfig::check`];
//! - the skeleton through [`Skeleton::new`], the arm bones (each once, the
//!   four required ones present, joints in range with rotation channels);
//! - the pool: classes below M, every frame one finite unit quaternion per
//!   arm bone, finite mean affect.
//!
//! A model that passes can be handed to every stage: [`Model::hsmm`],
//! [`Model::emission_model`] (trained or derived) and
//! [`SkeletonSpec::to_skeleton`] cannot fail on it.
//!
//! [`Hsmm::new`]: crate::hsmm::Hsmm::new
//! [`EmissionParameters::validate`]: crate::hsmm::emission::EmissionParameters::validate
//! [`AffectModel::validate`]: crate::affect::AffectModel::validate
//! [`ProsodyConfig::check`]: crate::prosody::ProsodyConfig::check
//! [`Skeleton::new`]: crate::mocap::Skeleton::new

mod bundle;
mod error;
pub mod file;

pub use bundle::{
    EmissionWeight, EndSiteSpec, HsmmParameters, JointSpec, Model, PoolSegment, SkeletonSpec,
    MODEL_VERSION, QUATERNION_NORM_TOLERANCE,
};
pub use error::ModelError;
