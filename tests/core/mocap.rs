//! Motion capture: BVH round trips on generated files, one test per kind of
//! malformed input, and plausibility checks on the real ZEGGS and BEAT files
//! in `GESTUS_DATA_DIR` (ignored unless asked for: the repository does not
//! ship them).

use crate::common::data_dir;
use gestus_core::mocap::{
    ArmBone, ArmFeatures, Bvh, BvhError, Channel, EulerOrder, Joint, JointMap, Skeleton,
    FEATURE_DIM,
};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use proptest::prelude::*;

/// 2·atan2(|v|, |w|) of the relative rotation: precise near zero.
fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let d = a.inverse() * b;
    2.0 * d.imag().norm().atan2(d.w.abs())
}

/// Asserts two files hold the same motion: same skeleton, same rotations
/// (as rotations, within `tol` rad) and translations (within `tol`).
fn assert_same_motion(a: &Bvh, b: &Bvh, tol: f64) {
    assert_eq!(a.skeleton().len(), b.skeleton().len());
    for (ja, jb) in a.skeleton().joints().iter().zip(b.skeleton().joints()) {
        assert_eq!(ja.name, jb.name);
        assert_eq!(ja.parent, jb.parent);
        assert_eq!(ja.channels, jb.channels);
        assert!((ja.offset - jb.offset).norm() < tol);
    }
    assert_eq!(
        a.skeleton().end_sites().len(),
        b.skeleton().end_sites().len()
    );
    assert_eq!(a.frames(), b.frames());
    assert!((a.frame_time_s() - b.frame_time_s()).abs() < 1e-8);
    for f in 0..a.frames() {
        for j in 0..a.skeleton().len() {
            let d = angle_between(&a.rotations(f)[j], &b.rotations(f)[j]);
            assert!(d < tol, "frame {f} joint {j}: {d} rad apart");
            let t = (a.local_translation(f, j) - b.local_translation(f, j)).norm();
            assert!(t < tol, "frame {f} joint {j}: translation {t} apart");
        }
    }
}

/// A deterministic pseudo-random angle in degrees in (-170, 170), middle
/// angles kept within ±80° so the test never sits on gimbal lock.
fn angle(seed: &mut u64, middle: bool) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let u = (*seed >> 11) as f64 / (1u64 << 53) as f64;
    (u * 2.0 - 1.0) * if middle { 80.0 } else { 170.0 }
}

