//! Which joints of a skeleton are the arms: a [`JointMap`] names the left and
//! right upper arm (shoulder joint), forearm (elbow joint) and, optionally,
//! hand (wrist joint). The paper's gesture features are the angles of "arms
//! and fore-arms" (§3.1); the hands are kept so output can carry wrists.
//! Not a streaming stage (no delay).
//!
//! A map is detected from joint names (GENEA/Trinity/BEAT/ZEGGS and Mixamo
//! `RightArm`, CMU `rhumerus`, VRM `rightUpperArm` (and Unity's
//! `RightUpperArm`, the same name in another case), SMPL-X `right_shoulder`,
//! the Unreal mannequin's `upperarm_r`)
//! or given explicitly by a [`JointMapSpec`] (the corpus manifest's
//! `[joint_map]`). Each bone also carries its VRM humanoid name, the key of
//! the wire protocol's `bones`.
//!
//! Choices: names match ignoring ASCII case and any namespace prefix before a
//! `:` (`mixamorig:RightArm`, `mixamorig1:RightArm`, `Char1:RightArm`), but
//! not ignoring `_`, so SMPL-X `right_shoulder` (upper arm) never matches a
//! GENEA `RightShoulder` (clavicle). For CMU, `rwrist` is preferred to `rhand`
//! as the hand joint: in ASF-derived files `rwrist` sits at the wrist.
//! A map is accepted only if each forearm descends from its upper arm and
//! each hand from its forearm.

use super::bvh::Skeleton;
use serde::{Deserialize, Serialize};

/// An arm bone, named as in the VRM humanoid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ArmBone {
    LeftUpperArm,
    LeftLowerArm,
    LeftHand,
    RightUpperArm,
    RightLowerArm,
    RightHand,
}

impl ArmBone {
    /// All six, left then right, shoulder to hand.
    pub const ALL: [ArmBone; 6] = [
        ArmBone::LeftUpperArm,
        ArmBone::LeftLowerArm,
        ArmBone::LeftHand,
        ArmBone::RightUpperArm,
        ArmBone::RightLowerArm,
        ArmBone::RightHand,
    ];

    /// The VRM humanoid bone name (`leftUpperArm`, …).
    pub fn vrm_name(self) -> &'static str {
        match self {
            ArmBone::LeftUpperArm => "leftUpperArm",
            ArmBone::LeftLowerArm => "leftLowerArm",
            ArmBone::LeftHand => "leftHand",
            ArmBone::RightUpperArm => "rightUpperArm",
            ArmBone::RightLowerArm => "rightLowerArm",
            ArmBone::RightHand => "rightHand",
        }
    }

    /// The key in a [`JointMapSpec`] (`left_upper_arm`, …).
    pub fn spec_key(self) -> &'static str {
        match self {
            ArmBone::LeftUpperArm => "left_upper_arm",
            ArmBone::LeftLowerArm => "left_forearm",
            ArmBone::LeftHand => "left_hand",
            ArmBone::RightUpperArm => "right_upper_arm",
            ArmBone::RightLowerArm => "right_forearm",
            ArmBone::RightHand => "right_hand",
        }
    }

    /// Whether this is a hand (the wrist's rotation).
    pub fn is_hand(self) -> bool {
        matches!(self, ArmBone::LeftHand | ArmBone::RightHand)
    }

    /// Whether a map must have this bone (hands are optional).
    pub fn is_required(self) -> bool {
        !self.is_hand()
    }

    /// The bone this one hangs from in the arm chain, if any.
    pub fn chain_parent(self) -> Option<ArmBone> {
        match self {
            ArmBone::LeftLowerArm => Some(ArmBone::LeftUpperArm),
            ArmBone::LeftHand => Some(ArmBone::LeftLowerArm),
            ArmBone::RightLowerArm => Some(ArmBone::RightUpperArm),
            ArmBone::RightHand => Some(ArmBone::RightLowerArm),
            ArmBone::LeftUpperArm | ArmBone::RightUpperArm => None,
        }
    }

    /// The bone's position in [`ArmBone::ALL`].
    pub fn index(self) -> usize {
        match self {
            ArmBone::LeftUpperArm => 0,
            ArmBone::LeftLowerArm => 1,
            ArmBone::LeftHand => 2,
            ArmBone::RightUpperArm => 3,
            ArmBone::RightLowerArm => 4,
            ArmBone::RightHand => 5,
        }
    }
}

