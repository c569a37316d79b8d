//! The forearm's roll (pronation–supination) as the elbow flexes, on top of
//! the animation. Beyond the paper (which plays the selected units as they
//! are); stateless, delay: 0 frames.
//!
//! Why: a person's forearm turns about its own axis as they gesture — the
//! palm turns up as the elbow bends into an offering or a beat — and that
//! turn is much of the forearm's angular speed relative to the upper arm on
//! real co-speech motion capture (at p90 177–185 °/s, while the wrists move
//! no faster than gestus's; of the two shared takes' forearm turning, 19 %
//! and 42 % is roll). The synthetic corpus's forearms only flex (0 %), so
//! gestus's forearm turned at 0.6–0.8× the people's at p90; with the roll,
//! 0.78–0.99× (`docs/evaluation.md`). Planting the roll in the
//! corpus instead reshaped its clustering (the forearm's extra motion became
//! a feature dimension) so that `p|a` lost the paper's duration ordering at
//! M = 8 (`docs/evaluation.md`); here it changes the motion sent and nothing
//! the model learns or decodes.
//!
//! What: each forearm's local rotation `q` is followed by a turn about the
//! forearm's own long axis `d` (the hand joint's offset, which `q` carries
//! to the wrist), of `ROLL_PER_FLEXION` radians per radian of elbow flexion
//! beyond the rest pose's:
//!
//! `q' = q · R(d, ±c·(φ(q) − φ(q_rest)))`, `φ(q) = ∠(u, q·d)`,
//!
//! with `u` the forearm joint's own offset (the upper arm's axis), so `φ` is
//! the elbow's flexion; `+` for the right forearm, `−` for the left
//! (supination of each, with `d` pointing to the wrist). `R(d, ·)·d = d`, so
//! the wrist stays where the unit put it: the hand's path and speed are
//! unchanged, only the forearm and the hand's orientation turn (at most
//! 90° of roll for 90° of flexion, within a forearm's range). Only a pool
//! whose forearms do not roll already gets it ([`ForearmRoll::for_pool`]:
//! under [`ROLLING_POOL_SHARE`] of their turning; `gestus model inspect`
//! says which): a model trained on real motion capture plays its units'
//! own roll. As a function
//! of the pose alone it keeps streaming and offline synthesis frame for frame
//! equal. Written by hand: one angle and one quaternion per forearm.

use nalgebra::{Unit, UnitQuaternion, Vector3};

use super::pool::UnitPool;
use super::pose::Pose;
use crate::mocap::ArmBone;
use crate::model::SkeletonSpec;

/// Radians of roll per radian of elbow flexion beyond rest.
pub const ROLL_PER_FLEXION: f64 = 1.0;
/// A pool whose forearms' turning is at least this share roll (about the
/// forearm's own axis) already rolls, and gets none added.
pub const ROLLING_POOL_SHARE: f64 = 0.1;

/// One forearm's roll: its pose slot, the axes and the rest flexion.
#[derive(Clone, Copy, Debug)]
struct Forearm {
    slot: usize,
    /// The upper arm's axis in the upper arm's frame (the forearm's offset).
    upper_axis: Unit<Vector3<f64>>,
    /// The forearm's axis in its own frame (the hand's offset).
    axis: Unit<Vector3<f64>>,
    rest_flexion_rad: f64,
    /// `±ROLL_PER_FLEXION`: supination on either side.
    gain: f64,
}

impl Forearm {
    fn flexion_rad(&self, q: &UnitQuaternion<f64>) -> f64 {
        self.upper_axis.angle(&(q * self.axis))
    }

    /// The angle of `delta`'s twist about the forearm's axis, radians in
    /// [0, π]; `delta` and `−delta` (the same rotation) give the same.
    fn twist_rad(&self, delta: &UnitQuaternion<f64>) -> f64 {
        let along = delta.imag().dot(&self.axis);
        2.0 * along.abs().atan2(delta.w.abs())
    }
}

/// The forearms' roll for one skeleton; see the module doc.
#[derive(Clone, Debug)]
pub struct ForearmRoll {
    forearms: Vec<Forearm>,
}