/// A generated BVH exercising every rotation order, 6-channel joints,
/// positions on a non-root joint, interleaved channels, several end sites and
/// a second root. Returns the text and, per frame, each joint's angles in
/// file order (for checking the parser's Euler convention).
fn generated_bvh(frames: usize) -> (String, Vec<Vec<Vec<f64>>>) {
    // (name, depth, channels); depth drives the nesting.
    let joints: &[(&str, usize, &str)] = &[
        (
            "Hips",
            0,
            "Xposition Yposition Zposition Zrotation Yrotation Xrotation",
        ),
        ("Spine", 1, "Xrotation Yrotation Zrotation"),
        ("Left Arm", 2, "Yrotation Xrotation Zrotation"),
        ("LeftForeArm", 3, "Yrotation Zrotation Xrotation"),
        (
            "RightArm",
            2,
            "Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        ),
        ("RightForeArm", 3, "Xrotation Zrotation Yrotation"),
        (
            "Tail",
            1,
            "Zrotation Xposition Yrotation Yposition Xrotation Zposition",
        ),
        (
            "Prop",
            0,
            "Xposition Zposition Yposition Yrotation Zrotation Xrotation",
        ),
    ];
    let mut text = String::from("HIERARCHY\n");
    let mut depth_open = 0usize;
    for (i, (name, depth, ch)) in joints.iter().enumerate() {
        while depth_open > *depth {
            depth_open -= 1;
            let pad = "  ".repeat(depth_open);
            text += &format!("{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 1.5 0\n{pad}  }}\n");
            text += &format!("{pad}}}\n");
        }
        let pad = "  ".repeat(*depth);
        let kw = if *depth == 0 { "ROOT" } else { "JOINT" };
        let n = ch.split_whitespace().count();
        text += &format!(
            "{pad}{kw} {name}\n{pad}{{\n{pad}  OFFSET {} {} {}\n{pad}  CHANNELS {n} {ch}\n",
            i as f64 * 1.25,
            10.0 - i as f64,
            -0.5 * i as f64
        );
        depth_open = depth + 1;
    }
    while depth_open > 0 {
        depth_open -= 1;
        let pad = "  ".repeat(depth_open);
        text += &format!("{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 2 0\n{pad}  }}\n{pad}}}\n");
    }
    text += &format!("MOTION\nFrames: {frames}\nFrame Time: 0.0083333\n");
    let mut seed = 7u64;
    let mut all = Vec::new();
    for _ in 0..frames {
        let mut line = Vec::new();
        let mut per_joint = Vec::new();
        for (_, _, ch) in joints {
            let mut rot_seen = 0;
            let mut angles = Vec::new();
            for c in ch.split_whitespace() {
                let v = if c.ends_with("rotation") {
                    rot_seen += 1;
                    let a = angle(&mut seed, rot_seen == 2);
                    // The value as the file will hold it.
                    angles.push(format!("{a:.6}").parse::<f64>().expect("number"));
                    a
                } else {
                    angle(&mut seed, false) / 10.0
                };
                line.push(format!("{v:.6}"));
            }
            per_joint.push(angles);
        }
        text += &line.join(" ");
        text += "\n";
        all.push(per_joint);
    }
    (text, all)
}

#[test]
fn parse_follows_bvh_euler_convention_for_every_order() {
    let (text, angles) = generated_bvh(4);
    let bvh = Bvh::parse(&text).expect("generated file parses");
    assert_eq!(bvh.skeleton().len(), 8);
    assert_eq!(
        bvh.skeleton().channel_count(),
        6 + 3 + 3 + 3 + 6 + 3 + 6 + 6
    );
    assert_eq!(bvh.skeleton().joints()[2].name, "Left Arm");
    assert_eq!(bvh.skeleton().joints()[7].parent, None);
    assert_eq!(bvh.skeleton().end_sites().len(), 8);
    for (f, frame) in angles.iter().enumerate() {
        for (j, a) in frame.iter().enumerate() {
            let order = bvh.skeleton().rotation_order(j).expect("3 rotations");
            // R = R_a0(θ0)·R_a1(θ1)·R_a2(θ2), each an explicit matrix product.
            let mut m = nalgebra::Matrix3::identity();
            for (axis, deg) in order.axes().iter().zip(a) {
                let unit = match axis {
                    gestus_core::mocap::Axis::X => Vector3::x_axis(),
                    gestus_core::mocap::Axis::Y => Vector3::y_axis(),
                    gestus_core::mocap::Axis::Z => Vector3::z_axis(),
                };
                m *= nalgebra::Rotation3::from_axis_angle(&unit, deg.to_radians()).into_inner();
            }
            let got = bvh.rotations(f)[j].to_rotation_matrix().into_inner();
            assert!((got - m).abs().max() < 1e-12, "frame {f} joint {j}");
        }
    }
    // Position channels replace the offset component by component.
    assert_eq!(
        bvh.local_translation(0, 1),
        bvh.skeleton().joints()[1].offset
    );
    assert_ne!(
        bvh.local_translation(0, 4),
        bvh.skeleton().joints()[4].offset
    );
}

#[test]
fn write_then_read_gives_the_same_motion() {
    let (text, _) = generated_bvh(30);
    let a = Bvh::parse(&text).expect("generated file parses");
    let written = a.to_bvh_string();
    let b = Bvh::parse(&written).expect("written file parses");
    assert_same_motion(&a, &b, 1e-6);
    // And a second generation is stable.
    let c = Bvh::parse(&b.to_bvh_string()).expect("rewritten file parses");
    assert_same_motion(&b, &c, 1e-6);
}

#[test]
fn crlf_cr_tabs_and_extra_whitespace_read_the_same() {
    let (text, _) = generated_bvh(5);
    let lf = Bvh::parse(&text).expect("LF");
    let crlf = text.replace('\n', "\r\n");
    assert_eq!(Bvh::parse(&crlf).expect("CRLF"), lf);
    let cr = text.replace('\n', "\r");
    assert_eq!(Bvh::parse(&cr).expect("CR"), lf);
    let messy: String = text
        .lines()
        .map(|l| format!("\t \t{}  \t\r\n\r\n", l.replace(' ', " \t  ")))
        .collect();
    assert_eq!(Bvh::parse(&messy).expect("tabs and blank lines"), lf);
    let bom = format!("\u{feff}{text}");
    assert_eq!(Bvh::parse(&bom).expect("BOM"), lf);
}

#[test]
fn forward_kinematics_known_answer() {
    let text = "HIERARCHY\nROOT a\n{\n OFFSET 1 2 3\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n \
                JOINT b\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n  \
                End Site\n  {\n   OFFSET 0 5 0\n  }\n }\n}\n\
                MOTION\nFrames: 2\nFrame Time: 0.04\n\
                0 0 0 0 0 0 0 0 0\n\
                5 0 0 90 0 0 90 0 0\n";
    let bvh = Bvh::parse(text).expect("parses");
    let p0 = bvh.global_positions(0);
    // Position channels replace the root offset.
    assert!((p0[0] - Point3::new(0.0, 0.0, 0.0)).norm() < 1e-12);
    assert!((p0[1] - Point3::new(0.0, 10.0, 0.0)).norm() < 1e-12);
    // Root at (5,0,0) turned 90° about Z: its +Y child offset points to -X.
    let g = bvh.global_transforms(1);
    assert!((Point3::from(g[1].translation.vector) - Point3::new(-5.0, 0.0, 0.0)).norm() < 1e-9);
    // b turned 90° about its X: its +Y end site goes along world +Z.
    let end = g[1] * Point3::new(0.0, 5.0, 0.0);
    assert!((end - Point3::new(-5.0, 0.0, 5.0)).norm() < 1e-9);
}

#[test]
fn skeleton_writes_bvh_with_given_rotations_rest_elsewhere() {
    let (text, _) = generated_bvh(1);
    let skeleton = Bvh::parse(&text).expect("parses").skeleton().clone();
    let mut out = Bvh::rest(skeleton.clone(), 0.025, 40).expect("rest");
    let arm = skeleton.index_of("RightForeArm").expect("joint");
    for f in 0..40 {
        out.rotations_mut(f)[arm] =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), f as f64 * 0.05);
    }
    let back = Bvh::parse(&out.to_bvh_string()).expect("written file parses");
    assert_same_motion(&out, &back, 1e-6);
    assert!((back.frame_time_s() - 0.025).abs() < 1e-12);
    let hips = skeleton.index_of("Hips").expect("joint");
    assert_eq!(back.rotations(39)[hips], UnitQuaternion::identity());
    assert!(
        (angle_between(&back.rotations(39)[arm], &UnitQuaternion::identity()) - 1.95).abs() < 1e-6
    );

    // A skeleton built by hand, not in depth-first order, is refused.
    let j = |name: &str, parent| Joint {
        name: name.into(),
        parent,
        offset: Vector3::zeros(),
        channels: vec![Channel::Rotation(gestus_core::mocap::Axis::Z)],
    };
    assert!(
        Skeleton::new(vec![j("a", None)], vec![]).is_err(),
        "1 rotation channel"
    );
    let ok = |name: &str, parent| Joint {
        channels: vec![],
        ..j(name, parent)
    };
    assert!(Skeleton::new(
        vec![ok("a", None), ok("b", Some(0)), ok("c", Some(0))],
        vec![]
    )
    .is_ok());
    assert!(Skeleton::new(
        vec![ok("a", None), ok("b", Some(2)), ok("c", Some(0))],
        vec![]
    )
    .is_err());
    assert!(Skeleton::new(vec![ok("a", None), ok("a", Some(0))], vec![]).is_err());
}