/// An explicit joint map, as the corpus manifest writes it:
///
/// ```toml
/// [joint_map]
/// left_upper_arm = "LeftArm"
/// left_forearm = "LeftForeArm"
/// left_hand = "LeftHand"        # optional
/// right_upper_arm = "RightArm"
/// right_forearm = "RightForeArm"
/// right_hand = "RightHand"      # optional
/// ```
///
/// VRM names (`leftUpperArm`, `leftLowerArm`, …) are accepted as keys too.
/// Joint names match exactly.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointMapSpec {
    #[serde(alias = "leftUpperArm")]
    pub left_upper_arm: String,
    #[serde(alias = "leftLowerArm")]
    pub left_forearm: String,
    #[serde(default, alias = "leftHand")]
    pub left_hand: Option<String>,
    #[serde(alias = "rightUpperArm")]
    pub right_upper_arm: String,
    #[serde(alias = "rightLowerArm")]
    pub right_forearm: String,
    #[serde(default, alias = "rightHand")]
    pub right_hand: Option<String>,
}

impl JointMapSpec {
    fn name(&self, bone: ArmBone) -> Option<&str> {
        match bone {
            ArmBone::LeftUpperArm => Some(&self.left_upper_arm),
            ArmBone::LeftLowerArm => Some(&self.left_forearm),
            ArmBone::LeftHand => self.left_hand.as_deref(),
            ArmBone::RightUpperArm => Some(&self.right_upper_arm),
            ArmBone::RightLowerArm => Some(&self.right_forearm),
            ArmBone::RightHand => self.right_hand.as_deref(),
        }
    }
}

/// Why no joint map could be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JointMapError {
    #[error("no built-in joint map fits this skeleton; the closest, {convention}, lacks {}; name the arm joints in the corpus joint map", missing.join(", "))]
    NotDetected {
        convention: &'static str,
        /// `"left_forearm (LeftForeArm)"`, …
        missing: Vec<String>,
    },
    #[error("the joint map names joints the skeleton lacks: {}", missing.join(", "))]
    Missing {
        /// `"left_forearm = `Foo`"`, …
        missing: Vec<String>,
    },
    #[error("{child} `{child_joint}` does not descend from {parent} `{parent_joint}`")]
    NotAChain {
        child: &'static str,
        child_joint: String,
        parent: &'static str,
        parent_joint: String,
    },
    #[error("{a} and {b} are the same joint `{joint}`")]
    SameJoint {
        a: &'static str,
        b: &'static str,
        joint: String,
    },
}

struct Convention {
    name: &'static str,
    /// Candidate names per bone, in [`ArmBone::ALL`] order, best first.
    names: [&'static [&'static str]; 6],
}

const CONVENTIONS: [Convention; 5] = [
    Convention {
        name: "GENEA/Trinity/BEAT/ZEGGS/Mixamo",
        names: [
            &["LeftArm"],
            &["LeftForeArm"],
            &["LeftHand"],
            &["RightArm"],
            &["RightForeArm"],
            &["RightHand"],
        ],
    },
    Convention {
        name: "CMU",
        names: [
            &["lhumerus"],
            &["lradius"],
            &["lwrist", "lhand"],
            &["rhumerus"],
            &["rradius"],
            &["rwrist", "rhand"],
        ],
    },
    Convention {
        name: "VRM",
        names: [
            &["leftUpperArm"],
            &["leftLowerArm"],
            &["leftHand"],
            &["rightUpperArm"],
            &["rightLowerArm"],
            &["rightHand"],
        ],
    },
    Convention {
        name: "SMPL-X",
        names: [
            &["left_shoulder"],
            &["left_elbow"],
            &["left_wrist"],
            &["right_shoulder"],
            &["right_elbow"],
            &["right_wrist"],
        ],
    },
    Convention {
        name: "Unreal",
        names: [
            &["upperarm_l"],
            &["lowerarm_l"],
            &["hand_l"],
            &["upperarm_r"],
            &["lowerarm_r"],
            &["hand_r"],
        ],
    },
];

/// The arm joints of one skeleton.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JointMap {
    joints: [Option<usize>; 6],
    names: [Option<String>; 6],
    source: &'static str,
}

/// The index of the joint called `want`, ignoring case and a namespace
/// prefix; an exact match wins over a loose one.
fn find_loose(skeleton: &Skeleton, want: &str) -> Option<usize> {
    let joints = skeleton.joints();
    joints.iter().position(|j| j.name == want).or_else(|| {
        joints.iter().position(|j| {
            let bare = j.name.rsplit(':').next().unwrap_or(&j.name);
            bare.eq_ignore_ascii_case(want)
        })
    })
}

impl JointMap {
    /// The explicit map if there is one, else the detected one.
    pub fn resolve(
        skeleton: &Skeleton,
        spec: Option<&JointMapSpec>,
    ) -> Result<Self, JointMapError> {
        match spec {
            Some(s) => Self::from_spec(skeleton, s),
            None => Self::detect(skeleton),
        }
    }

