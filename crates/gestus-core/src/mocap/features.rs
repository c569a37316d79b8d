//! The gesture feature stream of paper §3.1, "joint angles of arms and
//! fore-arms", with their velocities (§3.1 clusters on "joint angles and
//! velocities"), on the 40 fps frame clock.
//!
//! Per 40 fps frame `k` (time `t_k = 0.025·(k+1)` s, [`crate::clock`]), for
//! the four [`FEATURE_BONES`] (left upper arm, left forearm, right upper arm,
//! right forearm, in that order):
//! - columns 0–11, `angle_rad`: the local rotation as a rotation vector (log
//!   map of the local quaternion, x y z per bone), radians;
//! - columns 12–23, `velocity_rad_s`: the time derivative of those, rad/s.
//!
//! The mocap (any rate) is resampled to the clock by slerp between the two
//! mocap frames around `t_k`, with mocap frame `i` at `i·Frame Time` and
//! times beyond the last frame clamped to it. A take of `N` frames gives
//! `floor(N·Frame Time / 0.025)` clock frames.
//!
//! Choices where the paper is vague: the paper uses "joint angles" without a
//! parametrisation; rotation vectors are used because they have no gimbal
//! lock and are nearly Euclidean for the arm's range. Quaternion signs are
//! kept in one hemisphere from frame to frame (the first with w ≥ 0), so the
//! vectors are continuous in time past 180° from rest (up to a full turn, where
//! any 3-D rotation vector must jump; arms never get there). Velocities are
//! central differences at 40 fps (one-sided at the ends). Offline only: the
//! central difference looks one frame ahead (delay 1 frame if ever streamed).

use super::bvh::Bvh;
use super::joints::{ArmBone, JointMap};
use super::rotation::{align_hemispheres, log_rad, slerp};
use crate::clock;
use nalgebra::UnitQuaternion;
use ndarray::{s, Array2, ArrayView2};

/// The bones whose angles make the features, in column order.
pub const FEATURE_BONES: [ArmBone; 4] = [
    ArmBone::LeftUpperArm,
    ArmBone::LeftLowerArm,
    ArmBone::RightUpperArm,
    ArmBone::RightLowerArm,
];
/// Angle columns (4 bones × 3).
pub const ANGLE_DIM: usize = 12;
/// All feature columns: angles then velocities.
pub const FEATURE_DIM: usize = 2 * ANGLE_DIM;

/// Arm features and local rotations of one take, on the 40 fps clock.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmFeatures {
    features: Array2<f32>,
    bones: Vec<ArmBone>,
    /// Per mapped bone, the local rotation of each clock frame.
    rotations: Vec<Vec<UnitQuaternion<f64>>>,
}

impl ArmFeatures {
    /// Resamples the mapped arm joints of `bvh` to the clock and computes
    /// the 24-D features. `map` must come from `bvh`'s skeleton.
    pub fn extract(bvh: &Bvh, map: &JointMap) -> Self {
        let dt = bvh.nominal_frame_time_s();
        let frames_out = clock::frames_in(bvh.frames() as f64 * dt) as usize;
        let mut bones = Vec::new();
        let mut rotations = Vec::new();
        for (bone, j) in map.bones() {
            let series: Vec<_> = (0..bvh.frames()).map(|f| bvh.rotations(f)[j]).collect();
            let mut res = resample_rotations(&series, dt, frames_out);
            align_hemispheres(&mut res);
            bones.push(bone);
            rotations.push(res);
        }
        let mut features = Array2::<f32>::zeros((frames_out, FEATURE_DIM));
        for (b, bone) in FEATURE_BONES.iter().enumerate() {
            let Some(series) = bones.iter().position(|x| x == bone).map(|i| &rotations[i]) else {
                continue;
            };
            let vecs: Vec<_> = series.iter().map(|q| log_rad(q.quaternion())).collect();
            for (k, v) in vecs.iter().enumerate() {
                let (prev, next, span) = match (k.checked_sub(1), vecs.get(k + 1)) {
                    (Some(p), Some(n)) => (&vecs[p], n, 2.0),
                    (None, Some(n)) => (v, n, 1.0),
                    (Some(p), None) => (&vecs[p], v, 1.0),
                    (None, None) => (v, v, 1.0),
                };
                let vel = (next - prev) / (span * clock::HOP_S);
                for axis in 0..3 {
                    features[[k, b * 3 + axis]] = v[axis] as f32;
                    features[[k, ANGLE_DIM + b * 3 + axis]] = vel[axis] as f32;
                }
            }
        }
        ArmFeatures {
            features,
            bones,
            rotations,
        }
    }

