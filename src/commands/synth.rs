//! `gestus synth`: a speech file through the streaming pipeline the server
//! runs (or, `offline`, decoded whole), written as BVH, optionally with
//! every frame as JSON lines and the gesture class per frame as CSV. With
//! `--skeleton P` the frames and the BVH are on the retargeting profile
//! `P`'s skeleton ([`gestus_core::retarget`]); the default, `model`, is the
//! model's own.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::output::too_short;
use gestus_core::animation::quaternion_from_xyzw;
use gestus_core::animation::Frame;
use gestus_core::audio::wav::WavSource;
use gestus_core::clock::{frame_centre_s, frames_for_ms, frames_in, FPS};
use gestus_core::hsmm::Structure;
use gestus_core::mocap::{Bvh, Skeleton};
use gestus_core::model::EmissionWeight;
use gestus_core::pipeline::{Pipeline, PipelineConfig, MAX_LAG_MS};
use gestus_core::retarget::{Profile, Retargeter};

/// The options of `gestus synth`.
#[derive(clap::Args)]
pub struct SynthArgs {
    /// The speech file (WAV).
    input: PathBuf,
    /// The BVH to write: the --skeleton profile's skeleton (default the
    /// model's own), arms animated, the rest at rest.
    #[arg(long)]
    out: PathBuf,
    /// Also write every frame as JSON lines (the wire protocol's `frame`).
    #[arg(long)]
    frames: Option<PathBuf>,
    /// Also write the gesture class per frame as CSV (`frame,t,class`).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Emission structure: p, a, ap, p|a, p|ahat, p|A, …
    #[arg(long, default_value = "p|ahat")]
    structure: Structure,
    /// Decoder lag, milliseconds (0 to 10000).
    #[arg(
        long,
        default_value_t = 1000,
        allow_negative_numbers = true,
        value_parser = parse_lag_ms
    )]
    lag_ms: u64,
    /// Decode the whole file at once (the offline Viterbi path).
    #[arg(long)]
    offline: bool,
    /// Affect to use instead of the estimate, as A,V,D in [-1, 1].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    affect: Option<Vec<f32>>,
    /// The decoder's emission weight in (0, 1]: 1 is the paper's eq. (2)
    /// (default: the model's calibrated weight for the structure).
    #[arg(long, value_parser = parse_emission_weight)]
    emission_weight: Option<f64>,
    /// The skeleton to write on: model (the model's own), vrm, vrm0,
    /// unity, mixamo or ue5 (docs/retargeting.md).
    #[arg(long, default_value = "model")]
    skeleton: Profile,
    /// A model bundle (default: the built-in model).
    #[arg(long)]
    model: Option<PathBuf>,
}

/// An `--emission-weight` outside (0, 1].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmissionWeightError {
    #[error("want a number in (0, 1] (1 is the paper's eq. 2)")]
    OutOfRange,
}

/// Parses an emission weight in (0, 1].
pub fn parse_emission_weight(text: &str) -> Result<f64, EmissionWeightError> {
    text.parse::<f64>()
        .ok()
        .filter(|&w| EmissionWeight::in_range(w))
        .ok_or(EmissionWeightError::OutOfRange)
}

/// A `--lag-ms` value that is not a whole number of milliseconds from 0 to
/// [`MAX_LAG_MS`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LagError {
    #[error("want a whole number of milliseconds from 0 to {MAX_LAG_MS}")]
    OutOfRange,
}

/// Parses a decoder lag in milliseconds, 0 to [`MAX_LAG_MS`].
pub fn parse_lag_ms(text: &str) -> Result<u64, LagError> {
    text.parse::<u64>()
        .ok()
        .filter(|&ms| ms <= MAX_LAG_MS)
        .ok_or(LagError::OutOfRange)
}

/// The `--affect` values, three in [-1, 1].
fn check_affect(values: Option<&[f32]>) -> Result<Option<[f32; 3]>> {
    match values {
        None => Ok(None),
        Some(&[a, v, d]) if [a, v, d].iter().all(|x| (-1.0..=1.0).contains(x)) => {
            Ok(Some([a, v, d]))
        }
        Some(_) => anyhow::bail!("--affect takes three values in [-1, 1]"),
    }
}

/// One frame's arm joints: BVH joint name and `[x, y, z, w]`.
type BonePoses = Vec<(String, [f32; 4])>;

