//! One frame's analysis: intensity, and the pitch candidates of the
//! autocorrelation method of Boersma (1993, "Accurate short-term analysis of
//! the fundamental frequency…"), the method behind Praat's `To Pitch (ac)`.
//!
//! Per 50 ms window (the whole window is the look-ahead of half a window):
//! - the local mean is removed (so DC never reads as periodicity);
//! - intensity: the Hann-weighted mean square in dB re (2·10⁻⁵)², samples
//!   taken as pascals — Praat's convention, so a full-scale sine reads
//!   90.97 dB; floored at 0 dB so silence is finite;
//! - the autocorrelation of the Hann-windowed frame, by realfft, divided by
//!   the window's own autocorrelation (Boersma eq. 9), so a periodic signal
//!   scores ≈ 1 at its period whatever the window;
//! - candidates: local maxima above half the voicing threshold, refined by
//!   parabolic interpolation, strengths above 1 reflected around 1; each
//!   scored `r + octave_cost·log2(f / f0_min)` (favouring the highest of
//!   equally strong octaves), plus the unvoiced candidate scored from the
//!   local peak against a running global peak (Praat uses the whole file's
//!   peak; a causal tracker cannot, so the global peak is the largest local
//!   peak so far, decaying with a 10 s time constant).
//!
//! Written by hand: no crate implements this pitch method.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

use super::config::ProsodyParams;

/// Pitch candidates kept per frame besides the unvoiced one.
pub const MAX_CANDIDATES: usize = 15;

/// One hypothesis for a frame: `f0_hz == 0` is the unvoiced candidate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Candidate {
    pub f0_hz: f32,
    /// Normalised autocorrelation at the candidate's lag, in [0, 1].
    pub r: f32,
    /// Local score for the tracker.
    pub strength: f32,
}

/// The analysis of one frame, before tracking.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameAnalysis {
    /// `candidates[0]` is always the unvoiced candidate.
    pub candidates: [Candidate; MAX_CANDIDATES + 1],
    pub n_candidates: usize,
    pub intensity_db: f32,
    /// The largest normalised autocorrelation of any candidate lag.
    pub peak_r: f32,
}

/// Smallest FFT length ≥ `n` with only factors 2, 3 and 5 (fast in rustfft).
fn fft_len(n: usize) -> usize {
    (n..)
        .find(|&m| {
            let mut m = m;
            for p in [2, 3, 5] {
                while m % p == 0 {
                    m /= p;
                }
            }
            m == 1
        })
        .unwrap_or(n)
}

/// What every analyser of one configuration reads and none writes: the
/// Hann window, its autocorrelation and the FFT plans (with their twiddle
/// tables). Shared by a server's sessions through an `Arc`, so that with
/// hundreds of streams taking turns on a core it stays in the caches.
pub struct PitchPlan {
    window: Vec<f32>,
    window_sum: f32,
    /// The window's autocorrelation, normalised to 1 at lag 0.
    window_acf: Vec<f32>,
    fft: Arc<dyn RealToComplex<f32>>,
    ifft: Arc<dyn ComplexToReal<f32>>,
    lag_min: usize,
    lag_max: usize,
    sample_rate_hz: f32,
    hop_s: f32,
}

impl PitchPlan {
    pub fn new(
        params: &ProsodyParams,
        window_samples: usize,
        hop_samples: usize,
        sample_rate_hz: u32,
    ) -> Arc<Self> {
        let sr = sample_rate_hz as f32;
        let lag_min = ((sr / params.f0_max_hz).floor() as usize).max(2);
        let lag_max = (sr / params.f0_min_hz).ceil() as usize + 1;
        let n = fft_len(window_samples + lag_max + 2);
        let window: Vec<f32> = (0..window_samples)
            .map(|i| {
                let x = (i + 1) as f64 / (window_samples + 1) as f64;
                (0.5 - 0.5 * (2.0 * std::f64::consts::PI * x).cos()) as f32
            })
            .collect();
        let window_sum = window.iter().sum();
        let mut window_acf: Vec<f32> = (0..=lag_max + 1)
            .map(|lag| {
                window[..window_samples - lag]
                    .iter()
                    .zip(&window[lag..])
                    .map(|(a, b)| (a * b) as f64)
                    .sum::<f64>() as f32
            })
            .collect();
        let w0 = window_acf[0];
        window_acf.iter_mut().for_each(|v| *v /= w0);
        let mut planner = RealFftPlanner::<f32>::new();
        Arc::new(PitchPlan {
            window,
            window_sum,
            window_acf,
            fft: planner.plan_fft_forward(n),
            ifft: planner.plan_fft_inverse(n),
            lag_min,
            lag_max,
            sample_rate_hz: sr,
            hop_s: hop_samples as f32 / sr,
        })
    }
}

/// The per-frame analyser: a [`PitchPlan`] and buffers of its own.
pub struct FrameAnalyser {
    plan: Arc<PitchPlan>,
    time: Vec<f32>,
    spectrum: Vec<Complex<f32>>,
    scratch: Vec<Complex<f32>>,
    r: Vec<f32>,
    params: ProsodyParams,
    global_peak: f32,
    peak_decay: f32,
}

