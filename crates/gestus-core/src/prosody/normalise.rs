//! Online mean and variance normalisation of the three prosody features, and
//! their first-order deltas: the paper's 6-D `f^p` (§3.1, §4.1: "mean and
//! variance normalization … to ensure speaker and utterance independence").
//!
//! Each feature keeps an exponentially weighted mean and variance that start
//! from a prior worth `prior_frames` frames (typical adult speech, below) and
//! then follow the stream with weight `1 / min(n + prior_frames, τ·40)` for
//! the `n`-th update: a running average while little has been heard, then an
//! exponential window of time constant τ (`normaliser_time_constant_s`,
//! default 10 s). So the first second already gives features of the right
//! scale, and after a few τ the statistics are the speaker's.
//!
//! - Intensity (dB) and confidence update on every frame.
//! - Log-F0 updates on voiced frames only. On an unvoiced frame the
//!   normalised pitch holds the last voiced value and decays towards 0 (the
//!   speaker's mean) with a 100 ms time constant, so a pause reads as
//!   "neutral pitch" rather than as a jump to a sentinel value.
//! - Deltas are backward differences of the normalised values,
//!   `z_t − z_{t−1}` (0 on the first frame): causal, no look-ahead.
//!
//! τ = 10 s: a longer window keeps little more of the affect in `f^p` (any
//! per-stream normaliser removes a session's affect level) and makes the
//! affect SVR worse; the emission side compares affect on the same
//! reference instead ([`crate::affect::reference`]).
//!
//! Delay: 0 frames.

use super::config::ProsodyParams;

/// Prior (mean, standard deviation) per raw feature: intensity in dB,
/// natural log of F0 in Hz, confidence.
const PRIORS: [(f32, f32); 3] = [(60.0, 12.0), (4.94, 0.3), (0.5, 0.3)];
/// Standard deviations are floored at this fraction of the prior's, so a
/// constant stretch (a held tone, digital silence) cannot blow up the scale.
const SD_FLOOR_FRACTION: f32 = 0.05;
/// Decay of the held pitch feature on unvoiced frames: exp(−25 ms / 100 ms).
pub const UNVOICED_PITCH_DECAY: f32 = 0.778_800_8;

#[derive(Clone, Copy, Debug)]
struct Running {
    mean: f32,
    var: f32,
    n: f32,
    prior_sd: f32,
}

impl Running {
    fn new((mean, sd): (f32, f32)) -> Self {
        Running {
            mean,
            var: sd * sd,
            n: 0.0,
            prior_sd: sd,
        }
    }

    fn update(&mut self, x: f32, prior_frames: f32, max_frames: f32) {
        self.n += 1.0;
        let w = 1.0 / (self.n + prior_frames).min(max_frames);
        let d = x - self.mean;
        self.mean += w * d;
        self.var = (1.0 - w) * (self.var + w * d * d);
    }

    fn z(&self, x: f32) -> f32 {
        let sd = self.var.sqrt().max(SD_FLOOR_FRACTION * self.prior_sd);
        (x - self.mean) / sd
    }
}

/// The normaliser of one stream.
pub struct Normaliser {
    stats: [Running; 3],
    prior_frames: f32,
    max_frames: f32,
    last: [f32; 3],
    started: bool,
}

impl Normaliser {
    pub fn new(params: &ProsodyParams, fps: f32) -> Self {
        Normaliser {
            stats: PRIORS.map(Running::new),
            prior_frames: params.normaliser_prior_frames as f32,
            max_frames: (params.normaliser_time_constant_s * fps).max(1.0),
            last: [0.0; 3],
            started: false,
        }
    }

    pub fn reset(&mut self) {
        self.stats = PRIORS.map(Running::new);
        self.last = [0.0; 3];
        self.started = false;
    }

    /// The 6-D feature vector for one frame (`f0_hz == 0`: unvoiced).
    pub fn features(&mut self, intensity_db: f32, f0_hz: f32, confidence: f32) -> [f32; 6] {
        let (p, m) = (self.prior_frames, self.max_frames);
        self.stats[0].update(intensity_db, p, m);
        self.stats[2].update(confidence, p, m);
        let pitch = if f0_hz > 0.0 {
            let lf = f0_hz.ln();
            self.stats[1].update(lf, p, m);
            self.stats[1].z(lf)
        } else {
            self.last[1] * UNVOICED_PITCH_DECAY
        };
        let z = [
            self.stats[0].z(intensity_db),
            pitch,
            self.stats[2].z(confidence),
        ];
        let prev = if self.started { self.last } else { z };
        self.started = true;
        self.last = z;
        with_deltas(z, prev)
    }
}

/// `f^p` from the three normalised features `z` and the previous frame's
/// (`z` itself on the first frame): `z`, then the backward differences.
pub fn with_deltas(z: [f32; 3], previous: [f32; 3]) -> [f32; 6] {
    [
        z[0],
        z[1],
        z[2],
        z[0] - previous[0],
        z[1] - previous[1],
        z[2] - previous[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_to_the_speakers_statistics() {
        // Intensity ~ 70 ± 5 dB, F0 ~ 220 Hz ± 0.2 in log, confidence ~ 0.8.
        let mut n = Normaliser::new(&ProsodyParams::default(), 40.0);
        let mut s = 12345u64;
        let mut normal = move || {
            let mut acc = 0.0f32;
            for _ in 0..12 {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                acc += (s >> 40) as f32 / (1u64 << 24) as f32;
            }
            acc - 6.0
        };
        let mut z = Vec::new();
        for _ in 0..40 * 60 {
            let f0 = (220f32.ln() + 0.2 * normal()).exp();
            z.push(n.features(70.0 + 5.0 * normal(), f0, 0.8 + 0.05 * normal()));
        }
        let tail = &z[40 * 40..];
        for dim in 0..3 {
            let m = tail.iter().map(|f| f[dim]).sum::<f32>() / tail.len() as f32;
            let v = tail.iter().map(|f| (f[dim] - m).powi(2)).sum::<f32>() / tail.len() as f32;
            assert!(m.abs() < 0.25, "dim {dim}: mean {m}");
            assert!((v.sqrt() - 1.0).abs() < 0.2, "dim {dim}: sd {}", v.sqrt());
        }
    }

    #[test]
    fn the_first_second_is_already_on_a_sensible_scale() {
        let mut n = Normaliser::new(&ProsodyParams::default(), 40.0);
        for k in 0..40 {
            let f = n.features(65.0 + (k % 7) as f32, 120.0 + k as f32, 0.7);
            assert!(
                f.iter().all(|v| v.is_finite() && v.abs() < 4.0),
                "frame {k}: {f:?}"
            );
        }
    }

    #[test]
    fn unvoiced_frames_decay_the_pitch_feature_towards_the_mean() {
        let mut n = Normaliser::new(&ProsodyParams::default(), 40.0);
        for _ in 0..40 {
            n.features(60.0, 140.0, 0.8);
        }
        let high = n.features(60.0, 280.0, 0.8)[1];
        let next = n.features(60.0, 0.0, 0.1)[1];
        assert!(high > 1.0);
        assert!((next - high * UNVOICED_PITCH_DECAY).abs() < 1e-6);
        let mut z = next;
        for _ in 0..40 {
            z = n.features(60.0, 0.0, 0.1)[1];
        }
        assert!(z.abs() < 1e-3);
    }
}