#[test]
fn written_euler_curves_do_not_wrap() {
    // A joint spinning past 180° about Z: written angles keep increasing.
    let text = "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Yrotation Xrotation\n \
                End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n";
    let skeleton = Bvh::parse(text).expect("parses").skeleton().clone();
    let mut bvh = Bvh::rest(skeleton, 0.1, 10).expect("rest");
    for f in 0..10 {
        bvh.rotations_mut(f)[0] =
            EulerOrder::ZYX.to_quaternion([(f as f64 * 40.0).to_radians(), 0.0, 0.0]);
    }
    let out = bvh.to_bvh_string();
    let z: Vec<f64> = out
        .lines()
        .skip_while(|l| !l.starts_with("Frame Time"))
        .skip(1)
        .map(|l| {
            l.split_whitespace()
                .next()
                .and_then(|v| v.parse().ok())
                .expect("value")
        })
        .collect();
    for (f, v) in z.iter().enumerate() {
        assert!((v - f as f64 * 40.0).abs() < 1e-4, "frame {f}: {v}");
    }
}

/// The error message of parsing `text`.
fn error_of(text: &str) -> String {
    match Bvh::parse(text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e.to_string(),
    }
}

const HEAD: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n\
                    \tJOINT Arm\n\t{\n\t\tOFFSET 0 1 0\n\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n\
                    \t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 1 0\n\t\t}\n\t}\n}\n";

