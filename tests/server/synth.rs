//! `gestus synth` and the `Pipeline` under it: one frame per audio frame,
//! a loadable BVH, identical frames whatever the chunking, different frames
//! for different speech, and bounded joint motion between frames.

use std::process::Command;

use crate::common::SPEECH_WAV;
use gestus_core::animation::{Frame, MAX_JOINT_SPEED_DEG_PER_S};
use gestus_core::hsmm::Structure;
use gestus_core::mocap::Bvh;
use gestus_core::model::{EmissionWeight, Model};
use gestus_core::pipeline::{Pipeline, PipelineConfig};
use gestus_train::corpus::speech::{synthesise, Voice};

/// Largest rotation of any arm joint between consecutive frames, degrees:
/// the animator's speed limit (`MAX_JOINT_SPEED_DEG_PER_S`, 720°/s, 18° per
/// frame; measured here: 18.0°, reached on 16 of 1179 frames — without the
/// limit the blend at unit boundaries and fast playback gave 33°), plus
/// 0.05° for the frames' `f32` quaternions.
const MAX_JOINT_STEP_DEG: f64 = MAX_JOINT_SPEED_DEG_PER_S * 0.025 + 0.05;

fn run(samples: &[f32], chunks: &[usize], structure: &str) -> Vec<String> {
    run_with(
        &Model::default_model().unwrap(),
        None,
        samples,
        chunks,
        structure,
    )
}

fn run_with(
    model: &Model,
    emission_weight: Option<f64>,
    samples: &[f32],
    chunks: &[usize],
    structure: &str,
) -> Vec<String> {
    let config = PipelineConfig {
        sample_rate_hz: 16_000,
        channels: 1,
        structure: structure.parse::<Structure>().unwrap(),
        lag_frames: 20,
        affect: None,
        emission_weight,
    };
    let mut p = Pipeline::new(model, &config).unwrap();
    let mut out = Vec::new();
    let mut rest = samples;
    let mut i = 0;
    while !rest.is_empty() {
        let n = chunks[i % chunks.len()].min(rest.len());
        p.push_f32(&rest[..n], &mut |f: &Frame| {
            out.push(serde_json::to_string(f).unwrap())
        })
        .unwrap();
        rest = &rest[n..];
        i += 1;
    }
    p.finish(&mut |f: &Frame| out.push(serde_json::to_string(f).unwrap()))
        .unwrap();
    out
}

fn quats(frame: &str) -> Vec<[f64; 4]> {
    let v: serde_json::Value = serde_json::from_str(frame).unwrap();
    v["bones"]
        .as_object()
        .unwrap()
        .values()
        .map(|q| {
            let a = q.as_array().unwrap();
            [0, 1, 2, 3].map(|i| a[i].as_f64().unwrap())
        })
        .collect()
}

#[test]
fn one_frame_per_audio_frame_whatever_the_chunking() {
    let u = synthesise(8.0, &Voice::default(), &[], 11);
    let whole = run(&u.samples, &[usize::MAX], "p|ahat");
    assert_eq!(whole.len(), 320);
    for (k, f) in whole.iter().enumerate() {
        let v: serde_json::Value = serde_json::from_str(f).unwrap();
        assert_eq!(v["seq"].as_u64(), Some(k as u64));
    }
    assert_eq!(run(&u.samples, &[1, 7, 333, 4000, 17], "p|ahat"), whole);
}

#[test]
fn different_speech_moves_the_arms_differently_and_the_same_speech_the_same() {
    let a = synthesise(10.0, &Voice::default(), &[], 1);
    let loud = Voice {
        base_f0_hz: 220.0,
        range_st: 9.0,
        loudness: 0.8,
        syllable_rate_hz: 5.0,
    };
    let b = synthesise(10.0, &loud, &[], 2);
    let fa = run(&a.samples, &[640], "p");
    let fb = run(&b.samples, &[640], "p");
    assert_eq!(fa, run(&a.samples, &[640], "p"), "not deterministic");
    let differing = fa.iter().zip(&fb).filter(|(x, y)| x != y).count();
    assert!(
        differing > fa.len() / 2,
        "only {differing} of {} frames differ",
        fa.len()
    );
    // The arms move over time: not a constant output.
    let first = quats(&fa[0]);
    assert!(fa.iter().any(|f| quats(f) != first));
}