impl ForearmRoll {
    /// The roll of `skeleton`'s forearms, `per_flexion` radians per radian
    /// of flexion (0: none) beyond `rest` (the pool's rest pose). A side
    /// whose forearm or hand is missing, or whose bones have no length, does
    /// not roll.
    pub fn new(skeleton: &SkeletonSpec, rest: &Pose, per_flexion: f64) -> Self {
        let offset = |slot: usize| {
            let joint = skeleton.arm_bones[slot].1;
            Unit::try_new(Vector3::from(skeleton.joints[joint].offset), 1e-9)
        };
        let sides = [
            (ArmBone::LeftLowerArm, ArmBone::LeftHand, -1.0),
            (ArmBone::RightLowerArm, ArmBone::RightHand, 1.0),
        ];
        let forearms = sides
            .into_iter()
            .filter(|_| per_flexion != 0.0)
            .filter_map(|(forearm, hand, sign)| {
                let slot = skeleton.arm_slot(forearm)?;
                let upper_axis = offset(slot)?;
                let axis = offset(skeleton.arm_slot(hand)?)?;
                let mut side = Forearm {
                    slot,
                    upper_axis,
                    axis,
                    rest_flexion_rad: 0.0,
                    gain: sign * per_flexion,
                };
                side.rest_flexion_rad = side.flexion_rad(&rest[slot]);
                Some(side)
            })
            .collect();
        ForearmRoll { forearms }
    }

    /// The roll for `pool`'s motion: [`ROLL_PER_FLEXION`] if its forearms
    /// do not already roll ([`Self::pool_roll_share`] under
    /// [`ROLLING_POOL_SHARE`]: a synthetic corpus's), none for real motion
    /// capture, whose forearms turn as the person's did.
    pub fn for_pool(skeleton: &SkeletonSpec, pool: &UnitPool) -> Self {
        let mut roll = ForearmRoll::new(skeleton, pool.rest_pose(), ROLL_PER_FLEXION);
        if roll.pool_roll_share(pool) >= ROLLING_POOL_SHARE {
            roll.forearms.clear();
        }
        roll
    }

    /// Of the forearms' turning from frame to frame over `pool`'s units, the
    /// share that is roll about the forearm's own axis (0 for no forearm or
    /// no motion).
    pub fn pool_roll_share(&self, pool: &UnitPool) -> f64 {
        let (mut roll_rad, mut total_rad) = (0.0, 0.0);
        for f in &self.forearms {
            for unit in 0..pool.len() {
                for k in 1..pool.duration_frames(unit) {
                    let delta =
                        pool.pose(unit, k - 1)[f.slot].inverse() * pool.pose(unit, k)[f.slot];
                    roll_rad += f.twist_rad(&delta);
                    total_rad += delta.angle();
                }
            }
        }
        if total_rad > 0.0 {
            roll_rad / total_rad
        } else {
            0.0
        }
    }

    /// Whether any forearm rolls.
    pub fn is_on(&self) -> bool {
        !self.forearms.is_empty()
    }