    /// The hop between rows, in seconds (the clock's 25 ms).
    pub fn frame_time_s(&self) -> f64 {
        clock::HOP_S
    }

    /// Number of clock frames.
    pub fn frames(&self) -> usize {
        self.features.nrows()
    }

    /// `frames × 24`: [`angle_rad`](Self::angle_rad) then
    /// [`velocity_rad_s`](Self::velocity_rad_s).
    pub fn features(&self) -> &Array2<f32> {
        &self.features
    }

    /// `frames × 12` rotation vectors, radians.
    pub fn angle_rad(&self) -> ArrayView2<'_, f32> {
        self.features.slice(s![.., ..ANGLE_DIM])
    }

    /// `frames × 12` velocities of the rotation vectors, rad/s.
    pub fn velocity_rad_s(&self) -> ArrayView2<'_, f32> {
        self.features.slice(s![.., ANGLE_DIM..])
    }

    /// The mapped bones (the four feature bones, plus hands where mapped).
    pub fn bones(&self) -> &[ArmBone] {
        &self.bones
    }

    /// The local rotation of `bone` at each clock frame, if mapped.
    pub fn rotations(&self, bone: ArmBone) -> Option<&[UnitQuaternion<f64>]> {
        let i = self.bones.iter().position(|&b| b == bone)?;
        Some(&self.rotations[i])
    }

    /// Column names, e.g. `leftUpperArm.angle_rad.x`,
    /// `rightLowerArm.velocity_rad_s.z`.
    pub fn column_names() -> Vec<String> {
        ["angle_rad", "velocity_rad_s"]
            .iter()
            .flat_map(|kind| {
                FEATURE_BONES.iter().flat_map(move |b| {
                    ["x", "y", "z"]
                        .iter()
                        .map(move |a| format!("{}.{kind}.{a}", b.vrm_name()))
                })
            })
            .collect()
    }
}

/// Resamples a rotation series sampled every `frame_time_s` (frame `i` at
/// `i·frame_time_s`) to `frames_out` clock frames at `t_k = 0.025·(k+1)`,
/// slerping between neighbours and clamping at the ends. Empty in, empty out.
pub fn resample_rotations(
    series: &[UnitQuaternion<f64>],
    frame_time_s: f64,
    frames_out: usize,
) -> Vec<UnitQuaternion<f64>> {
    let Some(last) = series.len().checked_sub(1) else {
        return Vec::new();
    };
    (0..frames_out)
        .map(|k| {
            let pos = clock::frame_centre_s(k as u64) / frame_time_s;
            if pos >= last as f64 {
                return series[last];
            }
            let i = pos.floor() as usize;
            slerp(&series[i], &series[i + 1], pos - i as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn resampling_a_constant_rate_turn_is_exact() {
        // 60 fps, 1 rad/s about Y: at 40 fps frame k the angle is t_k rad.
        let dt = 1.0 / 60.0;
        let series: Vec<_> = (0..120)
            .map(|i| UnitQuaternion::from_axis_angle(&Vector3::y_axis(), i as f64 * dt))
            .collect();
        let out = resample_rotations(&series, dt, 80);
        assert_eq!(out.len(), 80);
        for (k, q) in out.iter().enumerate() {
            let t = clock::frame_centre_s(k as u64).min(119.0 * dt);
            let want = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), t);
            assert!(q.rotation_to(&want).angle() < 1e-6, "frame {k}");
        }
        assert!(resample_rotations(&[], dt, 5).is_empty());
    }

    #[test]
    fn column_names_carry_units() {
        let names = ArmFeatures::column_names();
        assert_eq!(names.len(), FEATURE_DIM);
        assert_eq!(names[0], "leftUpperArm.angle_rad.x");
        assert_eq!(names[FEATURE_DIM - 1], "rightLowerArm.velocity_rad_s.z");
    }
}
