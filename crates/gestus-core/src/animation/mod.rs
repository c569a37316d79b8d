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
//!   slerp, and the animators' playback at near the unit's own speed.
//! - [`smooth`]: the exponential blend across unit boundaries (§3.3, Fig. 1)
//!   and into the rest pose.
//! - [`animate_offline`] ([`offline`]): the whole chain over decoded segments.
//!   Delay: the whole sequence.
//! - [`StreamingAnimator`] ([`streaming`]): one committed label in, one pose
//!   out, no allocation per frame. Delay: 0 frames (it adds none to the
//!   decoder's lag: the blend is causal and a unit starts on its first
//!   committed frame).
//! - [`ForearmRoll`] ([`roll`]): the forearm turning about its own axis as
//!   the elbow flexes, the wrist left where it is (beyond the paper).
//!   Delay: 0 frames.
//! - [`Wander`] ([`wander`]): a slow wander of the shoulders and elbows on
//!   top, so that holds and rest are never frozen (beyond the paper).
//!   Delay: 0 frames.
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

mod error;
mod frame;
mod offline;
mod pool;
mod pose;
pub mod resample;
mod roll;
mod select;
mod smooth;
mod streaming;
mod wander;

pub use error::AnimationError;
pub use frame::{quaternion_from_xyzw, BonePose, Frame};
pub use offline::{animate_offline, OfflineAnimation};
pub use pool::{UnitPool, DEFAULT_MAX_CANDIDATES_PER_CLASS};
pub use pose::{geodesic_rad, identity_pose, Pose, MAX_BONES};
pub use roll::{ForearmRoll, ROLLING_POOL_SHARE, ROLL_PER_FLEXION};
pub use select::{
    affect_cost, duration_cost, fill_transition_bounds, select_next, select_units, sequence_cost,
    transition_cost, LabelTarget, Selection,
};
pub use smooth::{min_jerk, BlendWindow, MAX_JOINT_SPEED_DEG_PER_S};
pub use streaming::{predicted_remaining_frames, AnimatorInput, StreamingAnimator};
pub use wander::{Wander, ENVELOPE_TIME_S, MOVING_POOL_DEG_PER_S, REST_FRACTION, WANDER_RMS_RAD};

#[cfg(test)]
mod tests;
