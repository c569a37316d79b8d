//! Motion capture: the gesture side of the corpus (paper §3.1) and the
//! animation output (§3.3). Offline, not a per-frame streaming stage.
//!
//! - [`bvh`]: BVH read/write for any hierarchy and channel layout, rotations
//!   as quaternions, forward kinematics; [`Skeleton`] + [`Bvh`].
//! - [`rotation`]: the six BVH Euler orders, log map, slerp.
//! - [`joints`]: which joints are the arms ([`JointMap`]), detected from
//!   GENEA/BEAT/ZEGGS/Mixamo, CMU, VRM (Unity), SMPL-X or Unreal names or given explicitly,
//!   with VRM humanoid bone names.
//! - [`features`]: the 24-D arm feature stream (rotation vectors of the upper
//!   arms and forearms plus their velocities) resampled to the 40 fps clock.
//! - [`smplx`]: SMPL-X motion in `.npz` (BEAT2) as a [`Bvh`] on gestus's
//!   SMPL-X template skeleton.
//!
//! [`read_motion`] reads either kind of file by its extension: `.npz` (any
//! case) is SMPL-X, anything else BVH.

mod bvh;
mod features;
mod joints;
mod rotation;
mod smplx;

use std::path::Path;

pub use bvh::{Bvh, BvhError, Channel, EndSite, Joint, MotionWriter, Skeleton};
pub use features::{resample_rotations, ArmFeatures, ANGLE_DIM, FEATURE_BONES, FEATURE_DIM};
pub use joints::{ArmBone, JointMap, JointMapError, JointMapSpec};
pub use rotation::{align_hemispheres, log_rad, slerp, Axis, EulerOrder};
pub use smplx::{
    read_npz, template_skeleton, SmplxError, SmplxMotion, BODY_JOINTS, PELVIS_FROM_ORIGIN_CM,
    POSE_WIDTHS,
};

/// Why a motion file could not be read (the message names the file).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MotionFileError {
    #[error(transparent)]
    Bvh(#[from] BvhError),
    #[error(transparent)]
    Smplx(#[from] SmplxError),
}

/// Whether `path` names an SMPL-X `.npz` (by extension, any case).
pub fn is_npz(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"))
}

/// Reads a motion file: an SMPL-X `.npz` ([`smplx::read_npz`]) or a BVH.
pub fn read_motion(path: impl AsRef<Path>) -> Result<Bvh, MotionFileError> {
    let path = path.as_ref();
    Ok(if is_npz(path) {
        smplx::read_npz(path)?
    } else {
        Bvh::from_file(path)?
    })
}
