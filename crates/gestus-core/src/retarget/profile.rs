//! The retargeting profiles: which skeleton a client's character has and the
//! conventions of its engine. A [`Profile`] is parsed from its name (any
//! case) and gives a [`Conventions`] (bone names, axes, handedness, units)
//! and the target's skeleton as a [`SkeletonSpec`], the same type the model
//! stores, so that [`crate::animation::Frame`] and the BVH writer take it
//! unchanged. Not a stage: built once per session (no delay).
//!
//! Choices:
//! - Every target but `model` is one body, laid out once in a canonical
//!   frame (x = the character's left, y = up, z = the direction it faces,
//!   metres) and mapped into each engine's axes and units by
//!   [`Conventions::basis`] (canonical → target coordinates, columns left,
//!   up, forward) and [`Conventions::units_per_m`]. Its proportions are an
//!   adult's (hips 1 m up, upper arm 28 cm, forearm 25 cm); only the bone
//!   *directions* matter to the rotations, the lengths only to a written
//!   BVH.
//! - The rest pose is a T-pose (arms along ±left, palms down) with every
//!   joint's rest local rotation the identity, so that a joint's frame is
//!   parallel to the target's world frame at rest. That is exactly VRM's
//!   normalised humanoid (three-vrm's `getNormalizedBoneNode`), Unity's
//!   T-pose convention and a Mixamo BVH; for the UE5 mannequin, whose own
//!   bone frames are rotated (its x axis runs along each bone), it is an
//!   assumption, written down in `docs/retargeting.md`.
//! - Only the arms are animated; the torso, head and legs are there so a
//!   written BVH shows a body, and stay at rest.
//! - `ue5` gives rotations in the actor's frame, +X forward; the
//!   mannequin's mesh asset itself faces +Y and the Character blueprint turns
//!   it by −90° yaw.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Matrix3, Vector3};

use crate::mocap::ArmBone;
use crate::model::{EndSiteSpec, JointSpec, SkeletonSpec};

/// A target skeleton and its conventions; see the module doc.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Profile {
    /// The model's own BVH skeleton: today's output, unchanged.
    Model,
    /// VRM 1.0 humanoid, three-vrm's normalised bones: right-handed, Y up,
    /// facing +Z, metres.
    Vrm,
    /// VRM 0.x: the same names, facing −Z.
    Vrm0,
    /// Unity `HumanBodyBones`: left-handed, Y up, facing +Z, metres.
    Unity,
    /// Mixamo (`mixamorig:` names): right-handed, Y up, facing +Z, cm.
    Mixamo,
    /// The UE5 mannequin's names: left-handed, Z up, facing +X, cm.
    Ue5,
}

/// A profile name that is none of [`Profile::ALL`].
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum ProfileError {
    #[error("unknown skeleton profile `{name}`; the profiles are {}", Profile::names().join(", "))]
    Unknown { name: String },
}

impl Profile {
    /// Every profile, in the order the docs list them.
    pub const ALL: [Profile; 6] = [
        Profile::Model,
        Profile::Vrm,
        Profile::Vrm0,
        Profile::Unity,
        Profile::Mixamo,
        Profile::Ue5,
    ];

    /// The profile's name, as parsed and as the docs spell it.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Model => "model",
            Profile::Vrm => "vrm",
            Profile::Vrm0 => "vrm0",
            Profile::Unity => "unity",
            Profile::Mixamo => "mixamo",
            Profile::Ue5 => "ue5",
        }
    }

    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|p| p.name()).collect()
    }

    /// The conventions of a target other than `model` (whose skeleton is the
    /// model's own, with no conventions of its own to state).
    pub fn conventions(self) -> Option<&'static Conventions> {
        match self {
            Profile::Model => None,
            Profile::Vrm => Some(&VRM),
            Profile::Vrm0 => Some(&VRM0),
            Profile::Unity => Some(&UNITY),
            Profile::Mixamo => Some(&MIXAMO),
            Profile::Ue5 => Some(&UE5),
        }
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Profile {
    type Err = ProfileError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let trimmed = s.trim();
        Self::ALL
            .into_iter()
            .find(|p| p.name().eq_ignore_ascii_case(trimmed))
            .ok_or_else(|| ProfileError::Unknown {
                name: s.to_string(),
            })
    }
}

/// A side's joint names, shoulder (clavicle) to foot.
#[derive(Debug)]
pub struct SideNames {
    pub shoulder: &'static str,
    pub upper_arm: &'static str,
    pub lower_arm: &'static str,
    pub hand: &'static str,
    pub upper_leg: &'static str,
    pub lower_leg: &'static str,
    pub foot: &'static str,
}

