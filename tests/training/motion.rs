//! The arm-motion figures of `eval::motion` on real co-speech motion
//! capture: ZEGGS take 067 (style Speech) as UnifiedGesture committed it,
//! with its arm relabelling undone (below), against the figures issue 20
//! quotes for the same take; and BEAT2 speaker scott's SMPL-X take.

use gestus_core::mocap::{read_motion, Axis, Bvh, Channel, EulerOrder, JointMap, Skeleton};
use gestus_train::eval::motion::{ArmTracks, MotionStats};
use nalgebra::Vector3;

use crate::common::data_dir;

/// The take as UnifiedGesture committed it, under `GESTUS_DATA_DIR`.
const UNIFIED_067: &str = "realmocap/zeggs_067/067_Speech_2_x_1_0.unifiedgesture.bvh";

/// Undoes the T-pose relabelling UnifiedGesture's `process_T_pose` applied
/// to the arms (the data's PROVENANCE describes it; the relabelling moves
/// Euler channels, it is not a rotation, so it is undone on the file's
/// angles, not on quaternions). Channels are `Z Y X`; with `(z, y, x)` the
/// committed angles:
/// - `RightShoulder` was `(z − 90, x, −y)`, every joint below it
///   `(z, x, −y)`, offsets `(−y, x, z)`;
/// - `LeftShoulder` was `(z + 90, −x, y)`, every joint below it
///   `(z, −x, y)`, offsets `(y, −x, z)`;
/// - except the zero-length leaves `RightArmEnd` / `LeftArmEnd`, left as
///   they are (they carry nothing the figures use).
fn restore_unified_zeggs(text: &str) -> Bvh {
    let committed = Bvh::parse(text).expect("the committed take parses");
    let skeleton = committed.skeleton();
    let side_of = |j: usize| -> Option<(f64, bool)> {
        let name = skeleton.joints()[j].name.as_str();
        if name.ends_with("ArmEnd") && !name.ends_with("ForeArmEnd") {
            return None;
        }
        for (shoulder, sign) in [("RightShoulder", 1.0), ("LeftShoulder", -1.0)] {
            let s = skeleton.index_of(shoulder).expect("ZEGGS shoulders");
            if skeleton.is_ancestor(s, j) {
                return Some((sign, j == s));
            }
        }
        None
    };
    let mut joints = skeleton.joints().to_vec();
    for (j, joint) in joints.iter_mut().enumerate() {
        if let Some((sign, false)) = side_of(j) {
            let n = joint.offset;
            joint.offset = Vector3::new(sign * n.y, -sign * n.x, n.z);
        }
    }
    let restored = Skeleton::new(joints, skeleton.end_sites().to_vec()).unwrap();

    let motion: Vec<Vec<f64>> = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("Frame Time"))
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(motion.len(), committed.frames());
    let mut out = Bvh::rest(restored.clone(), committed.frame_time_s(), motion.len()).unwrap();
    for (f, values) in motion.iter().enumerate() {
        let mut at = 0;
        for (j, joint) in restored.joints().iter().enumerate() {
            let mut t = joint.offset;
            let mut angles = Vec::with_capacity(3);
            let mut axes = Vec::with_capacity(3);
            for &c in &joint.channels {
                match c {
                    Channel::Position(a) => t[a.index()] = values[at],
                    Channel::Rotation(a) => {
                        axes.push(a);
                        angles.push(values[at]);
                    }
                }
                at += 1;
            }
            out.set_local_translation(f, j, t);
            if let &[a, b, c] = axes.as_slice() {
                let [z, y, x] = [angles[0], angles[1], angles[2]];
                let zyx = match side_of(j) {
                    None => [z, y, x],
                    Some((sign, shoulder)) => {
                        assert_eq!([a, b, c], [Axis::Z, Axis::Y, Axis::X]);
                        let z = if shoulder { z + sign * 90.0 } else { z };
                        [z, -sign * x, sign * y]
                    }
                };
                let order = EulerOrder::new([a, b, c]).unwrap();
                out.rotations_mut(f)[j] = order.to_quaternion(zyx.map(f64::to_radians));
            }
        }
    }
    out
}