impl FrameAnalyser {
    /// An analyser on `plan`, which must have been made from the same
    /// `params`.
    pub fn new(params: &ProsodyParams, plan: Arc<PitchPlan>) -> Self {
        let scratch_len = plan.fft.get_scratch_len().max(plan.ifft.get_scratch_len());
        FrameAnalyser {
            time: plan.fft.make_input_vec(),
            spectrum: plan.fft.make_output_vec(),
            scratch: vec![Complex::default(); scratch_len],
            r: vec![0.0; plan.lag_max + 2],
            params: params.clone(),
            global_peak: 0.0,
            peak_decay: (-plan.hop_s / 10.0).exp(),
            plan,
        }
    }

    /// Forgets the running global peak (a new stream).
    pub fn reset(&mut self) {
        self.global_peak = 0.0;
    }

    /// Analyses one window of `window_samples` samples into `out`.
    pub fn analyse(&mut self, x: &[f32], out: &mut FrameAnalysis) {
        let plan = &*self.plan;
        debug_assert_eq!(x.len(), plan.window.len());
        let mean = x.iter().sum::<f32>() / x.len() as f32;
        let mut power = 0.0f32;
        for ((t, &s), &w) in self.time.iter_mut().zip(x).zip(&plan.window) {
            let v = s - mean;
            power += w * v * v;
            *t = v * w;
        }
        self.time[x.len()..].fill(0.0);
        let mean_square = power / plan.window_sum;
        out.intensity_db = 10.0 * (mean_square / 4.0e-10).max(1.0).log10();

        // Local peak: half the longest period around the window's centre.
        let half = x.len() / 2;
        let reach = plan.lag_max / 2 + 1;
        let lo = half.saturating_sub(reach);
        let hi = (half + reach).min(x.len());
        let local_peak = x[lo..hi]
            .iter()
            .fold(0.0f32, |m, &s| m.max((s - mean).abs()));
        self.global_peak = (self.global_peak * self.peak_decay).max(local_peak);

        out.n_candidates = 1;
        out.peak_r = 0.0;
        let vt = self.params.voicing_threshold;
        let relative = if self.global_peak > 0.0 {
            local_peak / self.global_peak
        } else {
            0.0
        };
        out.candidates[0] = Candidate {
            f0_hz: 0.0,
            r: 0.0,
            strength: vt + (2.0 - relative / (self.params.silence_threshold / (1.0 + vt))).max(0.0),
        };
        // Absolute silence (or a pure DC offset) is unvoiced, and nothing else.
        if local_peak <= f32::EPSILON * 16.0 || mean_square <= 1e-20 {
            return;
        }

        self.autocorrelate();
        let r = &self.r;
        let plan = &*self.plan;
        for lag in plan.lag_min..=plan.lag_max {
            let (a, b, c) = (r[lag - 1], r[lag], r[lag + 1]);
            if !(b > a && b >= c) {
                continue;
            }
            out.peak_r = out.peak_r.max(b.min(1.0));
            if b <= 0.5 * vt {
                continue;
            }
            let d2 = 2.0 * b - a - c;
            let shift = if d2 > 0.0 { 0.5 * (c - a) / d2 } else { 0.0 };
            let f0_hz = plan.sample_rate_hz / (lag as f32 + shift);
            if f0_hz < self.params.f0_min_hz * 0.99 || f0_hz > self.params.f0_max_hz * 1.01 {
                continue;
            }
            let mut peak = b + 0.25 * (c - a) * shift;
            if peak > 1.0 {
                peak = 1.0 / peak;
            }
            let cand = Candidate {
                f0_hz,
                r: peak,
                strength: peak + self.params.octave_cost * (f0_hz / self.params.f0_min_hz).log2(),
            };
            insert_candidate(out, cand);
        }
    }

    /// `self.r[lag]` ← normalised autocorrelation of `self.time`.
    fn autocorrelate(&mut self) {
        // Only errors on wrong buffer lengths, which `new` sized; fall back to
        // "no periodicity" rather than panic.
        let plan = &*self.plan;
        if plan
            .fft
            .process_with_scratch(&mut self.time, &mut self.spectrum, &mut self.scratch)
            .is_err()
        {
            self.r.fill(0.0);
            return;
        }
        for c in self.spectrum.iter_mut() {
            *c = Complex::new(c.norm_sqr(), 0.0);
        }
        if plan
            .ifft
            .process_with_scratch(&mut self.spectrum, &mut self.time, &mut self.scratch)
            .is_err()
        {
            self.r.fill(0.0);
            return;
        }
        let r0 = self.time[0];
        for (lag, r) in self.r.iter_mut().enumerate() {
            *r = self.time[lag] / (r0 * plan.window_acf[lag]);
        }
    }
}

/// Keeps the strongest `MAX_CANDIDATES` voiced candidates.
fn insert_candidate(out: &mut FrameAnalysis, cand: Candidate) {
    if out.n_candidates <= MAX_CANDIDATES {
        out.candidates[out.n_candidates] = cand;
        out.n_candidates += 1;
        return;
    }
    let (weakest, w) = out.candidates[1..out.n_candidates].iter().enumerate().fold(
        (0, f32::INFINITY),
        |(wi, ws), (i, c)| {
            if c.strength < ws {
                (i + 1, c.strength)
            } else {
                (wi, ws)
            }
        },
    );
    if cand.strength > w {
        out.candidates[weakest] = cand;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_lengths_are_smooth_numbers() {
        assert_eq!(fft_len(1069), 1080);
        assert_eq!(fft_len(1024), 1024);
        assert_eq!(fft_len(7), 8);
    }
}
