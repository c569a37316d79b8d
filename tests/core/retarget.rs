//! Retargeting checked by forward kinematics on the target's own skeleton:
//! for every profile and two model skeletons (the built-in synthetic one,
//! arms hanging down at rest, Y up; and a Blender-like T-pose one, Z up,
//! facing −Y), known model poses — the rest pose, the upper arm raised 90°
//! forward, the forearm bent 90° forward, both with the forearm pointing up —
//! must give target bones that point the target's own left / up / forward,
//! and arbitrary poses must give the model's bone directions mapped into the
//! target's axes. Bone directions are computed from joint positions (FK of
//! the written skeleton), never by comparing quaternions with themselves.

use std::f64::consts::FRAC_PI_2;

use gestus_core::animation::{identity_pose, Frame, Pose};
use gestus_core::mocap::ArmBone;
use gestus_core::mocap::{Axis, JointMap};
use gestus_core::mocap::{Bvh, Channel, EndSite, Joint, Skeleton};
use gestus_core::model::SkeletonSpec;
use gestus_core::retarget::{Profile, RetargetError, Retargeter};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Largest angle between a bone direction and the expected one, radians.
const TOLERANCE_RAD: f64 = 1e-9;

/// The built-in model's skeleton: Y up, facing +Z, arms hanging down.
fn arms_down() -> SkeletonSpec {
    let skeleton = gestus_train::corpus::synth::skeleton().unwrap();
    let map = JointMap::detect(&skeleton).unwrap();
    SkeletonSpec::from_skeleton(&skeleton, &map, "cm", "y")
}

/// A T-pose skeleton in Blender's axes: Z up, left +X, facing −Y, with a
/// twist joint between forearm and hand (at rest, as in the output).
fn t_pose_z_up() -> SkeletonSpec {
    let rot = || [Axis::X, Axis::Y, Axis::Z].map(Channel::Rotation).to_vec();
    let mut joints = vec![
        Joint {
            name: "Hips".into(),
            parent: None,
            offset: Vector3::new(0.0, 0.0, 95.0),
            channels: [Axis::X, Axis::Y, Axis::Z]
                .map(Channel::Position)
                .into_iter()
                .chain(rot())
                .collect(),
        },
        Joint {
            name: "Spine2".into(),
            parent: Some(0),
            offset: Vector3::new(0.0, 2.0, 40.0),
            channels: rot(),
        },
    ];
    let mut end_sites = Vec::new();
    for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
        let mut parent = 1;
        for (name, offset) in [
            ("Shoulder", [4.0, 0.0, 12.0]),
            ("Arm", [13.0, 0.0, 0.0]),
            ("ForeArm", [27.0, 0.0, 0.0]),
            ("ForeArmTwist", [12.0, 0.0, 0.0]),
            ("Hand", [12.0, 0.0, 0.0]),
        ] {
            joints.push(Joint {
                name: format!("{side}{name}"),
                parent: Some(parent),
                offset: Vector3::new(offset[0] * x, offset[1], offset[2]),
                channels: rot(),
            });
            parent = joints.len() - 1;
        }
        end_sites.push(EndSite {
            parent,
            offset: Vector3::new(9.0 * x, 0.0, 0.0),
        });
    }
    let skeleton = Skeleton::new(joints, end_sites).unwrap();
    let map = JointMap::detect(&skeleton).unwrap();
    SkeletonSpec::from_skeleton(&skeleton, &map, "cm", "z")
}

/// A model skeleton and its (left, up, forward) in its own axes.
struct ModelCase {
    name: &'static str,
    spec: SkeletonSpec,
    basis: Matrix3<f64>,
}

fn models() -> [ModelCase; 2] {
    [
        ModelCase {
            name: "arms down, Y up",
            spec: arms_down(),
            basis: Matrix3::identity(),
        },
        ModelCase {
            name: "T-pose, Z up",
            spec: t_pose_z_up(),
            basis: Matrix3::from_columns(&[Vector3::x(), Vector3::z(), -Vector3::y()]),
        },
    ]
}