#[test]
fn error_expected_offset_names_the_line() {
    let text = HEAD.replace("\t\tOFFSET 0 1 0\n\t\tCHANNELS", "\t\tCHANNELS");
    assert_eq!(error_of(&text), "line 8: expected OFFSET, found `CHANNELS`");
}

#[test]
fn error_wrong_value_count_names_the_line() {
    let text =
        format!("{HEAD}MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0 0 0 0 0 0 0\n0 0 0 0 0 0 0 0\n");
    assert_eq!(
        error_of(&text),
        "line 20: motion line has 8 values, the hierarchy has 9 channels"
    );
}

#[test]
fn error_non_numeric_value_names_the_line() {
    let text = format!(
        "{HEAD}MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0 0 0 0 0 0 0\n0 0 0 0 x1 0 0 0 0\n"
    );
    assert_eq!(error_of(&text), "line 20: `x1` is not a finite number");
    let nan = format!("{HEAD}MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 NaN 0 0 0 0 0\n");
    assert_eq!(error_of(&nan), "line 19: `NaN` is not a finite number");
    let offset = HEAD.replace("OFFSET 0 1 0\n\t\tCHANNELS", "OFFSET 0 one 0\n\t\tCHANNELS");
    assert_eq!(error_of(&offset), "line 8: `one` is not a finite number");
}

#[test]
fn error_missing_motion_names_the_line() {
    assert_eq!(
        error_of(HEAD),
        "line 15: no MOTION section (the file ends after the hierarchy)"
    );
}

#[test]
fn error_frame_count_disagreeing_names_the_line() {
    let fewer = format!("{HEAD}MOTION\nFrames: 3\nFrame Time: 0.1\n0 0 0 0 0 0 0 0 0\n\n");
    assert_eq!(
        error_of(&fewer),
        "line 17: `Frames: 3` but the file has 1 motion lines"
    );
    let more = format!("{HEAD}MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0 0 0 0\n1 1 1 1 1 1 1 1 1\n2 2 2 2 2 2 2 2 2\n");
    assert_eq!(
        error_of(&more),
        "line 20: `Frames: 1` but the file has 3 motion lines"
    );
}

#[test]
fn error_bad_channels_name_the_line() {
    let unknown = HEAD.replace(
        "CHANNELS 3 Zrotation Yrotation Xrotation",
        "CHANNELS 3 Zrotation Wrotation Xrotation",
    );
    assert_eq!(
        error_of(&unknown),
        "line 9: `Wrotation` is not a channel name (Xposition … Zrotation)"
    );
    let dup = HEAD.replace(
        "CHANNELS 3 Zrotation Yrotation Xrotation",
        "CHANNELS 3 Zrotation Zrotation Xrotation",
    );
    assert_eq!(error_of(&dup), "line 9: joint `Arm` lists Zrotation twice");
    let two = HEAD.replace(
        "CHANNELS 3 Zrotation Yrotation Xrotation",
        "CHANNELS 2 Zrotation Xrotation",
    );
    assert_eq!(
        error_of(&two),
        "line 9: joint `Arm` has 2 rotation channels; only 0 or 3 are supported"
    );
    let count = HEAD.replace(
        "CHANNELS 3 Zrotation Yrotation Xrotation",
        "CHANNELS 99 Zrotation Yrotation Xrotation",
    );
    assert_eq!(
        error_of(&count),
        "line 9: CHANNELS count `99` must be 0 to 6"
    );
}

