//! Synthetic arm-feature sessions with planted gesture structure, for the
//! clustering tests and benchmark: K = 5 gesture prototypes (a right-hand
//! beat, a two-arm raise, an open-arms gesture, a left-arm point and a
//! right-arm hold), each a distinct trajectory in joint-rotation space with
//! its own duration distribution, strung together at random with short eased
//! transitions between their own start and end poses, plus noise, at 40 fps, in the mocap stage's 24-column layout
//! (L/R upper arm, L/R forearm rotation vectors, rad, then their velocities,
//! rad/s, by central differences as the mocap stage computes them).

// Shared by the integration test and the bench, each of which uses part of it.
#![allow(dead_code)]

use ndarray::Array2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Number of planted prototypes.
pub const PROTOTYPES: usize = 5;
/// Mean and standard deviation of each prototype's duration, in frames.
pub const DURATION_FRAMES: [(f64, f64); PROTOTYPES] = [
    (32.0, 5.0),
    (64.0, 10.0),
    (88.0, 12.0),
    (52.0, 8.0),
    (120.0, 16.0),
];
const ROTATION_NOISE_RAD: f64 = 0.01;
const FPS: f64 = 40.0;

// Column offsets of the rotation vectors.
const L_UPPER: usize = 0;
const R_UPPER: usize = 3;
const L_FORE: usize = 6;
const R_FORE: usize = 9;

/// One session: features (T × 24), the planted class of every frame and the
/// planted segments `(start_frame, end_frame, class)`.
pub struct PlantedSession {
    pub features: Array2<f32>,
    pub labels: Vec<usize>,
    pub segments: Vec<(usize, usize, usize)>,
}

/// Out and back: 0 at both ends, 1 in the middle.
fn bump(phase: f64) -> f64 {
    (PI * phase).sin().powi(2)
}

/// Out, hold, back: a smooth rise over the first fifth, a plateau, a fall.
fn plateau(phase: f64) -> f64 {
    let ramp = |u: f64| {
        let u = u.clamp(0.0, 1.0);
        u * u * (3.0 - 2.0 * u)
    };
    ramp(phase / 0.2).min(ramp((1.0 - phase) / 0.2))
}

/// The rotation pose (12 values, rad) of prototype `class` at `phase` ∈ [0, 1].
fn pose(class: usize, phase: f64, amplitude: f64) -> [f64; 12] {
    let mut r = [0.0; 12];
    let b = bump(phase);
    let p = plateau(phase);
    match class {
        // Beat: right forearm flicks twice while the upper arm lifts a little.
        0 => {
            r[R_UPPER] = 0.6 * b;
            r[R_UPPER + 2] = -0.4 * b;
            r[R_FORE] = 0.9 * b + 0.4 * (4.0 * PI * phase).sin() * b;
        }
        // Raise: both arms lift forward.
        1 => {
            r[L_UPPER] = 1.2 * b;
            r[R_UPPER] = 1.2 * b;
            r[L_FORE] = 0.4 * b;
            r[R_FORE] = 0.4 * b;
        }
        // Open arms: both upper arms abduct outwards.
        2 => {
            r[L_UPPER + 2] = b;
            r[R_UPPER + 2] = -b;
            r[L_UPPER + 1] = 0.3 * b;
            r[R_UPPER + 1] = -0.3 * b;
        }
        // Point: the left arm reaches forward and holds, forearm straight.
        3 => {
            r[L_UPPER] = 1.3 * p;
            r[L_UPPER + 1] = 0.4 * b;
            r[L_FORE] = -0.2 * p;
        }
        // Hold: the right arm is held out to the side, nearly still.
        _ => {
            r[R_UPPER + 1] = 0.9 * p;
            r[R_FORE + 2] = 0.6 * p;
            r[R_FORE] = 0.05 * (6.0 * PI * phase).sin() * p;
        }
    }
    let base = base_pose(class);
    let mut out = [0.0; 12];
    for c in 0..12 {
        out[c] = base[c] + amplitude * r[c];
    }
    out
}

/// Where each prototype starts and ends: the arms do not return to one
/// shared rest pose between gestures.
fn base_pose(class: usize) -> [f64; 12] {
    let mut base = [0.0; 12];
    match class {
        0 => {
            base[R_UPPER] = 0.4;
            base[R_FORE] = 0.6;
        }
        1 => {
            base[L_FORE] = 0.3;
            base[R_FORE] = 0.3;
        }
        2 => {
            base[L_UPPER] = 0.3;
            base[R_UPPER] = 0.3;
            base[L_FORE] = 0.5;
            base[R_FORE] = 0.5;
        }
        3 => {
            base[L_UPPER + 2] = 0.4;
            base[R_FORE] = 0.2;
        }
        _ => {
            base[R_UPPER + 2] = -0.4;
            base[L_FORE] = 0.2;
        }
    }
    base
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller.
    let u1 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// One session of about `seconds` seconds (whole gestures only).
pub fn planted_session(rng: &mut ChaCha8Rng, seconds: f64) -> PlantedSession {
    let target_frames = (seconds * FPS) as usize;
    let mut rotations: Vec<[f64; 12]> = Vec::new();
    let mut labels = Vec::new();
    let mut segments = Vec::new();
    while rotations.len() < target_frames {
        let class = rng.random_range(0..PROTOTYPES);
        let (mean, sd) = DURATION_FRAMES[class];
        let duration = (mean + sd * gaussian(rng)).round().max(mean / 2.0) as usize;
        let amplitude = 0.85 + 0.3 * rng.random::<f64>();
        let start = rotations.len();
        // A short eased transition from where the last gesture ended,
        // labelled as the coming gesture's preparation.
        let from = rotations.last().copied().unwrap_or([0.0; 12]);
        let to = pose(class, 0.0, amplitude);
        let transition_frames = rng.random_range(3..8usize);
        for i in 0..transition_frames {
            let w = bump(0.5 * (i + 1) as f64 / (transition_frames + 1) as f64);
            let mut blended = [0.0; 12];
            for c in 0..12 {
                blended[c] = (1.0 - w) * from[c] + w * to[c];
            }
            rotations.push(blended);
        }
        for i in 0..duration {
            rotations.push(pose(class, i as f64 / (duration - 1) as f64, amplitude));
        }
        labels.resize(rotations.len(), class);
        segments.push((start, rotations.len(), class));
    }
    for r in &mut rotations {
        for v in r.iter_mut() {
            *v += ROTATION_NOISE_RAD * gaussian(rng);
        }
    }
    let n = rotations.len();
    let mut features = Array2::<f32>::zeros((n, 24));
    for t in 0..n {
        let (before, after) = (t.saturating_sub(1), (t + 1).min(n - 1));
        let span_s = (after - before) as f64 / FPS;
        for c in 0..12 {
            features[(t, c)] = rotations[t][c] as f32;
            features[(t, 12 + c)] = ((rotations[after][c] - rotations[before][c]) / span_s) as f32;
        }
    }
    PlantedSession {
        features,
        labels,
        segments,
    }
}

/// `sessions` sessions of about `seconds` each, from `seed`.
pub fn planted_corpus(seed: u64, sessions: usize, seconds: f64) -> Vec<PlantedSession> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..sessions)
        .map(|_| planted_session(&mut rng, seconds))
        .collect()
}