/// The target's (left, up, forward) in its own axes, as each engine
/// defines them (written out here, not read from the profile, so a wrong
/// profile table fails): VRM 1.0, Unity and Mixamo face +Z, VRM 0.x −Z, the
/// Unreal actor +X with Z up; Unity's and Unreal's left-handed axes put the
/// character's left at −X and −Y.
/// `None` for `model`, whose axes are the model's.
fn engine_axes(profile: Profile) -> Option<Matrix3<f64>> {
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let [left, up, forward] = match profile {
        Profile::Model => return None,
        Profile::Vrm | Profile::Mixamo => [x, y, z],
        Profile::Vrm0 => [-x, y, -z],
        Profile::Unity => [-x, y, z],
        Profile::Ue5 => [-y, z, x],
    };
    Some(Matrix3::from_columns(&[left, up, forward]))
}

fn target_basis(profile: Profile, model: &ModelCase) -> Matrix3<f64> {
    engine_axes(profile).unwrap_or(model.basis)
}

/// Every arm bone's world direction (joint → its chain child, or the hand
/// → its end site / child), by forward kinematics of `spec` posed with
/// `pose` (in `spec.arm_bones` order), in `spec`'s own axes.
fn bone_directions(spec: &SkeletonSpec, pose: &Pose) -> [Vector3<f64>; 6] {
    let skeleton = spec.to_skeleton().unwrap();
    let mut bvh = Bvh::rest(skeleton, 0.025, 1).unwrap();
    for (slot, &(_, j)) in spec.arm_bones.iter().enumerate() {
        bvh.rotations_mut(0)[j] = pose[slot];
    }
    let world = bvh.global_transforms(0);
    let joint_of = |b: ArmBone| spec.arm_bones.iter().find(|a| a.0 == b).unwrap().1;
    ArmBone::ALL.map(|bone| {
        let j = joint_of(bone);
        let child = ArmBone::ALL
            .into_iter()
            .find(|c| c.chain_parent() == Some(bone))
            .map(|c| world[joint_of(c)].translation.vector)
            .unwrap_or_else(|| {
                let end = spec.end_sites.iter().find(|e| e.parent == j).unwrap();
                (world[j] * nalgebra::Point3::from(end.offset)).coords
            });
        (child - world[j].translation.vector).normalize()
    })
}

