//! The streaming prosody extractor: 16 kHz samples in, one
//! [`ProsodyFrame`] per 25 ms hop out, through the window analysis
//! ([`super::pitch`]), the tracker ([`super::tracker`]) and the normaliser
//! ([`super::normalise`]).
//!
//! Delay: [`ProsodyExtractor::lookahead_frames`], half a window (one frame)
//! plus the tracker's lag.

use std::sync::Arc;

use super::config::ProsodyParams;
use super::frame::ProsodyFrame;
use super::normalise::Normaliser;
use super::pitch::{FrameAnalyser, FrameAnalysis, PitchPlan};
use super::tracker::{Decision, PitchTracker};
use crate::audio::ANALYSIS_RATE_HZ;
use crate::clock;

/// Samples in one 50 ms window at 16 kHz.
pub const WINDOW_SAMPLES: usize = (ANALYSIS_RATE_HZ as usize) / 20;
/// Samples in one 25 ms hop at 16 kHz.
pub const HOP_SAMPLES: usize = (ANALYSIS_RATE_HZ as usize) / 40;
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