    /// Rolls each forearm of `pose` by its flexion.
    pub fn apply(&self, pose: &mut Pose) {
        for f in &self.forearms {
            let q = &mut pose[f.slot];
            let roll_rad = f.gain * (f.flexion_rad(q) - f.rest_flexion_rad);
            *q *= UnitQuaternion::from_axis_angle(&f.axis, roll_rad);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::animation::identity_pose;
    use crate::model::Model;

    fn slot(model: &Model, bone: ArmBone) -> usize {
        model.skeleton.arm_slot(bone).unwrap()
    }

    fn forearm_axis(model: &Model, bone: ArmBone) -> Vector3<f64> {
        let hand = model.skeleton.arm_bones[slot(model, bone)].1;
        Vector3::from(model.skeleton.joints[hand].offset)
    }

    #[test]
    fn the_rest_pose_does_not_roll_and_a_flexed_elbow_rolls_by_its_flexion() {
        let model = Model::default_model().unwrap();
        let rest = identity_pose();
        let roll = ForearmRoll::new(&model.skeleton, &rest, ROLL_PER_FLEXION);
        let mut pose = rest;
        roll.apply(&mut pose);
        assert_eq!(pose, rest);

        let right = slot(&model, ArmBone::RightLowerArm);
        let upper = Vector3::from(model.skeleton.joints[model.skeleton.arm_bones[right].1].offset);
        let d = forearm_axis(&model, ArmBone::RightHand);
        // Flex the elbow by 50° about an axis across the arm.
        let hinge = Unit::new_normalize(upper.cross(&Vector3::new(0.3, 0.5, 0.8)));
        let flex = UnitQuaternion::from_axis_angle(&hinge, 50f64.to_radians());
        let mut pose = rest;
        pose[right] = flex;
        roll.apply(&mut pose);
        // The wrist is where the flexion put it ...
        assert!((pose[right] * d - flex * d).norm() < 1e-9 * d.norm());
        // ... and the forearm has turned by the flexion about its own axis.
        let extra = flex.inverse() * pose[right];
        let axis = extra.axis().unwrap();
        assert!((extra.angle() - 50f64.to_radians()).abs() < 1e-9);
        assert!((axis.dot(&d.normalize()) - 1.0).abs() < 1e-9);
        // The left forearm supinates the other way about its axis.
        let left = slot(&model, ArmBone::LeftLowerArm);
        let mut pose = rest;
        pose[left] = flex;
        roll.apply(&mut pose);
        let turned = (flex.inverse() * pose[left]).scaled_axis();
        let d_left = forearm_axis(&model, ArmBone::LeftHand).normalize();
        assert!(turned.dot(&d_left) < 0.0, "{turned:?}");
    }

    #[test]
    fn the_roll_is_relative_to_the_rest_pose_and_zero_gain_is_none() {
        let model = Model::default_model().unwrap();
        let pool = crate::animation::UnitPool::new(&model.pool, &model.skeleton, 8).unwrap();
        let pool_rest = *pool.rest_pose();
        let roll = ForearmRoll::new(&model.skeleton, &pool_rest, ROLL_PER_FLEXION);
        let mut pose = pool_rest;
        roll.apply(&mut pose);
        for (a, b) in pose.iter().zip(&pool_rest) {
            assert!(crate::animation::geodesic_rad(a, b) < 1e-9);
        }
        let none = ForearmRoll::new(&model.skeleton, &pool_rest, 0.0);
        let mut pose = identity_pose();
        pose[slot(&model, ArmBone::RightLowerArm)] =
            UnitQuaternion::from_euler_angles(0.4, 0.2, 0.9);
        let before = pose;
        none.apply(&mut pose);
        assert_eq!(pose, before);
    }

    #[test]
    fn a_pool_whose_forearms_already_roll_gets_no_roll_added() {
        let mut model = Model::default_model().unwrap();
        let pool = crate::animation::UnitPool::new(&model.pool, &model.skeleton, 64).unwrap();
        let probe = ForearmRoll::new(&model.skeleton, pool.rest_pose(), ROLL_PER_FLEXION);
        // The synthetic corpus's forearms only flex.
        assert!(probe.pool_roll_share(&pool) < 0.01);
        assert!(ForearmRoll::for_pool(&model.skeleton, &pool).is_on());
        // The same rotations as quaternions of alternating sign (as Euler
        // angles converted frame by frame can give) are the same motion.
        let mut flipped = model.clone();
        for segment in &mut flipped.pool {
            for frame in segment.rotations.iter_mut().skip(1).step_by(2) {
                for q in frame.iter_mut() {
                    *q = q.map(|c| -c);
                }
            }
        }
        let flipped = crate::animation::UnitPool::new(&flipped.pool, &model.skeleton, 64).unwrap();
        assert!(probe.pool_roll_share(&flipped) < 0.01);
        // Its units with the forearms turning about their own axis as they go,
        // as a person's do.
        for side in [ArmBone::LeftLowerArm, ArmBone::RightLowerArm] {
            let s = slot(&model, side);
            let hand = if side == ArmBone::LeftLowerArm {
                ArmBone::LeftHand
            } else {
                ArmBone::RightHand
            };
            let d = Unit::new_normalize(forearm_axis(&model, hand));
            for segment in &mut model.pool {
                for (k, frame) in segment.rotations.iter_mut().enumerate() {
                    let [x, y, z, w] = frame[s].map(f64::from);
                    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                    let rolled =
                        q * UnitQuaternion::from_axis_angle(&d, 0.6 * (0.2 * k as f64).sin());
                    let c = rolled.coords;
                    frame[s] = [c.x as f32, c.y as f32, c.z as f32, c.w as f32];
                }
            }
        }
        let rolling = crate::animation::UnitPool::new(&model.pool, &model.skeleton, 64).unwrap();
        assert!(probe.pool_roll_share(&rolling) > ROLLING_POOL_SHARE);
        assert!(!ForearmRoll::for_pool(&model.skeleton, &rolling).is_on());
    }
}
