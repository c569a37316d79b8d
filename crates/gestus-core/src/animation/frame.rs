//! The output frame, as the server sends it (message `frame` of the wire
//! protocol, `proto/stream-v1.md`): sequence number, audio time, gesture class, and per arm
//! bone its local rotation as a quaternion and as Euler angles in the BVH
//! joint's channel order. Not a stage (no delay).
//!
//! A [`Frame`] is built once per session from the skeleton ([`Frame::new`]
//! allocates the bone list and joint names) and refilled in place each frame
//! ([`Frame::fill`], no allocation). Serialising allocates; that is the
//! shell's job.
//!
//! JSON (serde `Serialize`):
//! `{"type":"frame","seq":17,"t":0.45,"class":3,
//!   "bones":{"leftUpperArm":[x,y,z,w],…},"euler":{"LeftArm":[a,b,c],…}}`
//! — `bones` maps the VRM humanoid name to the local quaternion
//! `[x, y, z, w]` (w ≥ 0), `euler` maps the BVH joint name to its three
//! rotation channels in degrees, in the joint's channel order. Euler angles
//! are unwrapped against the previous frame's (no 360° jumps), so a stream of
//! frames writes a clean BVH.

use nalgebra::{Quaternion, UnitQuaternion};
use serde::ser::{Serialize, SerializeMap, Serializer};

use super::error::AnimationError;
use super::pose::Pose;
use crate::clock::{frame_centre_s, shown_s};
use crate::mocap::{Channel, EulerOrder};
use crate::model::SkeletonSpec;

/// One arm bone of a [`Frame`].
#[derive(Clone, Debug, PartialEq)]
pub struct BonePose {
    /// VRM humanoid bone name (`leftUpperArm`, …).
    pub vrm_name: &'static str,
    /// The BVH joint's name.
    pub joint: String,
    /// The joint's rotation channel order.
    pub euler_order: EulerOrder,
    /// Local rotation `[x, y, z, w]`, w ≥ 0.
    pub rotation_xyzw: [f32; 4],
    /// The rotation channels' values, degrees, in `euler_order`.
    pub euler_deg: [f32; 3],
    /// The last Euler angles in radians (f64), to unwrap the next against.
    near_rad: [f64; 3],
}

/// A frame's `[x, y, z, w]` rotation as the `f64` quaternion it was made from.
pub fn quaternion_from_xyzw(xyzw: [f32; 4]) -> UnitQuaternion<f64> {
    let [x, y, z, w] = xyzw.map(f64::from);
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

impl BonePose {
    /// The bone's local rotation ([`BonePose::rotation_xyzw`]) in `f64`.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        quaternion_from_xyzw(self.rotation_xyzw)
    }
}

/// One output frame; see the module doc.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Frame index on the 40 fps clock.
    pub seq: u64,
    /// Audio time of the frame's centre, seconds.
    pub t_s: f64,
    /// The gesture class being played.
    pub class: usize,
    /// In [`SkeletonSpec::arm_bones`] order.
    pub bones: Vec<BonePose>,
}

impl Frame {
    /// A frame for `skeleton`'s arm bones at the identity, frame 0.
    pub fn new(skeleton: &SkeletonSpec) -> Result<Self, AnimationError> {
        let bones = skeleton
            .arm_bones
            .iter()
            .enumerate()
            .map(|(b, &(bone, j))| {
                let joint = skeleton.joints.get(j).ok_or(AnimationError::BadJoint {
                    bone: b,
                    joint: j,
                    joints: skeleton.joints.len(),
                })?;
                let axes: Vec<_> = joint
                    .channels
                    .iter()
                    .filter_map(|c| match Channel::parse(c) {
                        Some(Channel::Rotation(a)) => Some(a),
                        _ => None,
                    })
                    .collect();
                let euler_order = match axes.as_slice() {
                    &[a, b, c] => EulerOrder::new([a, b, c]),
                    _ => None,
                }
                .ok_or_else(|| AnimationError::NoRotationChannels {
                    joint: joint.name.clone(),
                })?;
                Ok(BonePose {
                    vrm_name: bone.vrm_name(),
                    joint: joint.name.clone(),
                    euler_order,
                    rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                    euler_deg: [0.0; 3],
                    near_rad: [0.0; 3],
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Frame {
            seq: 0,
            t_s: frame_centre_s(0),
            class: 0,
            bones,
        })
    }

    /// Refills the frame in place for frame `seq` playing `class`, from
    /// `pose` (one rotation per bone, in order). No allocation.
    pub fn fill(&mut self, seq: u64, class: usize, pose: &Pose) {
        self.seq = seq;
        self.t_s = frame_centre_s(seq);
        self.class = class;
        for (bone, q) in self.bones.iter_mut().zip(pose) {
            let c = q.coords;
            let s = if c.w < 0.0 { -1.0 } else { 1.0 };
            bone.rotation_xyzw = [c.x, c.y, c.z, c.w].map(|v| (s * v) as f32);
            bone.near_rad = bone.euler_order.from_quaternion_near(q, bone.near_rad);
            bone.euler_deg = bone.near_rad.map(|a| a.to_degrees() as f32);
        }
    }

    /// Takes `source`'s sequence number, time, class and bone values, for a
    /// frame on the same skeleton (the `model` retargeting profile): a copy
    /// bit for bit, unlike refilling from its `f32` quaternions. Bones are
    /// paired in order. No allocation.
    pub fn copy_pose_from(&mut self, source: &Frame) {
        self.seq = source.seq;
        self.t_s = source.t_s;
        self.class = source.class;
        for (to, from) in self.bones.iter_mut().zip(&source.bones) {
            to.rotation_xyzw = from.rotation_xyzw;
            to.euler_deg = from.euler_deg;
            to.near_rad = from.near_rad;
        }
    }
}

/// The bones as the `bones` map (`euler: false`) or the `euler` map.
struct BoneMap<'a> {
    bones: &'a [BonePose],
    euler: bool,
}

impl Serialize for BoneMap<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.bones.len()))?;
        for b in self.bones {
            if self.euler {
                map.serialize_entry(&b.joint, &b.euler_deg)?;
            } else {
                map.serialize_entry(b.vrm_name, &b.rotation_xyzw)?;
            }
        }
        map.end()
    }
}

impl Serialize for Frame {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(6))?;
        map.serialize_entry("type", "frame")?;
        map.serialize_entry("seq", &self.seq)?;
        map.serialize_entry("t", &shown_s(self.t_s))?;
        map.serialize_entry("class", &self.class)?;
        let bones = &self.bones;
        map.serialize_entry(
            "bones",
            &BoneMap {
                bones,
                euler: false,
            },
        )?;
        map.serialize_entry("euler", &BoneMap { bones, euler: true })?;
        map.end()
    }
}