/// One engine's skeleton and axes; see the module doc.
#[derive(Debug)]
pub struct Conventions {
    pub profile: Profile,
    pub hips: &'static str,
    /// Hips to neck, bottom first; the last is the shoulders' parent (the
    /// chest joint the arm directions are relative to). The canonical
    /// spine's length is shared evenly.
    pub spine: &'static [&'static str],
    /// Neck to head, bottom first.
    pub neck: &'static [&'static str],
    pub head: &'static str,
    pub left: SideNames,
    pub right: SideNames,
    /// Canonical → target coordinates: the columns are the character's left,
    /// up and forward in the target's axes. Its determinant is −1 for a
    /// left-handed target.
    pub basis: [[f64; 3]; 3],
    /// Target length units per metre (1 for m, 100 for cm).
    pub units_per_m: f64,
    /// `"m"` or `"cm"`.
    pub units: &'static str,
    /// `"y"` or `"z"`.
    pub up_axis: &'static str,
}

/// The canonical body, metres, x = left, y = up, z = forward: each joint's
/// offset from its parent, and the end sites'.
mod body {
    pub const HIPS_HEIGHT_M: f64 = 1.0;
    /// Hips to the base of the neck.
    pub const SPINE_M: f64 = 0.45;
    pub const NECK_M: f64 = 0.1;
    pub const HEAD_TOP_M: f64 = 0.2;
    /// The shoulder (clavicle) joint, from the last spine joint.
    pub const SHOULDER: [f64; 3] = [0.03, 0.0, 0.0];
    /// The upper-arm joint, from the shoulder joint.
    pub const UPPER_ARM: [f64; 3] = [0.15, 0.0, 0.0];
    pub const UPPER_ARM_M: f64 = 0.28;
    pub const FOREARM_M: f64 = 0.25;
    pub const HAND_M: f64 = 0.08;
    pub const UPPER_LEG: [f64; 3] = [0.09, -0.05, 0.0];
    pub const THIGH_M: f64 = 0.45;
    pub const SHIN_M: f64 = 0.42;
    pub const FOOT: [f64; 3] = [0.0, -0.06, 0.14];
}

/// Each joint's rotation channels: `Z X Y`, the usual BVH order (any order
/// carries any rotation; this one is the Mixamo and CMU exporters').
const ROTATION_CHANNELS: [&str; 3] = ["Zrotation", "Xrotation", "Yrotation"];

impl Conventions {
    /// The basis as a matrix (canonical → target coordinates).
    pub fn basis_matrix(&self) -> Matrix3<f64> {
        let [l, u, f] = self.basis;
        Matrix3::from_columns(&[Vector3::from(l), Vector3::from(u), Vector3::from(f)])
    }

    /// Whether the target's axes are left-handed (Unity, Unreal).
    pub fn left_handed(&self) -> bool {
        self.basis_matrix().determinant() < 0.0
    }

    /// The character's left, up and forward in the target's axes.
    pub fn left(&self) -> Vector3<f64> {
        Vector3::from(self.basis[0])
    }

    pub fn up(&self) -> Vector3<f64> {
        Vector3::from(self.basis[1])
    }

    pub fn forward(&self) -> Vector3<f64> {
        Vector3::from(self.basis[2])
    }

