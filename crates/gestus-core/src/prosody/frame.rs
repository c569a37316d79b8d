//! One frame of prosody on the 40 fps clock: what the extractor emits and
//! the affect and emission stages read.

use serde::{Deserialize, Serialize};

use crate::clock;

/// Names of the six normalised features, in order (CSV header, model files).
pub const FEATURE_NAMES: [&str; 6] = [
    "z_intensity",
    "z_log_f0",
    "z_confidence",
    "d_intensity",
    "d_log_f0",
    "d_confidence",
];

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
