//! Prosody: 16 kHz mono audio in, one [`ProsodyFrame`] per 25 ms out —
//! intensity, F0, confidence-to-pitch and the paper's normalised 6-D feature
//! vector `f^p` (§3.1, §4.1).
//!
//! The stages, each in its own module:
//! 1. [`pitch`]: per 50 ms window, intensity and autocorrelation pitch
//!    candidates (Boersma 1993).
//! 2. [`tracker`]: a fixed-lag Viterbi over the candidates, which is where
//!    octave errors are resolved: a candidate an octave off must beat the
//!    octave-jump cost over the whole look-ahead.
//! 3. [`normalise`]: online mean/variance normalisation and deltas.
//!
//! Causal, with a fixed look-ahead of [`ProsodyExtractor::lookahead_frames`]
//! frames: half a window (one frame) plus the tracker's lag. Frame `k` leaves
//! once the audio up to `t_k + lookahead·25 ms` has been pushed. The output
//! depends only on the samples, never on how they were chunked, and nothing
//! is allocated per frame after `new`.
//!
//! Confidence-to-pitch is the normalised autocorrelation at the chosen
//! candidate's lag; on an unvoiced frame, the largest autocorrelation peak in
//! the pitch range (the periodicity the frame would have had). Both lie in
//! [0, 1].

pub mod normalise;
pub mod pitch;
pub mod tracker;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::audio::ANALYSIS_RATE_HZ;
use crate::clock;
use normalise::Normaliser;
use pitch::{FrameAnalyser, FrameAnalysis, PitchPlan};
use tracker::{Decision, PitchTracker};

/// Samples in one 50 ms window at 16 kHz.
pub const WINDOW_SAMPLES: usize = (ANALYSIS_RATE_HZ as usize) / 20;
/// Samples in one 25 ms hop at 16 kHz.
pub const HOP_SAMPLES: usize = (ANALYSIS_RATE_HZ as usize) / 40;
/// Names of the six normalised features, in order (CSV header, model files).
pub const FEATURE_NAMES: [&str; 6] = [
    "z_intensity",
    "z_log_f0",
    "z_confidence",
    "d_intensity",
    "d_log_f0",
    "d_confidence",
];

/// Prosody settings as a user writes them (config files, flags). Check them
/// into [`ProsodyParams`] with [`ProsodyConfig::check`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProsodyConfig {
    /// Lowest F0 searched, Hz.
    pub f0_min_hz: f32,
    /// Highest F0 searched, Hz.
    pub f0_max_hz: f32,
    /// Autocorrelation a candidate needs to beat "unvoiced" (Praat: 0.45).
    pub voicing_threshold: f32,
    /// Frames quieter than this fraction of the running peak lean unvoiced
    /// (Praat: 0.03).
    pub silence_threshold: f32,
    /// Preference for higher of equal octaves, per octave (Praat: 0.01).
    pub octave_cost: f32,
    /// Cost of an octave jump between consecutive 25 ms frames.
    pub octave_jump_cost: f32,
    /// Cost of a voicing change between consecutive 25 ms frames.
    pub voiced_unvoiced_cost: f32,
    /// Look-ahead of the pitch tracker, frames.
    pub tracker_lag_frames: usize,
    /// Time constant of the online normaliser, seconds.
    pub normaliser_time_constant_s: f32,
    /// Weight of the normaliser's prior, frames.
    pub normaliser_prior_frames: usize,
}

impl Default for ProsodyConfig {
    fn default() -> Self {
        ProsodyConfig {
            f0_min_hz: 60.0,
            f0_max_hz: 600.0,
            voicing_threshold: 0.45,
            silence_threshold: 0.03,
            octave_cost: 0.01,
            octave_jump_cost: 0.7,
            voiced_unvoiced_cost: 0.14,
            tracker_lag_frames: 3,
            normaliser_time_constant_s: 10.0,
            normaliser_prior_frames: 20,
        }
    }
}