    /// The target skeleton: the canonical body in the target's names, axes
    /// and units, T-pose at rest, all six arm bones.
    pub fn skeleton(&self) -> SkeletonSpec {
        let to_target = |canonical: [f64; 3]| -> [f64; 3] {
            (self.basis_matrix() * Vector3::from(canonical) * self.units_per_m).into()
        };
        let mut joints: Vec<JointSpec> = Vec::new();
        let mut end_sites = Vec::new();
        let mut arm_bones = Vec::new();
        let add =
            |joints: &mut Vec<JointSpec>, name: &str, parent: Option<usize>, offset: [f64; 3]| {
                let mut channels: Vec<String> = Vec::new();
                if parent.is_none() {
                    channels.extend(["Xposition", "Yposition", "Zposition"].map(String::from));
                }
                channels.extend(ROTATION_CHANNELS.map(String::from));
                joints.push(JointSpec {
                    name: name.to_string(),
                    parent,
                    offset: to_target(offset),
                    channels,
                });
                joints.len() - 1
            };
        let hips = add(
            &mut joints,
            self.hips,
            None,
            [0.0, body::HIPS_HEIGHT_M, 0.0],
        );
        let mut chest = hips;
        let spine_step_m = body::SPINE_M / self.spine.len() as f64;
        for name in self.spine {
            chest = add(&mut joints, name, Some(chest), [0.0, spine_step_m, 0.0]);
        }
        let mut neck = chest;
        let neck_step_m = body::NECK_M / self.neck.len() as f64;
        for name in self.neck {
            neck = add(&mut joints, name, Some(neck), [0.0, neck_step_m, 0.0]);
        }
        let head = add(&mut joints, self.head, Some(neck), [0.0, neck_step_m, 0.0]);
        end_sites.push(EndSiteSpec {
            parent: head,
            offset: to_target([0.0, body::HEAD_TOP_M, 0.0]),
        });
        let sides = [
            (
                &self.left,
                1.0,
                [
                    ArmBone::LeftUpperArm,
                    ArmBone::LeftLowerArm,
                    ArmBone::LeftHand,
                ],
            ),
            (
                &self.right,
                -1.0,
                [
                    ArmBone::RightUpperArm,
                    ArmBone::RightLowerArm,
                    ArmBone::RightHand,
                ],
            ),
        ];
        let mirror = |v: [f64; 3], sign: f64| [v[0] * sign, v[1], v[2]];
        for (names, sign, [upper, lower, hand]) in &sides {
            let shoulder = add(
                &mut joints,
                names.shoulder,
                Some(chest),
                mirror(body::SHOULDER, *sign),
            );
            let u = add(
                &mut joints,
                names.upper_arm,
                Some(shoulder),
                mirror(body::UPPER_ARM, *sign),
            );
            let l = add(
                &mut joints,
                names.lower_arm,
                Some(u),
                [sign * body::UPPER_ARM_M, 0.0, 0.0],
            );
            let h = add(
                &mut joints,
                names.hand,
                Some(l),
                [sign * body::FOREARM_M, 0.0, 0.0],
            );
            end_sites.push(EndSiteSpec {
                parent: h,
                offset: to_target([sign * body::HAND_M, 0.0, 0.0]),
            });
            arm_bones.extend([(*upper, u), (*lower, l), (*hand, h)]);
        }
        for (names, sign, _) in &sides {
            let up = add(
                &mut joints,
                names.upper_leg,
                Some(hips),
                mirror(body::UPPER_LEG, *sign),
            );
            let low = add(
                &mut joints,
                names.lower_leg,
                Some(up),
                [0.0, -body::THIGH_M, 0.0],
            );
            let foot = add(
                &mut joints,
                names.foot,
                Some(low),
                [0.0, -body::SHIN_M, 0.0],
            );
            end_sites.push(EndSiteSpec {
                parent: foot,
                offset: to_target(mirror(body::FOOT, *sign)),
            });
        }
        // Arm bones in `ArmBone::ALL` order, as the model's are.
        arm_bones.sort_by_key(|&(b, _)| b.index());
        SkeletonSpec {
            joints,
            end_sites,
            arm_bones,
            units: self.units.to_string(),
            up_axis: self.up_axis.to_string(),
        }
    }
}

/// VRM 1.0 humanoid names (the required bones and `chest`, `upperChest`,
/// the shoulders).
const VRM_LEFT: SideNames = SideNames {
    shoulder: "leftShoulder",
    upper_arm: "leftUpperArm",
    lower_arm: "leftLowerArm",
    hand: "leftHand",
    upper_leg: "leftUpperLeg",
    lower_leg: "leftLowerLeg",
    foot: "leftFoot",
};
const VRM_RIGHT: SideNames = SideNames {
    shoulder: "rightShoulder",
    upper_arm: "rightUpperArm",
    lower_arm: "rightLowerArm",
    hand: "rightHand",
    upper_leg: "rightUpperLeg",
    lower_leg: "rightLowerLeg",
    foot: "rightFoot",
};
const VRM_SPINE: &[&str] = &["spine", "chest", "upperChest"];

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

static VRM: Conventions = Conventions {
    profile: Profile::Vrm,
    hips: "hips",
    spine: VRM_SPINE,
    neck: &["neck"],
    head: "head",
    left: VRM_LEFT,
    right: VRM_RIGHT,
    // glTF: right-handed, +Y up; VRM 1.0 faces +Z, so its left is +X.
    basis: IDENTITY,
    units_per_m: 1.0,
    units: "m",
    up_axis: "y",
};

