//! The arm pose every animation stage passes on: one local rotation per arm
//! bone, in a fixed-size array so that per-frame code never allocates.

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