#[test]
#[ignore = "needs GESTUS_DATA_DIR: realmocap/zeggs_067/067_Speech_2_x_1_0.unifiedgesture.bvh"]
fn zeggs_067_moves_at_the_speeds_the_issue_measured() {
    let path = data_dir().join(UNIFIED_067);
    let text = std::fs::read_to_string(&path).unwrap();
    let bvh = restore_unified_zeggs(&text);
    let map = JointMap::detect(bvh.skeleton()).unwrap();
    let tracks = ArmTracks::from_bvh(&bvh, &map, None).unwrap();
    let s = MotionStats::from_tracks(&tracks);
    eprintln!("{s:#?}");
    assert_eq!(s.frames, 2065);
    assert_eq!(s.fps, 30.0);
    // The issue's figures for the restored take, which its rounding holds
    // to 1 % (this port of the restore and the reference one give the same
    // figures to the last digit printed).
    let near = |got: f64, want: f64, what: &str| {
        assert!(
            (got - want).abs() <= 0.01 * want,
            "{what}: {got:.3}, the issue has {want}"
        );
    };
    near(s.hand_m_s.p50, 0.32, "hand p50");
    near(s.hand_m_s.p90, 1.36, "hand p90");
    near(s.hand_m_s.p99, 2.82, "hand p99");
    near(s.upper_arm_deg_s.p90, 224.0, "upper arm p90");
    near(s.upper_arm_deg_s.p99, 714.0, "upper arm p99");
    near(s.forearm_deg_s.p90, 185.0, "forearm p90");
    near(s.forearm_deg_s.p99, 724.0, "forearm p99");
    assert!(
        (s.peaks_per_minute - 78.0).abs() < 1.0,
        "peaks per minute: {:.1}, the issue has 78",
        s.peaks_per_minute
    );
}

/// BEAT2's take, under `GESTUS_DATA_DIR`.
const BEAT2_SCOTT: &str = "realmocap/beat2_scott/2_scott_0_1_1.npz";

#[test]
#[ignore = "needs GESTUS_DATA_DIR: realmocap/beat2_scott/2_scott_0_1_1.npz"]
fn beat2_scott_moves_at_the_speeds_the_issue_measured() {
    let bvh = read_motion(data_dir().join(BEAT2_SCOTT))
        .unwrap_or_else(|e| panic!("GESTUS_DATA_DIR's BEAT2 take: {e}"));
    let map = JointMap::detect(bvh.skeleton()).unwrap();
    assert_eq!(map.source(), "SMPL-X");
    let tracks = ArmTracks::from_bvh(&bvh, &map, None).unwrap();
    let s = MotionStats::from_tracks(&tracks);
    eprintln!("{s:#?}");
    assert_eq!(s.frames, 1906);
    assert_eq!(s.fps, 30.0);
    // Angular speeds are the file's own rotations, independent of the
    // template's bone lengths: the issue's figures to 1 %.
    let near = |got: f64, want: f64, tolerance: f64, what: &str| {
        assert!(
            (got - want).abs() <= tolerance * want,
            "{what}: {got:.3}, the issue has {want}"
        );
    };
    near(s.upper_arm_deg_s.p90, 107.0, 0.01, "upper arm p90");
    near(s.upper_arm_deg_s.p99, 196.0, 0.01, "upper arm p99");
    near(s.forearm_deg_s.p90, 177.0, 0.01, "forearm p90");
    near(s.forearm_deg_s.p99, 346.0, 0.01, "forearm p99");
    // Hand speeds scale with the arm's length, which the file does not
    // store (SMPL-X's body model and the speaker's `betas` would give it):
    // on gestus's template they come out below the issue's figures, whose
    // skeleton is not known. Held loosely, so a wrong template shows.
    near(s.hand_m_s.p50, 0.44, 0.15, "hand p50");
    near(s.hand_m_s.p90, 1.19, 0.15, "hand p90");
    near(s.hand_m_s.p99, 2.15, 0.15, "hand p99");
    near(s.peaks_per_minute, 87.0, 0.15, "peaks per minute");
}