static VRM0: Conventions = Conventions {
    profile: Profile::Vrm0,
    hips: "hips",
    spine: VRM_SPINE,
    neck: &["neck"],
    head: "head",
    left: VRM_LEFT,
    right: VRM_RIGHT,
    // VRM 0.x faces −Z (three-vrm's `rotateVRM0` turns it 180° about Y), so
    // its left is −X.
    basis: [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
    units_per_m: 1.0,
    units: "m",
    up_axis: "y",
};

static UNITY: Conventions = Conventions {
    profile: Profile::Unity,
    hips: "Hips",
    spine: &["Spine", "Chest", "UpperChest"],
    neck: &["Neck"],
    head: "Head",
    left: SideNames {
        shoulder: "LeftShoulder",
        upper_arm: "LeftUpperArm",
        lower_arm: "LeftLowerArm",
        hand: "LeftHand",
        upper_leg: "LeftUpperLeg",
        lower_leg: "LeftLowerLeg",
        foot: "LeftFoot",
    },
    right: SideNames {
        shoulder: "RightShoulder",
        upper_arm: "RightUpperArm",
        lower_arm: "RightLowerArm",
        hand: "RightHand",
        upper_leg: "RightUpperLeg",
        lower_leg: "RightLowerLeg",
        foot: "RightFoot",
    },
    // Left-handed, +Y up, +X right: a character facing +Z has its left at −X.
    basis: [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    units_per_m: 1.0,
    units: "m",
    up_axis: "y",
};

static MIXAMO: Conventions = Conventions {
    profile: Profile::Mixamo,
    hips: "mixamorig:Hips",
    spine: &["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"],
    neck: &["mixamorig:Neck"],
    head: "mixamorig:Head",
    left: SideNames {
        shoulder: "mixamorig:LeftShoulder",
        upper_arm: "mixamorig:LeftArm",
        lower_arm: "mixamorig:LeftForeArm",
        hand: "mixamorig:LeftHand",
        upper_leg: "mixamorig:LeftUpLeg",
        lower_leg: "mixamorig:LeftLeg",
        foot: "mixamorig:LeftFoot",
    },
    right: SideNames {
        shoulder: "mixamorig:RightShoulder",
        upper_arm: "mixamorig:RightArm",
        lower_arm: "mixamorig:RightForeArm",
        hand: "mixamorig:RightHand",
        upper_leg: "mixamorig:RightUpLeg",
        lower_leg: "mixamorig:RightLeg",
        foot: "mixamorig:RightFoot",
    },
    // Right-handed, +Y up, facing +Z: left is +X.
    basis: IDENTITY,
    units_per_m: 100.0,
    units: "cm",
    up_axis: "y",
};

static UE5: Conventions = Conventions {
    profile: Profile::Ue5,
    hips: "pelvis",
    spine: &["spine_01", "spine_02", "spine_03", "spine_04", "spine_05"],
    neck: &["neck_01", "neck_02"],
    head: "head",
    left: SideNames {
        shoulder: "clavicle_l",
        upper_arm: "upperarm_l",
        lower_arm: "lowerarm_l",
        hand: "hand_l",
        upper_leg: "thigh_l",
        lower_leg: "calf_l",
        foot: "foot_l",
    },
    right: SideNames {
        shoulder: "clavicle_r",
        upper_arm: "upperarm_r",
        lower_arm: "lowerarm_r",
        hand: "hand_r",
        upper_leg: "thigh_r",
        lower_leg: "calf_r",
        foot: "foot_r",
    },
    // Left-handed, +Z up, +X forward, +Y right: left is −Y.
    basis: [[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
    units_per_m: 100.0,
    units: "cm",
    up_axis: "z",
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_in_any_case_and_unknown_ones_list_the_valid() {
        for p in Profile::ALL {
            assert_eq!(p.name().parse::<Profile>(), Ok(p));
            assert_eq!(p.name().to_uppercase().parse::<Profile>(), Ok(p));
        }
        assert_eq!(" VRM0 ".parse::<Profile>(), Ok(Profile::Vrm0));
        let err = "vrm2".parse::<Profile>().unwrap_err().to_string();
        assert_eq!(
            err,
            "unknown skeleton profile `vrm2`; the profiles are model, vrm, vrm0, unity, mixamo, ue5"
        );
    }

    #[test]
    fn handedness_is_in_the_basis_determinant() {
        for p in Profile::ALL {
            let Some(c) = p.conventions() else { continue };
            assert_eq!(c.profile, p);
            let det = c.basis_matrix().determinant();
            let left_handed = matches!(p, Profile::Unity | Profile::Ue5);
            assert_eq!(det, if left_handed { -1.0 } else { 1.0 }, "{p}");
            let spec = c.skeleton();
            spec.to_skeleton().expect("a valid target skeleton");
            assert_eq!(spec.arm_bones.len(), 6);
            assert!(spec.arm_bones.iter().map(|b| b.0).eq(ArmBone::ALL));
        }
    }
}