#[test]
fn error_structure_names_the_line() {
    assert_eq!(
        error_of(""),
        "line 1: expected HIERARCHY, found end of file"
    );
    assert_eq!(
        error_of("HIERARCHY\nJOINT x\n"),
        "line 2: expected ROOT, found `JOINT`"
    );
    let dup = HEAD.replace("JOINT Arm", "JOINT Hips");
    assert_eq!(error_of(&dup), "line 6: a second joint named `Hips`");
    let truncated = &HEAD[..HEAD.find("\t\tEnd Site").expect("end site")];
    assert_eq!(
        error_of(truncated),
        "line 9: expected JOINT, End Site or }, found end of file"
    );
    let nameless = HEAD.replace("JOINT Arm", "JOINT\n");
    assert_eq!(
        error_of(&nameless),
        "line 8: expected a joint name, found `{`"
    );
    let time = format!("{HEAD}MOTION\nFrames: 1\nFrame Time: 0\n0 0 0 0 0 0 0 0 0\n");
    assert_eq!(
        error_of(&time),
        "line 18: Frame Time must be above 0 and at most 1 s, found `0`"
    );
    let huge = format!("{HEAD}MOTION\nFrames: 1\nFrame Time: 1e300\n0 0 0 0 0 0 0 0 0\n");
    assert_eq!(
        error_of(&huge),
        "line 18: Frame Time must be above 0 and at most 1 s, found `1e300`"
    );
    let frames = format!("{HEAD}MOTION\nFrames: many\nFrame Time: 0.1\n");
    assert_eq!(
        error_of(&frames),
        "line 17: expected a frame count, found `many`"
    );
}

#[test]
fn file_errors_name_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bad.bvh");
    std::fs::write(&path, HEAD).expect("write");
    let err = Bvh::from_file(&path).expect_err("no motion").to_string();
    assert!(err.contains("bad.bvh: line 15: no MOTION"), "{err}");
    let err = Bvh::from_file(dir.path().join("absent.bvh")).expect_err("absent");
    assert!(matches!(err, BvhError::Io { .. }), "{err}");
    // Invalid UTF-8 is reported on its line, not as a panic or I/O error.
    let mut bytes = format!("{HEAD}MOTION\nFrames: 1\nFrame Time: 0.1\n").into_bytes();
    bytes.extend_from_slice(b"0 0 0 \xff 0 0 0 0 0\n");
    std::fs::write(&path, bytes).expect("write");
    let err = Bvh::from_file(&path).expect_err("bad byte").to_string();
    assert!(
        err.contains("line 19: `\u{fffd}` is not a finite number"),
        "{err}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn never_panics_on_mutated_files(cut in 0usize..2000, pos in 0usize..2000, byte in any::<u8>()) {
        let (text, _) = generated_bvh(3);
        let mut bytes = text.into_bytes();
        let p = pos % bytes.len();
        bytes[p] = byte;
        bytes.truncate(cut.max(1) * bytes.len() / 2000);
        let text = String::from_utf8_lossy(&bytes);
        let _ = Bvh::parse(&text);
    }

    #[test]
    fn never_panics_on_arbitrary_text(s in "(HIERARCHY|ROOT|JOINT|End|Site|OFFSET|CHANNELS|MOTION|Frames:|Frame|Time:|[{}]|-?[0-9]{1,3}(\\.[0-9]+)?|[XYZ](position|rotation)|[ \t\r\n]){0,80}") {
        let _ = Bvh::parse(&s);
    }
}

