//! `gestus motion-stats` end to end: the table (and the ratios with
//! `--against`), the SVG, an SMPL-X `.npz` read on the template, and one
//! line of error naming the file for a missing file, a file that is not BVH
//! or `.npz` and a skeleton without arms.

use std::path::{Path, PathBuf};

use gestus_core::mocap::{Axis, Bvh, Channel, EndSite, Joint, Skeleton};
use nalgebra::{UnitQuaternion, Vector3};

use crate::common::{gestus, SPEECH_WAV};
use crate::npz;

/// Hips → Spine → {Left,Right}Shoulder → Arm → ForeArm → Hand in cm, 2 s at
/// 40 fps, both upper arms turning at `deg_s` about Z.
fn write_motion(path: &Path, names: [&str; 4], deg_s: f64) {
    let rot = vec![
        Channel::Rotation(Axis::Z),
        Channel::Rotation(Axis::Y),
        Channel::Rotation(Axis::X),
    ];
    let joint = |name: String, parent, offset: [f64; 3]| Joint {
        name,
        parent,
        offset: Vector3::from(offset),
        channels: rot.clone(),
    };
    let mut joints = vec![
        joint("Hips".into(), None, [0.0, 100.0, 0.0]),
        joint("Spine".into(), Some(0), [0.0, 30.0, 0.0]),
    ];
    let mut ends = Vec::new();
    for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
        let mut parent = 1;
        for (k, name) in names.iter().enumerate() {
            let offset = match k {
                0 => [5.0 * x, 15.0, 0.0],
                1 => [10.0 * x, 0.0, 0.0],
                2 => [30.0 * x, 0.0, 0.0],
                _ => [25.0 * x, 0.0, 0.0],
            };
            joints.push(joint(format!("{side}{name}"), Some(parent), offset));
            parent = joints.len() - 1;
        }
        ends.push(EndSite {
            parent,
            offset: Vector3::new(8.0 * x, 0.0, 0.0),
        });
    }
    let skeleton = Skeleton::new(joints, ends).unwrap();
    let arms: Vec<usize> = ["LeftArm", "RightArm"]
        .iter()
        .filter_map(|n| skeleton.index_of(n))
        .collect();
    let mut bvh = Bvh::rest(skeleton, 0.025, 80).unwrap();
    for f in 0..80 {
        let q = UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            (deg_s * f as f64 * 0.025).to_radians(),
        );
        for &j in &arms {
            bvh.rotations_mut(f)[j] = q;
        }
    }
    bvh.write_file(path).unwrap();
}

const ARMS: [&str; 4] = ["Shoulder", "Arm", "ForeArm", "Hand"];

fn table_row<'a>(stdout: &'a str, figure: &str) -> Vec<&'a str> {
    let line = stdout
        .lines()
        .find(|l| l.starts_with(&format!("| {figure} |")))
        .unwrap_or_else(|| panic!("no row {figure}: {stdout}"));
    line.trim_matches('|')
        .split('|')
        .map(str::trim)
        .skip(1)
        .collect()
}

#[test]
fn motion_stats_prints_the_figures_the_ratios_and_writes_the_svg() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, svg) = (
        dir.path().join("a.bvh"),
        dir.path().join("b.bvh"),
        dir.path().join("out.svg"),
    );
    write_motion(&a, ARMS, 90.0);
    write_motion(&b, ARMS, 45.0);

    let (code, stdout, stderr) = gestus(&["motion-stats", a.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.starts_with("| figure |"), "{stdout}");
    for p in ["p50", "p90", "p99"] {
        let row = table_row(&stdout, &format!("upper-arm angular speed {p} (°/s)"));
        assert_eq!(row, ["90.0"], "{stdout}");
        let row = table_row(&stdout, &format!("forearm angular speed {p} (°/s)"));
        assert_eq!(row, ["0.0"], "{stdout}");
    }
    // The wrist, 55 cm from the shoulder, swings at 90 °/s: 0.86 m/s.
    assert_eq!(table_row(&stdout, "hand speed p50 (m/s)"), ["0.86"]);

    let (code, stdout, stderr) = gestus(&[
        "motion-stats",
        a.to_str().unwrap(),
        "--against",
        b.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(
        table_row(&stdout, "upper-arm angular speed p90 (°/s)"),
        ["90.0", "45.0", "2.00"],
        "{stdout}"
    );
    assert_eq!(
        table_row(&stdout, "hand speed p99 (m/s)"),
        ["0.86", "0.43", "2.00"],
        "{stdout}"
    );
    let header = stdout.lines().next().unwrap();
    assert!(header.contains("a.bvh") && header.contains("b.bvh") && header.ends_with("A/B |"));

    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(200)]);
    assert!(text.trim_end().ends_with("</svg>"));
    for series in [
        "hand speed (m/s)",
        "upper-arm angular speed",
        "forearm angular speed",
        "left wrist height",
        "right wrist forward",
    ] {
        assert!(text.contains(series), "the SVG has {series}");
    }
    assert!(text.matches("a.bvh").count() >= 4, "A's series and strip");
    assert!(text.matches("b.bvh").count() >= 4, "B's series and strip");
}

