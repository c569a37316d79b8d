//! Signals with known answers, shared by the integration tests.
#![allow(dead_code)]

use gestus_core::prosody::{ProsodyExtractor, ProsodyFrame, ProsodyParams};
use std::f64::consts::PI;
use std::path::PathBuf;

pub const SR: f64 = 16_000.0;

/// The repository's sample speech (16 kHz mono 16-bit, 6 s).
pub const SPEECH_WAV: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/speech.wav");

pub use gestus_core::rng::SeededRng;

/// `seconds` of a sum of harmonics `k·f0` with amplitudes `amps[k-1]`.
pub fn harmonics(f0_hz: f64, amps: &[f64], seconds: f64, rate: f64) -> Vec<f32> {
    let n = (seconds * rate) as usize;
    (0..n)
        .map(|i| {
            let t = i as f64 / rate;
            amps.iter()
                .enumerate()
                .map(|(k, a)| a * (2.0 * PI * f0_hz * (k + 1) as f64 * t).sin())
                .sum::<f64>() as f32
        })
        .collect()
}

pub fn tone(f0_hz: f64, amplitude: f64, seconds: f64, rate: f64) -> Vec<f32> {
    harmonics(f0_hz, &[amplitude], seconds, rate)
}

pub fn white_noise(amplitude: f64, seconds: f64, seed: u64) -> Vec<f32> {
    let mut rng = SeededRng::new(seed);
    (0..(seconds * SR) as usize)
        .map(|_| (amplitude * (2.0 * rng.uniform() - 1.0)) as f32)
        .collect()
}

/// Runs 16 kHz audio through a default extractor in one call.
pub fn prosody(x: &[f32]) -> Vec<ProsodyFrame> {
    let mut e = ProsodyExtractor::new(ProsodyParams::default());
    let mut out = Vec::new();
    e.process(x, &mut |f| out.push(*f));
    e.finish(&mut |f| out.push(*f));
    out
}

/// The frames away from the signal's edges (windows fully inside it).
pub fn interior(frames: &[ProsodyFrame]) -> &[ProsodyFrame] {
    &frames[2..frames.len() - 2]
}

/// Runs the built `gestus` binary: (exit code, stdout, stderr).
pub fn gestus(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(args)
        .output()
        .expect("run gestus");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The frame lines `gestus synth WAV --frames` writes, at `lag_ms`.
pub fn synth_frames(wav: &std::path::Path, lag_ms: u64) -> Vec<String> {
    synth_frames_with(wav, &["--lag-ms", &lag_ms.to_string()])
}

/// The frame lines `gestus synth WAV --frames` writes with the further
/// options `args` (`--lag-ms`, `--skeleton`, …).
pub fn synth_frames_with(wav: &std::path::Path, args: &[&str]) -> Vec<String> {
    let out = synth_files(wav, args);
    lines_of(&out.frames)
}

/// What `gestus synth` wrote, in a directory that lives as long as this.
pub struct SynthFiles {
    pub bvh: std::path::PathBuf,
    pub frames: std::path::PathBuf,
    _dir: tempfile::TempDir,
}

/// Runs `gestus synth WAV --out … --frames …` with the further options
/// `args`; fails the test if it fails.
pub fn synth_files(wav: &std::path::Path, args: &[&str]) -> SynthFiles {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames.jsonl");
    let out = dir.path().join("out.bvh");
    let mut all = vec![
        "synth",
        wav.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let (code, _, err) = gestus(&all);
    assert_eq!(code, 0, "{err}");
    SynthFiles {
        bvh: out,
        frames,
        _dir: dir,
    }
}

/// A text file's lines.
pub fn lines_of(path: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

/// The folder `GESTUS_DATA_DIR` names, which holds the real corpora the
/// repository does not ship (`zeggs/`, `beat/`, …); the tests that read it
/// are `#[ignore]`d, and fail when run without it.
pub fn data_dir() -> PathBuf {
    let dir = std::env::var_os("GESTUS_DATA_DIR")
        .map(PathBuf::from)
        .expect(
            "this test reads real data: set GESTUS_DATA_DIR to the folder holding zeggs/ and beat/",
        );
    assert!(
        dir.is_dir(),
        "GESTUS_DATA_DIR={} is not a folder",
        dir.display()
    );
    dir
}
