//! The animation tests' skeleton: hips and both arms (upper and lower),
//! five joints, four arm bones. Shared by the unit tests in
//! `animation/tests.rs` and by the workspace's `tests/alloc/animation.rs`,
//! which include this file with `#[path]` and import `ArmBone`, `JointSpec`
//! and `SkeletonSpec` themselves (the crate is `crate` in one, `gestus_core`
//! in the other).

use super::{ArmBone, JointSpec, SkeletonSpec};

pub fn skeleton() -> SkeletonSpec {
    let joint = |name: &str, parent| JointSpec {
        name: name.into(),
        parent,
        offset: [0.0, 1.0, 0.0],
        channels: ["Zrotation", "Xrotation", "Yrotation"]
            .map(String::from)
            .to_vec(),
    };
    SkeletonSpec {
        joints: vec![
            joint("Hips", None),
            joint("LeftArm", Some(0)),
            joint("LeftForeArm", Some(1)),
            joint("RightArm", Some(0)),
            joint("RightForeArm", Some(3)),
        ],
        end_sites: Vec::new(),
        arm_bones: vec![
            (ArmBone::LeftUpperArm, 1),
            (ArmBone::LeftLowerArm, 2),
            (ArmBone::RightUpperArm, 3),
            (ArmBone::RightLowerArm, 4),
        ],
        units: "cm".into(),
        up_axis: "y".into(),
    }
}
