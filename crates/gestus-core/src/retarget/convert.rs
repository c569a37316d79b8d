//! The conversion: the model's local arm rotations (a [`Pose`] in the
//! model's [`SkeletonSpec::arm_bones`] order) → the target profile's local
//! arm rotations (a [`Pose`] in the target's order), such that every arm
//! bone points the same way relative to the chest in both skeletons. Delay:
//! 0 frames (frame by frame, no state but the output frame's Euler unwrap).
//!
//! [`Retargeter::new`] does all the geometry once per session; a frame then
//! costs two quaternion products per bone and allocates nothing.
//!
//! The maths. Both skeletons are BVH-like: at rest every joint's frame is
//! parallel to its skeleton's world frame, and the torso, shoulders
//! (clavicles) and any twist joints between arm bones stay at rest, so an
//! arm bone's world rotation is the product of the arm bones' local
//! rotations above and including it. In model coordinates, with `W` a
//! bone's world rotation and `d` its rest direction (joint → child joint):
//! - the model's bone points `W_m · d_m`;
//! - the target's bone, brought into model coordinates by `B⁻¹` (below),
//!   rests along `d_t`; `S` is the shortest-arc rotation taking `d_t` to
//!   `d_m`. Then `W_t = W_m · S` points the target's bone along the model's.
//!   Shortest arc means no twist of its own: for a model with straight arms
//!   hanging down and a T-pose target, `S` is the same 90° turn about the
//!   forward axis for a side's three bones, so the forearm's twist about its
//!   own axis follows the model's. Where `d_t = −d_m` (no shortest arc) `S`
//!   is the half turn about the model's forward axis (about up if the bone
//!   points forward).
//! - Local rotations: `L_b = W_t(parent)⁻¹ W_t(b) = S_p⁻¹ · q_b · S_b`, with
//!   `S_p` the identity for the upper arm (the target's shoulder is at rest).
//! - Axes and handedness: `B = T · M⁻¹` takes model coordinates to target
//!   coordinates, `M` the model's (left, up, forward) derived from its
//!   skeleton (up from `up_axis`, left from the left upper arm's rest
//!   position minus the right's, forward = left × up, as BVH is
//!   right-handed) and `T` the profile's basis. A rotation in target
//!   coordinates is `B · R · B⁻¹`. For a left-handed target `B` is a
//!   reflection (det −1), but `B R B⁻¹ = (−B) R (−B)⁻¹` and `−B` is a proper
//!   rotation, so the change is one quaternion conjugation `Q · R · Q⁻¹`
//!   whatever the handedness (for Unity's x mirror, `Q` is the half turn
//!   about z: `(x, y, z, w) → (−x, −y, z, w)`).
//!
//! So per bone `L_b = (Q · S_p⁻¹) · q_b · (S_b · Q⁻¹)`, the two brackets
//! precomputed. A model bone the model lacks (hands are optional) counts as
//! at rest, and its rest direction is its parent's, so the target's hand
//! then stays straight along the forearm.
//!
//! For the `model` profile the target is the model's own skeleton and
//! [`Retargeter::retarget_frame`] copies the frame, bit for bit.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::error::RetargetError;
use super::profile::Profile;
use crate::animation::{identity_pose, Frame, Pose};
use crate::mocap::ArmBone;
use crate::model::SkeletonSpec;

/// Below this length (in any unit) a bone or the shoulders' span is treated
/// as missing: no direction can be taken from it.
const MIN_LENGTH: f64 = 1e-9;

/// One target arm bone's conversion.
#[derive(Clone, Debug)]
struct BoneMap {
    /// The bone's slot in the model's pose, if the model has it.
    model_slot: Option<usize>,
    /// `Q · S_parent⁻¹`.
    pre: UnitQuaternion<f64>,
    /// `S · Q⁻¹`.
    post: UnitQuaternion<f64>,
}

/// Model pose → target pose for one profile; see the module doc. Built once
/// per session, then used frame by frame.
#[derive(Clone, Debug)]
pub struct Retargeter {
    profile: Profile,
    target: SkeletonSpec,
    /// In the target's arm-bone order.
    bones: Vec<BoneMap>,
}

impl Retargeter {
    /// The conversion from `model`'s skeleton to `profile`'s.
    pub fn new(model: &SkeletonSpec, profile: Profile) -> Result<Self, RetargetError> {
        let Some(conventions) = profile.conventions() else {
            return Ok(Retargeter {
                profile,
                target: model.clone(),
                bones: (0..model.arm_bones.len())
                    .map(|slot| BoneMap {
                        model_slot: Some(slot),
                        pre: UnitQuaternion::identity(),
                        post: UnitQuaternion::identity(),
                    })
                    .collect(),
            });
        };
        model.to_skeleton()?;
        let target = conventions.skeleton();
        let model_rest = RestGeometry::new(model)?;
        let target_rest = RestGeometry::new(&target)?;
        // B = T · M⁻¹; target directions into model coordinates by B⁻¹.
        let b = conventions.basis_matrix() * model_rest.basis.transpose();
        let b_inv = model_rest.basis * conventions.basis_matrix().transpose();
        let q = proper_rotation(&b);
        let half_turn_axes = [
            model_rest.basis.column(2).into(),
            model_rest.basis.column(1).into(),
        ];
        let mut s = [UnitQuaternion::identity(); ArmBone::ALL.len()];
        for (i, bone) in ArmBone::ALL.into_iter().enumerate() {
            let d_m = model_rest.direction(bone);
            let d_t = b_inv * target_rest.direction(bone);
            s[i] = shortest_arc(&d_t, &d_m, &half_turn_axes);
        }
        let bones = target
            .arm_bones
            .iter()
            .map(|&(bone, _)| {
                let i = bone.index();
                let s_parent = bone
                    .chain_parent()
                    .map_or(UnitQuaternion::identity(), |p| s[p.index()]);
                BoneMap {
                    model_slot: model.arm_slot(bone),
                    pre: q * s_parent.inverse(),
                    post: s[i] * q.inverse(),
                }
            })
            .collect();
        Ok(Retargeter {
            profile,
            target,
            bones,
        })
    }

