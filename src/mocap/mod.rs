//! Motion capture: the gesture side of the corpus (paper §3.1) and the
//! animation output (§3.3). Offline, not a per-frame streaming stage.
//!
//! - [`bvh`]: BVH read/write for any hierarchy and channel layout, rotations
//!   as quaternions, forward kinematics; [`Skeleton`] + [`Bvh`].
//! - [`rotation`]: the six BVH Euler orders, log map, slerp.
//! - [`joints`]: which joints are the arms ([`JointMap`]), detected from
//!   GENEA/BEAT/ZEGGS/Mixamo, CMU, VRM or SMPL-X names or given explicitly,
//!   with VRM humanoid bone names.
//! - [`features`]: the 24-D arm feature stream (rotation vectors of the upper
//!   arms and forearms plus their velocities) resampled to the 40 fps clock.

pub mod bvh;
pub mod features;
pub mod joints;
pub mod rotation;

pub use bvh::{Bvh, BvhError, Channel, EndSite, Joint, Skeleton};
pub use features::{ArmFeatures, FEATURE_BONES, FEATURE_DIM};
pub use joints::{ArmBone, JointMap, JointMapError, JointMapSpec};
pub use rotation::{Axis, EulerOrder};