#[test]
fn no_joint_jumps_between_consecutive_frames() {
    let u = synthesise(30.0, &Voice::default(), &[], 5);
    let frames = run(&u.samples, &[400], "p|ahat");
    let mut worst = 0.0f64;
    for w in frames.windows(2) {
        for (p, q) in quats(&w[0]).iter().zip(quats(&w[1])) {
            let dot: f64 = p
                .iter()
                .zip(&q)
                .map(|(a, b)| a * b)
                .sum::<f64>()
                .abs()
                .min(1.0);
            worst = worst.max(2.0 * dot.acos().to_degrees());
        }
    }
    println!("largest joint step between frames: {worst:.2}°");
    assert!(worst <= MAX_JOINT_STEP_DEG, "{worst:.1}° in one frame");
}

#[test]
fn synth_writes_a_bvh_labels_and_frames() {
    let dir = tempfile::tempdir().unwrap();
    let sample = SPEECH_WAV;
    let bvh = dir.path().join("arms.bvh");
    let labels = dir.path().join("labels.csv");
    let frames = dir.path().join("frames.jsonl");
    let out = Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(["synth", sample, "--out", bvh.to_str().unwrap()])
        .args([
            "--labels",
            labels.to_str().unwrap(),
            "--frames",
            frames.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let motion = Bvh::from_file(&bvh).unwrap();
    assert_eq!(motion.frames(), 240, "six seconds at 40 fps");
    assert!((motion.frame_time_s() - 0.025).abs() < 1e-6);
    let csv = std::fs::read_to_string(&labels).unwrap();
    assert!(csv.starts_with("frame,t,class\n"));
    assert_eq!(csv.lines().count(), 241);
    assert_eq!(
        std::fs::read_to_string(&frames).unwrap().lines().count(),
        240
    );
    // Offline decoding writes the same number of frames.
    let out = Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(["synth", sample, "--out", bvh.to_str().unwrap(), "--offline"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(Bvh::from_file(&bvh).unwrap().frames(), 240);
}

#[test]
fn synth_refuses_bad_input_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("arms.bvh");
    let missing = dir.path().join("missing.wav");
    let sample = SPEECH_WAV;
    for args in [
        vec![
            "synth",
            missing.to_str().unwrap(),
            "--out",
            bvh.to_str().unwrap(),
        ],
        vec![
            "synth",
            sample,
            "--out",
            bvh.to_str().unwrap(),
            "--affect",
            "2,0,0",
        ],
        vec![
            "synth",
            sample,
            "--out",
            bvh.to_str().unwrap(),
            "--structure",
            "p|x",
        ],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_gestus"))
            .args(&args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        assert_ne!(out.status.code(), Some(101), "{args:?} panicked");
    }
}

/// The documented `--affect A,V,D` form, negative values included, and a
/// clear error for a wrong count (regression: clap took `A,V,D` as one of
/// three required arguments and refused it).
#[test]
fn synth_takes_affect_as_three_comma_separated_values() {
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("arms.bvh");
    let sample = SPEECH_WAV;
    let run = |affect: &str| {
        Command::new(env!("CARGO_BIN_EXE_gestus"))
            .args([
                "synth",
                sample,
                "--out",
                bvh.to_str().unwrap(),
                "--affect",
                affect,
            ])
            .output()
            .unwrap()
    };
    let ok = run("-0.5,0,0.3");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(std::fs::metadata(&bvh).unwrap().len() > 0);
    let short = run("0.5,0");
    assert_eq!(short.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&short.stderr);
    assert!(stderr.contains("three values"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
}

/// A model's stored emission weight is what a stream decodes with unless
/// the stream names one; naming 1 is the paper's eq. (2), the same frames
/// as a model with no weights stored; a weight out of (0, 1] is refused.
#[test]
fn the_stored_emission_weight_serves_and_one_is_eq_2() {
    let u = synthesise(12.0, &Voice::default(), &[], 3);
    let mut plain = Model::default_model().unwrap();
    plain.emission_weights.clear();
    let mut weighted = plain.clone();
    weighted.emission_weights = vec![EmissionWeight {
        structure: Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
        weight: 0.12,
    }];
    let eq2 = run_with(&plain, None, &u.samples, &[usize::MAX], "p|ahat");
    assert_eq!(
        run_with(&weighted, Some(1.0), &u.samples, &[usize::MAX], "p|ahat"),
        eq2
    );
    let stored = run_with(&weighted, None, &u.samples, &[usize::MAX], "p|ahat");
    assert_eq!(
        run_with(&weighted, Some(0.12), &u.samples, &[usize::MAX], "p|ahat"),
        stored
    );
    assert_ne!(stored, eq2, "the weight changes the decoding");
    // `p|Ahat` decodes with `p|ahat`'s weight: the same joint mixtures.
    assert_eq!(weighted.emission_weight("p|Ahat".parse().unwrap()), 0.12);
    assert_eq!(weighted.emission_weight(Structure::Prosody), 1.0);
    for bad in [0.0, -0.5, 1.5, f64::NAN] {
        let config = PipelineConfig {
            sample_rate_hz: 16_000,
            channels: 1,
            structure: Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
            lag_frames: 20,
            affect: None,
            emission_weight: Some(bad),
        };
        let err = Pipeline::new(&weighted, &config).err().expect("refused");
        assert!(err.to_string().contains("emission weight"), "{err}");
    }
}

/// `--skeleton`: the Mixamo and VRM files read back through the BVH reader
/// with every frame, their arm joints detected under the target's names and
/// the rest of the body at rest; `model` is the default output byte for
/// byte; an unknown profile is one clear line naming the valid ones.
#[test]
fn synth_writes_the_chosen_skeleton() {
    use gestus_core::mocap::{ArmBone, JointMap};

    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let path = dir.path().join(format!("{name}.bvh"));
        let out = Command::new(env!("CARGO_BIN_EXE_gestus"))
            .args(["synth", SPEECH_WAV, "--out", path.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap();
        (path, out)
    };
    for (profile, upper, forearm, hand) in [
        (
            "mixamo",
            "mixamorig:LeftArm",
            "mixamorig:LeftForeArm",
            "mixamorig:RightHand",
        ),
        ("vrm", "leftUpperArm", "leftLowerArm", "rightHand"),
        ("UE5", "upperarm_l", "lowerarm_l", "hand_r"),
    ] {
        let (path, out) = run(profile, &["--skeleton", profile]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let motion = Bvh::from_file(&path).unwrap();
        assert_eq!(motion.frames(), 240, "{profile}: six seconds at 40 fps");
        let map = JointMap::detect(motion.skeleton()).unwrap();
        assert_eq!(map.joint_name(ArmBone::LeftUpperArm), Some(upper));
        assert_eq!(map.joint_name(ArmBone::LeftLowerArm), Some(forearm));
        assert_eq!(map.joint_name(ArmBone::RightHand), Some(hand));
        let arms: Vec<usize> = map.bones().map(|(_, j)| j).collect();
        let mut moved = false;
        for f in 0..motion.frames() {
            for (j, q) in motion.rotations(f).iter().enumerate() {
                if arms.contains(&j) {
                    moved |= q.angle() > 0.1;
                } else {
                    assert!(q.angle() < 1e-9, "{profile}: joint {j} moves");
                }
            }
        }
        assert!(moved, "{profile}: the arms never move");
    }
    let (default, _) = run("default", &[]);
    let (model, out) = run("model", &["--skeleton", "model"]);
    assert!(out.status.success());
    assert_eq!(
        std::fs::read(default).unwrap(),
        std::fs::read(model).unwrap()
    );
    let (_, out) = run("bad", &["--skeleton", "blender"]);
    assert!(!out.status.success());
    assert_ne!(out.status.code(), Some(101), "panicked");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("unknown skeleton profile `blender`")
            && stderr.contains("model, vrm, vrm0, unity, mixamo, ue5"),
        "{stderr}"
    );
}
