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
//! [`extractor`] chains them ([`ProsodyExtractor`]); [`config`] holds the
//! checked settings, [`frame`] the [`ProsodyFrame`] it emits.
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

mod config;
mod extractor;
mod frame;
pub mod normalise;
pub mod pitch;
pub mod tracker;

pub use config::{ProsodyConfig, ProsodyConfigError, ProsodyParams};
pub use extractor::{ProsodyExtractor, HOP_SAMPLES, WINDOW_SAMPLES};
pub use frame::{ProsodyFrame, FEATURE_NAMES};
