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
//! | motion capture | [`mocap`] | BVH (any skeleton, any rate) ↔ quaternions; arm joint map; 24-D arm angle + velocity features at 40 fps (§3.1) | offline (training corpus, BVH output) |
//!
//! Latency budget of a live stream, audio time to frame out: the prosody
//! look-ahead (125 ms by default) plus the resampler's chunk (≤ 32 ms of
//! input at 16 kHz; none when the input is already 16 kHz).

pub mod audio;
pub mod clock;
pub mod mocap;
pub mod prosody;
