//! gestus: live speech in, arm-gesture animation out — the framework of
//! Bozkurt, Yemez & Erzin, *Affective Synthesis and Animation of Arm Gestures
//! from Speech Prosody*, as a streaming service.
//!
//! The pipeline, one module per stage, all on the 40 fps frame clock of
//! [`clock`] and all synchronous (no I/O, no async, no allocation per frame):
//!
//! | stage | module | in → out | delay |
//! |---|---|---|---|
//! | audio input | [`audio`] | PCM, any rate/channels → 16 kHz mono | 0 frames (one resampler chunk of buffering) |
//! | prosody | [`prosody`] | 16 kHz → intensity, F0, confidence, `f^p` (§3.1, §4.1) | 1 + tracker lag (default 5 frames, 125 ms) |
//! | gesture clustering (training) | [`cluster`] | per-session arm features (T × 24: rotations, velocities) → gesture segments with M classes, parallel-branch HMM (§3.1) | offline |
//!
//! Latency budget of a live stream, audio time to frame out: the prosody
//! look-ahead (125 ms by default) plus the resampler's chunk (≤ 32 ms of
//! input at 16 kHz; none when the input is already 16 kHz).

pub mod audio;
pub mod clock;
pub mod cluster;
pub mod prosody;