/// Elbow flexion (0 = straight arm) and forearm length from FK, per frame.
fn elbow_stats(bvh: &Bvh, map: &JointMap, left: bool) -> (Vec<f64>, Vec<f64>) {
    let (up, low, hand) = if left {
        (
            ArmBone::LeftUpperArm,
            ArmBone::LeftLowerArm,
            ArmBone::LeftHand,
        )
    } else {
        (
            ArmBone::RightUpperArm,
            ArmBone::RightLowerArm,
            ArmBone::RightHand,
        )
    };
    let [s, e, w] = [up, low, hand].map(|b| map.joint(b).expect("mapped"));
    let mut flex = Vec::new();
    let mut length = Vec::new();
    for f in 0..bvh.frames() {
        let p = bvh.global_positions(f);
        let upper = p[e] - p[s];
        let fore = p[w] - p[e];
        flex.push(upper.angle(&fore).to_degrees());
        length.push(fore.norm());
    }
    (flex, length)
}

fn range(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

#[test]
#[ignore = "needs GESTUS_DATA_DIR: the ZEGGS start poses, zeggs/start_poses/*.bvh"]
fn zeggs_start_poses_load_map_and_look_plausible() {
    let dir = data_dir();
    let mut files: Vec<_> = std::fs::read_dir(dir.join("zeggs/start_poses"))
        .expect("start_poses folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 15);
    let mut all_flex = Vec::new();
    for path in &files {
        let bvh = Bvh::from_file(path).expect("ZEGGS pose loads");
        assert_eq!(bvh.skeleton().len(), 75);
        assert_eq!(bvh.frames(), 5);
        assert!((bvh.nominal_frame_time_s() - 1.0 / 60.0).abs() < 1e-12);
        let map = JointMap::detect(bvh.skeleton()).expect("ZEGGS map");
        assert_eq!(map.source(), "GENEA/Trinity/BEAT/ZEGGS/Mixamo");
        assert_eq!(map.joint_name(ArmBone::RightLowerArm), Some("RightForeArm"));
        let head = bvh.skeleton().index_of("Head").expect("head");
        let hips = bvh.skeleton().index_of("Hips").expect("hips");
        for left in [true, false] {
            let (flex, length) = elbow_stats(&bvh, &map, left);
            let (lo, hi) = range(&flex);
            assert!(
                lo >= 0.0 && hi <= 160.0,
                "{}: flexion {lo}..{hi}",
                path.display()
            );
            // Forearms in centimetres.
            let (llo, lhi) = range(&length);
            assert!(llo > 15.0 && lhi < 40.0, "forearm {llo}..{lhi} cm");
            all_flex.extend(flex);
        }
        // Y up: the head is well above the hips.
        let p = bvh.global_positions(0);
        assert!(p[head].y - p[hips].y > 40.0);
        let feats = ArmFeatures::extract(&bvh, &map);
        // 5 frames at 60 fps = 83 ms = 3 clock frames.
        assert_eq!(feats.features().dim(), (3, FEATURE_DIM));
        assert!(feats.features().iter().all(|v| v.is_finite()));
        assert_eq!(feats.rotations(ArmBone::LeftHand).map(|r| r.len()), Some(3));
        // The real file survives a write/read round trip (in memory only).
        let back = Bvh::parse(&bvh.to_bvh_string()).expect("rewritten ZEGGS parses");
        assert_same_motion(&bvh, &back, 1e-5);
    }
    let (lo, hi) = range(&all_flex);
    eprintln!(
        "ZEGGS start poses: elbow flexion {lo:.1}°..{hi:.1}° over {} arm-frames",
        all_flex.len()
    );
}

#[test]
#[ignore = "needs GESTUS_DATA_DIR: beat/1_wayne_0_1_1_smplx_retarget_first250f.bvh"]
fn beat_smplx_loads_maps_and_moves() {
    let dir = data_dir();
    let bvh = Bvh::from_file(dir.join("beat/1_wayne_0_1_1_smplx_retarget_first250f.bvh"))
        .expect("BEAT file loads");
    assert_eq!(bvh.skeleton().len(), 56);
    assert_eq!(bvh.frames(), 250);
    assert!((bvh.nominal_frame_time_s() - 1.0 / 30.0).abs() < 1e-12);
    assert_eq!(
        bvh.skeleton().translated_joints().len(),
        56,
        "6 channels on every joint"
    );
    let map = JointMap::detect(bvh.skeleton()).expect("SMPL-X map");
    assert_eq!(map.source(), "SMPL-X");
    assert_eq!(map.joint_name(ArmBone::LeftUpperArm), Some("left_shoulder"));
    assert_eq!(map.joint_name(ArmBone::RightHand), Some("right_wrist"));

    for left in [true, false] {
        let (flex, length) = elbow_stats(&bvh, &map, left);
        let (lo, hi) = range(&flex);
        eprintln!(
            "BEAT {} elbow flexion {lo:.1}°..{hi:.1}°",
            if left { "left" } else { "right" }
        );
        assert!(lo >= 0.0 && hi <= 160.0, "flexion {lo}..{hi}");
        let (llo, lhi) = range(&length);
        eprintln!("BEAT forearm length {llo:.4}..{lhi:.4} m");
        assert!(llo > 0.15 && lhi < 0.40, "forearm {llo}..{lhi} m");
    }
    // Metres, Z up in the offsets; the root's -90° Xrotation turns that to
    // Y up in the world, so the head is 0.4–0.9 m above the pelvis along
    // +Z at rest and along +Y once posed.
    let head = bvh.skeleton().index_of("head").expect("head");
    let pelvis = bvh.skeleton().index_of("pelvis").expect("pelvis");
    let skeleton = bvh.skeleton().clone();
    let rest = Bvh::rest(skeleton, bvh.frame_time_s(), 1).expect("rest pose");
    let r = rest.global_positions(0);
    let p = bvh.global_positions(0);
    let up_rest = r[head].z - r[pelvis].z;
    let up_posed = p[head].y - p[pelvis].y;
    eprintln!("BEAT head above pelvis: {up_rest:.3} m (+Z at rest), {up_posed:.3} m (+Y posed)");
    assert!((0.4..0.9).contains(&up_rest), "{up_rest}");
    assert!((0.4..0.9).contains(&up_posed), "{up_posed}");

    let feats = ArmFeatures::extract(&bvh, &map);
    // 250 frames at 30 fps = 8.333 s = 333 clock frames.
    assert_eq!(feats.features().dim(), (333, FEATURE_DIM));
    assert!(feats.features().iter().all(|v| v.is_finite()));
    // The arms move: each feature bone's rotation spans more than 10°.
    for (b, bone) in gestus_core::mocap::FEATURE_BONES.iter().enumerate() {
        let r = feats.rotations(*bone).expect("mapped");
        let spread = r
            .iter()
            .map(|q| angle_between(q, &r[0]))
            .fold(0.0f64, f64::max)
            .to_degrees();
        let angles = feats.angle_rad();
        let col = angles.column(b * 3);
        let vmax = feats
            .velocity_rad_s()
            .slice(ndarray::s![.., b * 3..b * 3 + 3])
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        eprintln!(
            "BEAT {}: spread {spread:.1}° from frame 0, angle x {:.3}..{:.3} rad, |velocity| ≤ {vmax:.2} rad/s",
            bone.vrm_name(),
            col.iter().fold(f32::INFINITY, |m, &v| m.min(v)),
            col.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v)),
        );
        assert!(spread > 10.0, "{bone:?} spread {spread}°");
        assert!(vmax < 30.0, "velocities bounded: {vmax}");
    }
    // Continuity: no jump between consecutive 40 fps rotation vectors.
    let a = feats.angle_rad();
    for k in 1..a.nrows() {
        let jump = (&a.row(k) - &a.row(k - 1))
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(jump < 0.5, "frame {k}: jump {jump} rad");
    }
    let back = Bvh::parse(&bvh.to_bvh_string()).expect("rewritten BEAT parses");
    assert_same_motion(&bvh, &back, 1e-5);
}