#[test]
fn motion_stats_reads_what_synth_writes() {
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("arms.bvh");
    let (code, _, stderr) = gestus(&["synth", SPEECH_WAV, "--out", bvh.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, stderr) = gestus(&["motion-stats", bvh.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(table_row(&stdout, "frames (fps)"), ["240 (40)"]);
    for figure in ["hand speed p90 (m/s)", "upper-arm angular speed p90 (°/s)"] {
        let v: f64 = table_row(&stdout, figure)[0].parse().unwrap();
        assert!(v > 0.0 && v.is_finite(), "{figure} {v}: {stdout}");
    }
}

#[test]
fn motion_stats_reads_smplx_npz_on_the_template() {
    let dir = tempfile::tempdir().unwrap();
    let take = dir.path().join("2_scott_0_1_1.npz");
    npz::write_smplx(&take, 30, &npz::arms_turning(60, 30.0, 90.0));
    let b = dir.path().join("b.bvh");
    write_motion(&b, ARMS, 45.0);
    let (code, stdout, stderr) = gestus(&[
        "motion-stats",
        take.to_str().unwrap(),
        "--against",
        b.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(table_row(&stdout, "frames (fps)")[0], "60 (30)", "{stdout}");
    assert_eq!(
        table_row(&stdout, "upper-arm angular speed p50 (°/s)"),
        ["90.0", "45.0", "2.00"],
        "{stdout}"
    );
    // The template's wrist is 51.4 cm from the shoulder joint, 51.35 cm
    // off the turning axis: 0.8066 m/s at 90 °/s.
    assert_eq!(
        table_row(&stdout, "hand speed p50 (m/s)")[0],
        "0.81",
        "{stdout}"
    );

    let zip_of_nothing = dir.path().join("empty.npz");
    std::fs::write(&zip_of_nothing, npz::npz(&[])).unwrap();
    assert_clear_error(
        &["motion-stats", zip_of_nothing.to_str().unwrap()],
        &zip_of_nothing,
        "no `poses` array",
    );
    let not_zip = dir.path().join("notes.npz");
    std::fs::write(&not_zip, "these are not motions\n").unwrap();
    assert_clear_error(
        &["motion-stats", not_zip.to_str().unwrap()],
        &not_zip,
        "not a readable .npz",
    );
}

/// A failed run: exit 1, nothing on stdout, one line naming `path` and
/// saying `what`.
fn assert_clear_error(args: &[&str], path: &Path, what: &str) {
    let (code, stdout, stderr) = gestus(args);
    assert_eq!(code, 1, "exit code for {what}; stderr: {stderr}");
    assert!(stdout.is_empty(), "stdout for {what}: {stdout}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains(&path.display().to_string()),
        "names the file: {stderr}"
    );
    assert!(stderr.contains(what), "says {what}: {stderr}");
}

#[test]
fn motion_stats_refuses_bad_input_in_one_line_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.bvh");
    write_motion(&good, ARMS, 90.0);

    let missing: PathBuf = dir.path().join("missing.bvh");
    let p = missing.to_str().unwrap();
    assert_clear_error(&["motion-stats", p], &missing, "cannot read");
    assert_clear_error(
        &["motion-stats", good.to_str().unwrap(), "--against", p],
        &missing,
        "cannot read",
    );

    let text = dir.path().join("notes.bvh");
    std::fs::write(&text, "these are not motions\n").unwrap();
    assert_clear_error(&["motion-stats", text.to_str().unwrap()], &text, "line 1");

    let no_arms = dir.path().join("no_arms.bvh");
    write_motion(&no_arms, ["Collar", "Upper", "Lower", "Paw"], 90.0);
    assert_clear_error(
        &["motion-stats", no_arms.to_str().unwrap()],
        &no_arms,
        "no arm joints",
    );

    let (code, _, stderr) = gestus(&["motion-stats", good.to_str().unwrap(), "--units", "mm"]);
    assert_eq!(code, 2, "a bad flag is clap's usage error: {stderr}");
    assert!(stderr.contains("unknown units `mm`"), "{stderr}");
}