/// A setting out of its range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("prosody setting {name} = {value}: {problem}")]
pub struct ProsodyConfigError {
    pub name: &'static str,
    pub value: f64,
    pub problem: &'static str,
}

/// Checked prosody settings (the only way to build an extractor).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProsodyParams(ProsodyConfig);

impl std::ops::Deref for ProsodyParams {
    type Target = ProsodyConfig;
    fn deref(&self) -> &ProsodyConfig {
        &self.0
    }
}

impl ProsodyConfig {
    /// Checks every setting once, so the extractor never has to.
    pub fn check(self) -> Result<ProsodyParams, ProsodyConfigError> {
        let bad = |name, value: f64, problem| {
            Err(ProsodyConfigError {
                name,
                value,
                problem,
            })
        };
        // The window holds three periods of the lowest F0 at 50 Hz and above.
        if !(50.0..=1000.0).contains(&self.f0_min_hz) {
            return bad(
                "f0_min_hz",
                self.f0_min_hz as f64,
                "must be within 50 to 1000 Hz",
            );
        }
        if !(self.f0_max_hz > self.f0_min_hz && self.f0_max_hz <= 2000.0) {
            return bad(
                "f0_max_hz",
                self.f0_max_hz as f64,
                "must be above f0_min_hz and at most 2000 Hz",
            );
        }
        for (name, v) in [
            ("voicing_threshold", self.voicing_threshold),
            ("silence_threshold", self.silence_threshold),
        ] {
            if !(0.0..1.0).contains(&v) {
                return bad(name, v as f64, "must be within [0, 1)");
            }
        }
        for (name, v) in [
            ("octave_cost", self.octave_cost),
            ("octave_jump_cost", self.octave_jump_cost),
            ("voiced_unvoiced_cost", self.voiced_unvoiced_cost),
        ] {
            if !(0.0..=10.0).contains(&v) {
                return bad(name, v as f64, "must be within 0 to 10");
            }
        }
        if self.tracker_lag_frames > 200 {
            return bad(
                "tracker_lag_frames",
                self.tracker_lag_frames as f64,
                "must be at most 200",
            );
        }
        if !(self.normaliser_time_constant_s >= 0.5 && self.normaliser_time_constant_s <= 3600.0) {
            return bad(
                "normaliser_time_constant_s",
                self.normaliser_time_constant_s as f64,
                "must be within 0.5 to 3600 s",
            );
        }
        Ok(ProsodyParams(self))
    }
}

/// One frame of prosody.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProsodyFrame {
    /// Frame index on the 40 fps clock.
    pub index: u64,
    /// F0 in Hz; 0 on unvoiced frames.
    pub f0_hz: f32,
    /// Confidence-to-pitch in [0, 1].
    pub confidence: f32,
    /// Intensity in dB re 2·10⁻⁵ (full-scale sine: 90.97 dB).
    pub intensity_db: f32,
    /// `f^p`: normalised intensity, log-F0, confidence, then their deltas
    /// (see [`FEATURE_NAMES`]).
    pub features: [f32; 6],
}

impl ProsodyFrame {
    /// The frame's centre, seconds of audio time.
    pub fn t_s(&self) -> f64 {
        clock::frame_centre_s(self.index)
    }

    pub fn is_voiced(&self) -> bool {
        self.f0_hz > 0.0
    }
}

/// The streaming prosody extractor.
pub struct ProsodyExtractor {
    analyser: FrameAnalyser,
    tracker: PitchTracker,
    normaliser: Normaliser,
    window: Vec<f32>,
    fill: usize,
    samples_in: u64,
    frames_analysed: u64,
    analysis: FrameAnalysis,
}

impl ProsodyExtractor {
    pub fn new(params: ProsodyParams) -> Self {
        let plan = ProsodyExtractor::plan(&params);
        ProsodyExtractor::with_plan(params, plan)
    }

