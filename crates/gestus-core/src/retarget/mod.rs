//! Retargeting: the model's arm rotations onto the skeleton a client's
//! character has — VRM 1.0 or 0.x, Unity's humanoid, Mixamo, the UE5
//! mannequin, or the model's own — in that engine's names, axes,
//! handedness and units. Delay: 0 frames (a frame in, the same frame out).
//!
//! - [`profile`]: [`Profile`] (parsed from `"vrm"`, … in any case) and each
//!   profile's [`Conventions`] and target skeleton (T-pose, identity rest
//!   rotations).
//! - [`convert`]: [`Retargeter`], built once per session from the model's
//!   [`crate::model::SkeletonSpec`] and a profile; per frame it turns the
//!   model's local arm rotations into the target's so that each bone points
//!   the same way relative to the chest, allocation-free.
//! - [`error`]: [`RetargetError`], why a retargeter cannot be built.
//!
//! Choices: the target joints' frames are parallel to the target's world at
//! rest (as VRM's normalised bones and BVH), so the output is the local
//! rotation an engine sets on a bone of that rest pose; the rest-pose
//! difference is one shortest-arc rotation per bone, found once; handedness
//! is a conjugation. The conventions and what is tested are in
//! `docs/retargeting.md`.

mod convert;
mod error;
mod profile;

pub use convert::Retargeter;
pub use error::RetargetError;
pub use profile::{Conventions, Profile, ProfileError, SideNames};