    /// Detects the map from joint names, trying each built-in convention.
    pub fn detect(skeleton: &Skeleton) -> Result<Self, JointMapError> {
        let mut best: Option<(usize, &'static str, Vec<String>)> = None;
        for conv in &CONVENTIONS {
            let found: [Option<usize>; 6] =
                std::array::from_fn(|b| conv.names[b].iter().find_map(|n| find_loose(skeleton, n)));
            let missing: Vec<String> = ArmBone::ALL
                .iter()
                .filter(|b| b.is_required() && found[b.index()].is_none())
                .map(|b| format!("{} ({})", b.spec_key(), conv.names[b.index()].join(" or ")))
                .collect();
            if missing.is_empty() {
                return Self::build(skeleton, found, conv.name);
            }
            if best.as_ref().is_none_or(|(n, _, _)| missing.len() < *n) {
                best = Some((missing.len(), conv.name, missing));
            }
        }
        let (_, convention, missing) = best.unwrap_or((0, "none", Vec::new()));
        Err(JointMapError::NotDetected {
            convention,
            missing,
        })
    }

    /// The map a [`JointMapSpec`] names (exact joint names).
    pub fn from_spec(skeleton: &Skeleton, spec: &JointMapSpec) -> Result<Self, JointMapError> {
        let mut found = [None; 6];
        let mut missing = Vec::new();
        for bone in ArmBone::ALL {
            if let Some(name) = spec.name(bone) {
                match skeleton.index_of(name) {
                    Some(j) => found[bone.index()] = Some(j),
                    None => missing.push(format!("{} = `{name}`", bone.spec_key())),
                }
            }
        }
        if !missing.is_empty() {
            return Err(JointMapError::Missing { missing });
        }
        Self::build(skeleton, found, "explicit")
    }

    fn build(
        skeleton: &Skeleton,
        joints: [Option<usize>; 6],
        source: &'static str,
    ) -> Result<Self, JointMapError> {
        let name = |j: usize| skeleton.joints()[j].name.clone();
        for a in ArmBone::ALL {
            for b in ArmBone::ALL.iter().filter(|b| b.index() > a.index()) {
                if let (Some(x), Some(y)) = (joints[a.index()], joints[b.index()]) {
                    if x == y {
                        return Err(JointMapError::SameJoint {
                            a: a.spec_key(),
                            b: b.spec_key(),
                            joint: name(x),
                        });
                    }
                }
            }
            if let (Some(p), Some(c)) = (a.chain_parent(), joints[a.index()]) {
                if let Some(pj) = joints[p.index()] {
                    if !skeleton.is_ancestor(pj, c) {
                        return Err(JointMapError::NotAChain {
                            child: a.spec_key(),
                            child_joint: name(c),
                            parent: p.spec_key(),
                            parent_joint: name(pj),
                        });
                    }
                }
            }
        }
        Ok(JointMap {
            names: joints.map(|j| j.map(name)),
            joints,
            source,
        })
    }

    /// The joint index of `bone`, if mapped (always for required bones).
    pub fn joint(&self, bone: ArmBone) -> Option<usize> {
        self.joints[bone.index()]
    }

    /// The joint name of `bone`, if mapped.
    pub fn joint_name(&self, bone: ArmBone) -> Option<&str> {
        self.names[bone.index()].as_deref()
    }

    /// The mapped bones and their joint indices, in [`ArmBone::ALL`] order.
    pub fn bones(&self) -> impl Iterator<Item = (ArmBone, usize)> + '_ {
        ArmBone::ALL
            .into_iter()
            .filter_map(|b| self.joint(b).map(|j| (b, j)))
    }

    /// Which convention matched (`"SMPL-X"`, …), or `"explicit"`.
    pub fn source(&self) -> &'static str {
        self.source
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Axis;
    use crate::mocap::Channel;
    use crate::mocap::Joint;
    use nalgebra::Vector3;

    /// A chain root → spine → (left arm chain, right arm chain) with names.
    fn skeleton(names: [&str; 6]) -> Skeleton {
        let rot = vec![
            Channel::Rotation(Axis::Z),
            Channel::Rotation(Axis::X),
            Channel::Rotation(Axis::Y),
        ];
        let mut joints = vec![Joint {
            name: "Hips".into(),
            parent: None,
            offset: Vector3::zeros(),
            channels: rot.clone(),
        }];
        for side in 0..2 {
            for k in 0..3 {
                let parent = if k == 0 { 0 } else { joints.len() - 1 };
                joints.push(Joint {
                    name: names[side * 3 + k].into(),
                    parent: Some(parent),
                    offset: Vector3::new(if side == 0 { 10.0 } else { -10.0 }, 0.0, 0.0),
                    channels: rot.clone(),
                });
            }
        }
        Skeleton::new(joints, vec![]).expect("valid test skeleton")
    }