/// A GENEA-named skeleton at rest, `frames` frames at `fps`, with the left
/// forearm turning about its X axis at `rate` rad/s from frame 0.
fn turning_forearm(fps: f64, frames: usize, rate: f64) -> Bvh {
    let rot = |order: &str| -> Vec<Channel> {
        order
            .split_whitespace()
            .map(|c| Channel::parse(c).expect("channel"))
            .collect()
    };
    let names = [
        (
            "Hips",
            None,
            "Xposition Yposition Zposition Zrotation Yrotation Xrotation",
        ),
        ("LeftArm", Some(0), "Zrotation Xrotation Yrotation"),
        ("LeftForeArm", Some(1), "Xrotation Yrotation Zrotation"),
        ("LeftHand", Some(2), "Zrotation Yrotation Xrotation"),
        ("RightArm", Some(0), "Zrotation Yrotation Xrotation"),
        ("RightForeArm", Some(4), "Yrotation Xrotation Zrotation"),
    ];
    let joints = names
        .iter()
        .map(|(n, p, ch)| Joint {
            name: (*n).into(),
            parent: *p,
            offset: Vector3::new(0.0, 25.0, 0.0),
            channels: rot(ch),
        })
        .collect();
    let skeleton = Skeleton::new(joints, vec![]).expect("skeleton");
    let mut bvh = Bvh::rest(skeleton, 1.0 / fps, frames).expect("rest");
    for f in 0..frames {
        bvh.rotations_mut(f)[2] =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rate * f as f64 / fps);
    }
    // Through the file format, as the corpus would read it.
    Bvh::parse(&bvh.to_bvh_string()).expect("written file parses")
}