    /// The profile converted to.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    /// The target skeleton: joint names, offsets in the target's axes and
    /// units, arm bones in its output order.
    pub fn target(&self) -> &SkeletonSpec {
        &self.target
    }

    /// A frame on the target skeleton, to refill with
    /// [`retarget_frame`](Self::retarget_frame).
    pub fn frame(&self) -> Result<Frame, RetargetError> {
        Ok(Frame::new(&self.target)?)
    }

    /// The target's local arm rotations for the model's `model_pose`, into
    /// `out` (slots past the target's bones are left alone). No allocation.
    pub fn convert_into(&self, model_pose: &Pose, out: &mut Pose) {
        for (o, m) in out.iter_mut().zip(&self.bones) {
            let q = m
                .model_slot
                .map_or(UnitQuaternion::identity(), |k| model_pose[k]);
            *o = m.pre * q * m.post;
        }
    }

    /// `target` (from [`frame`](Self::frame)) refilled for the model's frame
    /// `model`: same sequence number, time and class, the bones converted.
    /// No allocation.
    pub fn retarget_frame(&self, model: &Frame, target: &mut Frame) {
        if self.profile == Profile::Model {
            target.copy_pose_from(model);
            return;
        }
        let mut model_pose = identity_pose();
        for (q, bone) in model_pose.iter_mut().zip(&model.bones) {
            *q = bone.rotation();
        }
        let mut pose = identity_pose();
        self.convert_into(&model_pose, &mut pose);
        target.fill(model.seq, model.class, &pose);
    }
}

/// A skeleton's rest layout, in its own coordinates.
struct RestGeometry {
    /// The character's (left, up, forward) as columns.
    basis: Matrix3<f64>,
    /// Each arm bone's rest direction (unit), in [`ArmBone::ALL`] order.
    directions: [Vector3<f64>; 6],
}

impl RestGeometry {
    fn new(spec: &SkeletonSpec) -> Result<Self, RetargetError> {
        let mut position: Vec<Vector3<f64>> = Vec::with_capacity(spec.joints.len());
        for j in &spec.joints {
            let offset = Vector3::from(j.offset);
            // Parents precede children (checked by `to_skeleton`).
            position.push(j.parent.map_or(offset, |p| position[p] + offset));
        }
        let joint_of = |bone: ArmBone| spec.arm_bones.iter().find(|b| b.0 == bone).map(|b| b.1);
        // A joint's first child joint, else its first end site: where a bone
        // without a mapped child points.
        let tip = |j: usize| {
            spec.joints
                .iter()
                .position(|c| c.parent == Some(j))
                .map(|c| position[c])
                .or_else(|| {
                    spec.end_sites
                        .iter()
                        .find(|e| e.parent == j)
                        .map(|e| position[j] + Vector3::from(e.offset))
                })
        };
        let up = match spec.up_axis.as_str() {
            "z" => Vector3::z(),
            _ => Vector3::y(),
        };
        let upper = |bone| joint_of(bone).map(|j| position[j]);
        let span = match (upper(ArmBone::LeftUpperArm), upper(ArmBone::RightUpperArm)) {
            (Some(l), Some(r)) => l - r,
            _ => Vector3::zeros(),
        };
        let left = span - up * span.dot(&up);
        if left.norm() < MIN_LENGTH {
            return Err(RetargetError::NoShoulderSpan);
        }
        let left = left.normalize();
        let basis = Matrix3::from_columns(&[left, up, left.cross(&up)]);
        let mut directions = [Vector3::zeros(); 6];
        for (i, bone) in ArmBone::ALL.into_iter().enumerate() {
            let own = joint_of(bone).and_then(|j| {
                let child = ArmBone::ALL
                    .into_iter()
                    .find(|&c| c.chain_parent() == Some(bone))
                    .and_then(joint_of)
                    .map(|c| position[c])
                    .or_else(|| tip(j));
                child
                    .map(|c| c - position[j])
                    .filter(|d| d.norm() >= MIN_LENGTH)
            });
            directions[i] = match (own, bone.chain_parent()) {
                (Some(d), _) => d.normalize(),
                (None, Some(p)) => directions[p.index()],
                (None, None) => {
                    return Err(RetargetError::NoBoneDirection {
                        bone: bone.vrm_name(),
                    })
                }
            };
        }
        Ok(RestGeometry { basis, directions })
    }

    fn direction(&self, bone: ArmBone) -> Vector3<f64> {
        self.directions[bone.index()]
    }
}

/// The rotation `Q` with `Q R Q⁻¹ = B R B⁻¹` for every rotation `R`: `B`
/// itself if proper, else `−B` (see the module doc). `B` is orthogonal.
fn proper_rotation(b: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let proper = if b.determinant() < 0.0 { -b } else { *b };
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(proper))
}

/// The shortest-arc rotation taking unit `from` to unit `to`; for opposite
/// vectors, the half turn about whichever of `axes` is further from them.
fn shortest_arc(
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    axes: &[Vector3<f64>; 2],
) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(|| {
        // The axes are orthonormal, so one of them is at least 45° off `from`.
        let [a, b] = axes.map(|a| a - from * a.dot(from));
        let axis = if a.norm() >= b.norm() { a } else { b };
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), std::f64::consts::PI)
    })
}
