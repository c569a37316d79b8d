//! Prosody settings: [`ProsodyConfig`] as a user writes them, checked once
//! by [`ProsodyConfig::check`] into the [`ProsodyParams`] every stage trusts.

use serde::{Deserialize, Serialize};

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