    #[test]
    fn detects_every_convention() {
        let cases = [
            (
                [
                    "LeftArm",
                    "LeftForeArm",
                    "LeftHand",
                    "RightArm",
                    "RightForeArm",
                    "RightHand",
                ],
                "GENEA/Trinity/BEAT/ZEGGS/Mixamo",
            ),
            (
                [
                    "mixamorig:LeftArm",
                    "mixamorig:LeftForeArm",
                    "mixamorig:LeftHand",
                    "mixamorig:RightArm",
                    "mixamorig:RightForeArm",
                    "mixamorig:RightHand",
                ],
                "GENEA/Trinity/BEAT/ZEGGS/Mixamo",
            ),
            (
                [
                    "lhumerus", "lradius", "lwrist", "rhumerus", "rradius", "rhand",
                ],
                "CMU",
            ),
            (
                [
                    "leftUpperArm",
                    "leftLowerArm",
                    "leftHand",
                    "rightUpperArm",
                    "rightLowerArm",
                    "rightHand",
                ],
                "VRM",
            ),
            (
                [
                    "left_shoulder",
                    "left_elbow",
                    "left_wrist",
                    "right_shoulder",
                    "right_elbow",
                    "right_wrist",
                ],
                "SMPL-X",
            ),
            (
                [
                    "upperarm_l",
                    "lowerarm_l",
                    "hand_l",
                    "upperarm_r",
                    "lowerarm_r",
                    "hand_r",
                ],
                "Unreal",
            ),
        ];
        for (names, conv) in cases {
            let s = skeleton(names);
            let map = JointMap::detect(&s).expect("detected");
            assert_eq!(map.source(), conv);
            for (b, want) in ArmBone::ALL.into_iter().zip(names) {
                assert_eq!(map.joint_name(b), Some(want), "{conv}");
            }
        }
    }

    #[test]
    fn missing_joints_are_listed() {
        let s = skeleton([
            "LeftArm",
            "LeftElbowX",
            "LeftHand",
            "RightArm",
            "RightForeArm",
            "RightHand",
        ]);
        let err = JointMap::detect(&s)
            .expect_err("forearm missing")
            .to_string();
        assert!(err.contains("left_forearm (LeftForeArm)"), "{err}");
        assert!(!err.contains("right_forearm"), "{err}");
    }

    #[test]
    fn hands_are_optional() {
        let s = skeleton([
            "LeftArm",
            "LeftForeArm",
            "LWristX",
            "RightArm",
            "RightForeArm",
            "RWristX",
        ]);
        let map = JointMap::detect(&s).expect("hands optional");
        assert_eq!(map.joint(ArmBone::LeftHand), None);
        assert_eq!(map.bones().count(), 4);
    }

    #[test]
    fn explicit_map_from_toml_and_its_errors() {
        let s = skeleton(["A1", "A2", "A3", "B1", "B2", "B3"]);
        #[derive(Deserialize)]
        struct Manifest {
            joint_map: JointMapSpec,
        }
        let manifest: Manifest = toml::from_str(
            "[joint_map]\nleftUpperArm = \"A1\"\nleft_forearm = \"A2\"\n\
             right_upper_arm = \"B1\"\nright_forearm = \"B2\"\nright_hand = \"B3\"\n",
        )
        .expect("manifest parses");
        let spec = manifest.joint_map;
        assert!(toml::from_str::<Manifest>("[joint_map]\nleft_elbow = \"A2\"\n").is_err());
        let map = JointMap::resolve(&s, Some(&spec)).expect("explicit");
        assert_eq!(map.source(), "explicit");
        assert_eq!(map.joint(ArmBone::RightHand), Some(6));
        assert_eq!(map.joint(ArmBone::LeftHand), None);
        assert_eq!(ArmBone::RightHand.vrm_name(), "rightHand");

        let bad = JointMapSpec {
            left_forearm: "Nope".into(),
            ..spec.clone()
        };
        let err = JointMap::from_spec(&s, &bad)
            .expect_err("missing")
            .to_string();
        assert!(err.contains("left_forearm = `Nope`"), "{err}");

        let crossed = JointMapSpec {
            left_forearm: "B2".into(),
            right_forearm: "B3".into(),
            right_hand: None,
            ..spec.clone()
        };
        let err = JointMap::from_spec(&s, &crossed)
            .expect_err("not a chain")
            .to_string();
        assert!(
            err.contains("left_forearm `B2` does not descend from left_upper_arm `A1`"),
            "{err}"
        );

        let twice = JointMapSpec {
            right_hand: Some("B2".into()),
            ..spec
        };
        let err = JointMap::from_spec(&s, &twice)
            .expect_err("same joint")
            .to_string();
        assert!(err.contains("same joint `B2`"), "{err}");
    }
}