fn angle_rad(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// A model pose from per-bone rotations (missing bones at the identity).
fn model_pose(spec: &SkeletonSpec, rotations: &[(ArmBone, UnitQuaternion<f64>)]) -> Pose {
    let mut pose = identity_pose();
    for &(bone, q) in rotations {
        let slot = spec.arm_bones.iter().position(|b| b.0 == bone).unwrap();
        pose[slot] = q;
    }
    pose
}

fn retarget(spec: &SkeletonSpec, profile: Profile, pose: &Pose) -> (Retargeter, Pose) {
    let r = Retargeter::new(spec, profile).unwrap();
    let mut out = identity_pose();
    r.convert_into(pose, &mut out);
    (r, out)
}

/// A named pose: its name, the model's rotations, and where the side's
/// upper arm, forearm and hand must then point (canonical terms).
type KnownPose = (
    &'static str,
    Vec<(ArmBone, UnitQuaternion<f64>)>,
    [Vector3<f64>; 3],
);

/// The named poses: what the model does, and where each of a side's three
/// bones must then point, in canonical (left, up, forward) terms with the
/// side's own left (`+x` on the left arm, `−x` on the right).
#[test]
fn known_poses_point_the_targets_bones_its_own_way() {
    for model in models() {
        let rest = bone_directions(&model.spec, &identity_pose());
        let m_inv = model.basis.transpose();
        let forward = model.basis.column(2).into_owned();
        let up = model.basis.column(1).into_owned();
        for profile in Profile::ALL {
            for (upper, lower, hand) in [
                (
                    ArmBone::LeftUpperArm,
                    ArmBone::LeftLowerArm,
                    ArmBone::LeftHand,
                ),
                (
                    ArmBone::RightUpperArm,
                    ArmBone::RightLowerArm,
                    ArmBone::RightHand,
                ),
            ] {
                let d_upper = rest[upper.index()];
                let d_lower = rest[lower.index()];
                let raise = UnitQuaternion::rotation_between(&d_upper, &forward).unwrap();
                let bend = UnitQuaternion::rotation_between(&d_lower, &forward).unwrap();
                // The elbow bent 90° up from the raised arm: in the world, a
                // quarter turn about the left axis after the raise (both test
                // skeletons' arms are straight at rest).
                let elbow_up = UnitQuaternion::rotation_between(&forward, &up).unwrap();
                let point_up = raise.inverse() * elbow_up * raise;
                // The model's rest directions, in canonical terms.
                let rest_upper = m_inv * d_upper;
                let rest_lower = m_inv * d_lower;
                let (fwd, upc) = (Vector3::z(), Vector3::y());
                let cases: [KnownPose; 4] = [
                    ("rest", vec![], [rest_upper, rest_lower, rest_lower]),
                    (
                        "upper arm raised 90° forward",
                        vec![(upper, raise)],
                        [fwd, fwd, fwd],
                    ),
                    (
                        "forearm bent 90° forward",
                        vec![(lower, bend)],
                        [rest_upper, fwd, fwd],
                    ),
                    (
                        "upper arm forward, forearm up",
                        vec![(upper, raise), (lower, point_up)],
                        [fwd, upc, upc],
                    ),
                ];
                for (what, rotations, expected) in cases {
                    let (r, out) =
                        retarget(&model.spec, profile, &model_pose(&model.spec, &rotations));
                    let got = bone_directions(r.target(), &out);
                    let basis = target_basis(profile, &model);
                    for (bone, want) in [upper, lower, hand].into_iter().zip(expected) {
                        let want = basis * want;
                        let err = angle_rad(&got[bone.index()], &want);
                        assert!(
                            err < TOLERANCE_RAD,
                            "{} → {profile}, {what}: {} points {:?}, want {:?} ({err:e} rad off)",
                            model.name,
                            bone.vrm_name(),
                            got[bone.index()],
                            want
                        );
                    }
                }
            }
        }
    }
}

/// The model's arms-down rest pose gives the target's arms pointing down
/// (its −up), palms towards the body; the T-pose model's rest gives the target's own rest — the
/// identity for every T-pose profile — with the left hand on the
/// character's left.
#[test]
fn rest_poses_and_sides() {
    let down = arms_down();
    let tpose = t_pose_z_up();
    for profile in Profile::ALL {
        let Some(axes) = engine_axes(profile) else {
            continue;
        };
        let (left, up) = (axes.column(0).into_owned(), axes.column(1).into_owned());
        let (r, out) = retarget(&down, profile, &identity_pose());
        let got = bone_directions(r.target(), &out);
        for d in got {
            assert!(angle_rad(&d, &-up) < TOLERANCE_RAD, "{profile}: {d:?}");
        }
        // Twist: the T-pose's palms face down (−up); lowering the arms in
        // the body's plane turns them to face the thighs (towards the body's
        // middle), as a hanging arm's palm does.
        let mut bvh = Bvh::rest(r.target().to_skeleton().unwrap(), 0.025, 1).unwrap();
        for (slot, &(_, j)) in r.target().arm_bones.iter().enumerate() {
            bvh.rotations_mut(0)[j] = out[slot];
        }
        let world = bvh.global_transforms(0);
        for (hand, side) in [(ArmBone::LeftHand, 1.0), (ArmBone::RightHand, -1.0)] {
            let j = r.target().arm_bones.iter().find(|a| a.0 == hand).unwrap().1;
            let palm = world[j].rotation * -up;
            assert!(
                angle_rad(&palm, &(left * -side)) < TOLERANCE_RAD,
                "{profile} {hand:?}: palm faces {palm:?}"
            );
        }
        let (r, out) = retarget(&tpose, profile, &identity_pose());
        for q in &out[..r.target().arm_bones.len()] {
            assert!(q.angle() < 1e-12, "{profile}: {q:?} at rest");
        }
        let got = bone_directions(r.target(), &out);
        for (bone, d) in ArmBone::ALL.into_iter().zip(got) {
            let side = if bone.vrm_name().starts_with("left") {
                1.0
            } else {
                -1.0
            };
            assert!(
                angle_rad(&d, &(left * side)) < TOLERANCE_RAD,
                "{profile} {bone:?}"
            );
        }
        let sk = r.target().to_skeleton().unwrap();
        let pos = Bvh::rest(sk, 0.025, 1).unwrap().global_positions(0);
        let joint = |b: ArmBone| r.target().arm_bones.iter().find(|a| a.0 == b).unwrap().1;
        let across = pos[joint(ArmBone::LeftHand)] - pos[joint(ArmBone::RightHand)];
        assert!(angle_rad(&across, &left) < TOLERANCE_RAD, "{profile}");
        let head = pos[sk_index(r.target(), profile.conventions().unwrap().head)] - pos[0];
        assert!(angle_rad(&head, &up) < 1e-6, "{profile}: head not up");
    }
}

fn sk_index(spec: &SkeletonSpec, name: &str) -> usize {
    spec.joints.iter().position(|j| j.name == name).unwrap()
}

/// Arbitrary poses (twists included): every target bone points where the
/// model's does, mapped into the target's axes (left to left, up to up,
/// forward to forward).
#[test]
fn any_pose_keeps_every_bone_direction() {
    let axes = [
        Vector3::new(1.0, 0.2, -0.3),
        Vector3::new(-0.1, 1.0, 0.4),
        Vector3::new(0.3, -0.5, 1.0),
        Vector3::new(0.7, 0.7, 0.1),
    ];
    for model in models() {
        for profile in Profile::ALL {
            let r = Retargeter::new(&model.spec, profile).unwrap();
            let b = target_basis(profile, &model) * model.basis.transpose();
            for k in 0..40 {
                let mut pose = identity_pose();
                for (slot, q) in pose.iter_mut().take(model.spec.arm_bones.len()).enumerate() {
                    let axis = nalgebra::Unit::new_normalize(axes[(k + slot) % axes.len()]);
                    *q = UnitQuaternion::from_axis_angle(&axis, 0.37 * (k + 2 * slot) as f64 - 2.5);
                }
                let want = bone_directions(&model.spec, &pose);
                let mut out = identity_pose();
                r.convert_into(&pose, &mut out);
                let got = bone_directions(r.target(), &out);
                for (bone, (g, w)) in ArmBone::ALL.into_iter().zip(got.iter().zip(want)) {
                    let err = angle_rad(g, &(b * w));
                    assert!(
                        err < 1e-9,
                        "{} → {profile}, pose {k}: {bone:?} {err:e} rad off",
                        model.name
                    );
                }
            }
        }
    }
}

/// The frame path the server and `synth` use: the target's joint names, the
/// same time and class, and for `model` the frame copied bit for bit.
#[test]
fn frames_carry_the_targets_names() {
    let spec = arms_down();
    let mut model_frame = Frame::new(&spec).unwrap();
    let mut pose = identity_pose();
    pose[0] = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -FRAC_PI_2);
    model_frame.fill(17, 3, &pose);
    for (profile, upper) in [
        (Profile::Model, "LeftArm"),
        (Profile::Vrm, "leftUpperArm"),
        (Profile::Vrm0, "leftUpperArm"),
        (Profile::Unity, "LeftUpperArm"),
        (Profile::Mixamo, "mixamorig:LeftArm"),
        (Profile::Ue5, "upperarm_l"),
    ] {
        let r = Retargeter::new(&spec, profile).unwrap();
        let mut target = r.frame().unwrap();
        r.retarget_frame(&model_frame, &mut target);
        assert_eq!(
            (target.seq, target.t_s, target.class),
            (17, model_frame.t_s, 3)
        );
        assert_eq!(target.bones[0].joint, upper, "{profile}");
        assert_eq!(target.bones[0].vrm_name, "leftUpperArm");
        assert_eq!(target.bones.len(), 6);
        if profile == Profile::Model {
            assert_eq!(target, model_frame);
        }
        let sk = r.target().to_skeleton().unwrap();
        let map = JointMap::detect(&sk).unwrap();
        assert_eq!(
            map.joint_name(ArmBone::LeftUpperArm),
            Some(upper),
            "{profile}"
        );
    }
}

/// A skeleton whose arms give no left/right is refused with a reason.
#[test]
fn a_skeleton_without_a_shoulder_span_is_refused() {
    let mut spec = arms_down();
    for j in &mut spec.joints {
        j.offset[0] = 0.0;
    }
    let err = Retargeter::new(&spec, Profile::Vrm).unwrap_err();
    assert!(matches!(err, RetargetError::NoShoulderSpan), "{err}");
    assert!(
        err.to_string().contains("left and right upper arms"),
        "{err}"
    );
    let err = "blender".parse::<Profile>().unwrap_err().to_string();
    assert!(
        err.contains("`blender`") && err.contains("vrm, vrm0, unity, mixamo, ue5"),
        "{err}"
    );
}