#[test]
fn features_resample_any_rate_to_the_40fps_clock() {
    for fps in [30.0, 60.0, 120.0, 50.0] {
        let rate = 1.5;
        let frames = (3.0 * fps) as usize;
        let bvh = turning_forearm(fps, frames, rate);
        let map = JointMap::detect(bvh.skeleton()).expect("map");
        let feats = ArmFeatures::extract(&bvh, &map);
        assert_eq!(feats.frames(), 120, "{fps} fps: 3 s is 120 clock frames");
        assert_eq!(feats.frame_time_s(), 0.025);
        assert_eq!(
            feats.bones().len(),
            5,
            "four feature bones plus the left hand"
        );
        let last_t = (frames - 1) as f64 / fps;
        let angle = feats.angle_rad();
        let vel = feats.velocity_rad_s();
        for k in 0..feats.frames() {
            let t = gestus_core::clock::frame_centre_s(k as u64).min(last_t);
            // leftLowerArm is feature bone 1: columns 3..6 and 15..18.
            assert!(
                (angle[[k, 3]] as f64 - rate * t).abs() < 1e-5,
                "{fps} fps frame {k}"
            );
            assert!(angle[[k, 4]].abs() < 1e-6 && angle[[k, 5]].abs() < 1e-6);
            for c in [0, 1, 2, 6, 7, 8, 9, 10, 11] {
                assert!(angle[[k, c]].abs() < 1e-6, "still bones stay at rest");
            }
            // Away from the clamped end the velocity is the turn rate.
            if t + 0.05 < last_t && k > 0 {
                assert!(
                    (vel[[k, 3]] as f64 - rate).abs() < 1e-3,
                    "{fps} fps frame {k}: {}",
                    vel[[k, 3]]
                );
            }
        }
        let q = feats.rotations(ArmBone::LeftLowerArm).expect("mapped");
        let want = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rate * 0.025);
        assert!(angle_between(&q[0], &want) < 1e-6);
    }
}

#[test]
fn features_stay_continuous_past_half_a_turn() {
    // About 4.5 rad (256°) in 3 s: a short-arc log would jump at π.
    let bvh = turning_forearm(60.0, 180, 1.5);
    let map = JointMap::detect(bvh.skeleton()).expect("map");
    let feats = ArmFeatures::extract(&bvh, &map);
    let angle = feats.angle_rad();
    let last = angle[[feats.frames() - 1, 3]];
    assert!((last - 4.475).abs() < 1e-3, "{last}");
    for k in 1..feats.frames() {
        assert!(
            (angle[[k, 3]] - angle[[k - 1, 3]]).abs() < 0.04,
            "frame {k}"
        );
    }
}