/// Runs the synthesis and writes its files; a one-line summary goes to
/// stderr.
pub fn run(args: &SynthArgs) -> Result<()> {
    let model = &super::model::load(args.model.as_deref())?;
    let affect = &check_affect(args.affect.as_deref())?;
    let SynthArgs {
        input,
        out,
        frames: frames_path,
        labels: labels_path,
        structure,
        lag_ms,
        offline,
        emission_weight,
        skeleton,
        ..
    } = args;
    let mut source = WavSource::open(input)?;
    let total_frames = frames_in(source.duration_s()) as usize;
    let lag_frames = if *offline {
        total_frames + 1
    } else {
        frames_for_ms(*lag_ms) as usize
    };
    let config = PipelineConfig {
        sample_rate_hz: source.sample_rate_hz(),
        channels: source.channels(),
        structure: *structure,
        lag_frames,
        affect: *affect,
        emission_weight: *emission_weight,
    };
    let mut pipeline = Pipeline::new(model, &config)?;
    let retarget = Retargeter::new(&model.skeleton, *skeleton)?;
    let mut target = retarget.frame()?;
    let mut jsonl = Vec::new();
    let mut poses: Vec<(usize, BonePoses)> = Vec::with_capacity(total_frames);
    let mut on_frame = |model_frame: &Frame| {
        retarget.retarget_frame(model_frame, &mut target);
        let f = &target;
        if frames_path.is_some() {
            jsonl.push(serde_json::to_string(f).unwrap_or_default());
        }
        poses.push((
            f.class,
            f.bones
                .iter()
                .map(|b| (b.joint.clone(), b.rotation_xyzw))
                .collect(),
        ));
    };
    let mut failure = None;
    source.stream_pcm(&mut |pcm| {
        if failure.is_none() {
            failure = pipeline.push_f32(pcm, &mut on_frame).err();
        }
    })?;
    if let Some(e) = failure {
        return Err(e).with_context(|| input.display().to_string());
    }
    pipeline
        .finish(&mut on_frame)
        .with_context(|| input.display().to_string())?;
    if poses.is_empty() {
        return Err(too_short(input));
    }
    let bvh = arm_poses_to_bvh(retarget.target().to_skeleton()?, &poses)?;
    bvh.write_file(out)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    if let Some(path) = frames_path {
        std::fs::write(path, jsonl.join("\n") + "\n")
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if let Some(path) = labels_path {
        write_labels(path, &poses)?;
    }
    eprintln!(
        "gestus: {} frames ({:.2} s), structure {structure}, lag {} frames{}, skeleton {skeleton}; wrote {}",
        poses.len(),
        poses.len() as f64 / FPS as f64,
        lag_frames,
        if *offline { " (offline)" } else { "" },
        out.display()
    );
    Ok(())
}

/// A BVH of `skeleton` at the frame rate, at rest but for the arm joints
/// each frame names (joints the skeleton lacks are skipped).
fn arm_poses_to_bvh(skeleton: Skeleton, poses: &[(usize, BonePoses)]) -> Result<Bvh> {
    let mut bvh = Bvh::rest(skeleton, 1.0 / FPS as f64, poses.len())?;
    for (k, (_, bones)) in poses.iter().enumerate() {
        for (joint, xyzw) in bones {
            if let Some(j) = bvh.skeleton().index_of(joint) {
                bvh.rotations_mut(k)[j] = quaternion_from_xyzw(*xyzw);
            }
        }
    }
    Ok(bvh)
}

/// `frame,t,class`, one row per frame.
fn write_labels(path: &Path, poses: &[(usize, BonePoses)]) -> Result<()> {
    let mut csv = String::from("frame,t,class\n");
    for (k, (class, _)) in poses.iter().enumerate() {
        csv.push_str(&format!("{k},{:.3},{class}\n", frame_centre_s(k as u64)));
    }
    std::fs::write(path, csv).with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lag_is_checked_against_its_range() {
        assert_eq!(parse_lag_ms("0").unwrap(), 0);
        assert_eq!(parse_lag_ms("10000").unwrap(), MAX_LAG_MS);
        for bad in ["-5", "10001", "1.5", "x", ""] {
            assert!(parse_lag_ms(bad).is_err(), "{bad}");
        }
    }
}
