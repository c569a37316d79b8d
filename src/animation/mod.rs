//! Gesture animation (paper §3.3, §4.4): decoded gesture classes and
//! durations in, one arm pose per 40 fps frame out.
//!
//! - [`UnitPool`] ([`pool`]): the gesture pool of the model bundle, checked
//!   and converted once (quaternions in `f64`, start/end poses, candidates per
//!   class, the rest pose, the class fallback).
//! - [`select`]: unit selection, eq. (16)–(17): offline by exact dynamic
//!   programming, streaming by the DP's last step with the previous unit
//!   fixed.
//! - [`resample`]: a unit stretched or compressed to a duration by quaternion
//!   slerp.
//! - [`smooth`]: the exponential blend across unit boundaries (§3.3, Fig. 1)
//!   and into the rest pose.
//! - [`animate_offline`] ([`offline`]): the whole chain over decoded segments.
//!   Delay: the whole sequence.
//! - [`StreamingAnimator`] ([`streaming`]): one committed label in, one pose
//!   out, no allocation per frame. Delay: 0 frames (it adds none to the
//!   decoder's lag: the blend is causal and a unit starts on its first
//!   committed frame).
//! - [`Frame`] ([`frame`]): the pose as the server sends it.
//!
//! A pose is a [`Pose`]: one local rotation per arm bone in
//! [`crate::model::SkeletonSpec::arm_bones`] order, in a fixed-size array of
//! [`MAX_BONES`] (unused slots stay the identity) so that per-frame code never
//! allocates.
//!
//! Written by hand: unit selection, its distortions and the boundary blend are
//! this project's own (no crate does them); the quaternion maths is nalgebra's
//! and [`crate::mocap::rotation`]'s.

pub mod frame;
pub mod offline;
pub mod pool;
pub mod resample;
pub mod select;
pub mod smooth;
pub mod streaming;

pub use frame::{BonePose, Frame};
pub use offline::{animate_offline, OfflineAnimation};
pub use pool::UnitPool;
pub use select::{fill_transition_bounds, select_units, LabelTarget};
pub use smooth::{BlendWindow, MAX_JOINT_SPEED_DEG_PER_S};
pub use streaming::{predicted_remaining_frames, AnimatorInput, StreamingAnimator};

use nalgebra::UnitQuaternion;

/// The most arm bones a skeleton animates: the six of
/// [`crate::mocap::ArmBone::ALL`].
pub const MAX_BONES: usize = 6;

/// One local rotation per arm bone; slots past the skeleton's bone count are
/// the identity.
pub type Pose = [UnitQuaternion<f64>; MAX_BONES];

/// The pose with every bone at the identity.
pub fn identity_pose() -> Pose {
    [UnitQuaternion::identity(); MAX_BONES]
}

/// The geodesic angle between two rotations, radians in [0, π]; precise near
/// zero, unlike `acos` of the dot product.
pub fn geodesic_rad(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let d = a.inverse() * b;
    2.0 * d.imag().norm().atan2(d.w.abs())
}

/// Why the animation stage cannot run on its input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AnimationError {
    #[error("animation: the gesture pool has no usable segment (every segment is empty, or the pool is)")]
    EmptyPool,
    #[error("animation: the skeleton animates {got} arm bones; at most {MAX_BONES} are supported")]
    TooManyBones { got: usize },
    #[error("animation: the skeleton has no arm bones")]
    NoBones,
    #[error("animation: pool segment {segment} frame {frame} has {got} bone rotations, the skeleton has {want} arm bones")]
    BoneCount {
        segment: usize,
        frame: usize,
        got: usize,
        want: usize,
    },
    #[error("animation: pool segment {segment} frame {frame} bone {bone}: rotation {value:?} is not a finite non-zero quaternion")]
    BadRotation {
        segment: usize,
        frame: usize,
        bone: usize,
        value: [f32; 4],
    },
    #[error("animation: arm bone {bone} names joint {joint}, the skeleton has {joints} joints")]
    BadJoint {
        bone: usize,
        joint: usize,
        joints: usize,
    },
    #[error("animation: joint {joint} has no three rotation channels, so its Euler angles are undefined")]
    NoRotationChannels { joint: String },
    #[error("animation: {what} has {got} frames, the decoded segments cover {want}")]
    FrameCount {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("animation: segment {index} starts at frame {start_frame}, expected {expected} (segments must tile the frames in order), or has zero duration")]
    BadSegments {
        index: usize,
        start_frame: usize,
        expected: usize,
    },
    #[error("animation: {what} is not finite")]
    NotFinite { what: &'static str },
}

#[cfg(test)]
mod tests;