    /// The read-only part of an extractor of `params`, which any number of
    /// extractors of the same `params` can share ([`Self::with_plan`]).
    pub fn plan(params: &ProsodyParams) -> Arc<PitchPlan> {
        PitchPlan::new(params, WINDOW_SAMPLES, HOP_SAMPLES, ANALYSIS_RATE_HZ)
    }

    /// An extractor on `plan`, made by [`Self::plan`] from the same `params`.
    pub fn with_plan(params: ProsodyParams, plan: Arc<PitchPlan>) -> Self {
        ProsodyExtractor {
            analyser: FrameAnalyser::new(&params, plan),
            tracker: PitchTracker::new(&params),
            normaliser: Normaliser::new(&params, clock::FPS as f32),
            window: vec![0.0; WINDOW_SAMPLES],
            fill: 0,
            samples_in: 0,
            frames_analysed: 0,
            analysis: FrameAnalysis::default(),
        }
    }

    /// Frames of audio after a frame's centre needed before it leaves: half
    /// a window plus the tracker's lag.
    pub fn lookahead_frames(&self) -> usize {
        1 + self.tracker.lag_frames()
    }

    /// Pushes 16 kHz mono samples; `emit` receives every frame completed.
    pub fn process(&mut self, samples: &[f32], emit: &mut impl FnMut(&ProsodyFrame)) {
        let mut rest = samples;
        self.samples_in += samples.len() as u64;
        while !rest.is_empty() {
            let take = (WINDOW_SAMPLES - self.fill).min(rest.len());
            self.window[self.fill..self.fill + take].copy_from_slice(&rest[..take]);
            self.fill += take;
            rest = &rest[take..];
            if self.fill == WINDOW_SAMPLES {
                self.analyse_window(emit);
            }
        }
    }

    fn analyse_window(&mut self, emit: &mut impl FnMut(&ProsodyFrame)) {
        self.analyser.analyse(&self.window, &mut self.analysis);
        self.frames_analysed += 1;
        self.window.copy_within(HOP_SAMPLES.., 0);
        self.fill = WINDOW_SAMPLES - HOP_SAMPLES;
        if let Some(d) = self.tracker.push(&self.analysis) {
            let frame = self.frame(d);
            emit(&frame);
        }
    }

    fn frame(&mut self, d: Decision) -> ProsodyFrame {
        let confidence = if d.chosen.f0_hz > 0.0 {
            d.chosen.r
        } else {
            d.peak_r
        }
        .clamp(0.0, 1.0);
        ProsodyFrame {
            index: d.frame,
            f0_hz: d.chosen.f0_hz,
            confidence,
            intensity_db: d.intensity_db,
            features: self
                .normaliser
                .features(d.intensity_db, d.chosen.f0_hz, confidence),
        }
    }

    /// Ends the stream: the last frames (one per full 25 ms of audio, the
    /// last windows padded with silence) leave, and the extractor is ready
    /// for a new stream.
    pub fn finish(&mut self, emit: &mut impl FnMut(&ProsodyFrame)) {
        let total = self.samples_in / HOP_SAMPLES as u64;
        while self.frames_analysed < total {
            self.window[self.fill..].fill(0.0);
            self.fill = WINDOW_SAMPLES;
            self.analyse_window(emit);
        }
        let mut decisions = [None; 256];
        let mut n = 0;
        self.tracker.flush(&mut |d| {
            decisions[n] = Some(d);
            n += 1;
        });
        for d in decisions[..n].iter().flatten() {
            let frame = self.frame(*d);
            emit(&frame);
        }
        self.reset();
    }

    /// Forgets the stream (statistics included).
    pub fn reset(&mut self) {
        self.analyser.reset();
        self.tracker.reset();
        self.normaliser.reset();
        self.fill = 0;
        self.samples_in = 0;
        self.frames_analysed = 0;
    }
}
