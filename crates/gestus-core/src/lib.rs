//! gestus's streaming core: live speech in, arm-gesture animation out — the framework of
//! Bozkurt, Yemez & Erzin, *Affective Synthesis and Animation of Arm Gestures
//! from Speech Prosody*, as a streaming service.
//!
//! The pipeline, one module per stage, all on the 40 fps frame clock of
//! [`clock`] and all synchronous (no I/O, no async, no allocation per frame):
//!
//! | stage | module | in → out | delay |
//! |---|---|---|---|
//! | audio input | [`audio`] | PCM, any rate/channels → 16 kHz mono | 0 frames (one resampler chunk of buffering) |
//! | prosody | [`prosody`] | 16 kHz → intensity, F0, confidence, `f^p` (§3.1, §4.1) | 1 + tracker lag (default 4 frames, 100 ms) |
//! | affect | [`affect`] | `f^p` → [A, V, D] in [−1, 1]: one ε-SVR per attribute, RBF, C = 10, ε = 0.1 (§4.1, §5.1) | 120.5 frames by default (5 s causal window's centre 99.5 + SVR hold 1.5 + smoother 19.5) |
//! | HSMM | [`hsmm`] | Λ = (A, B, D, Π) over M gesture classes; the emission structures' densities (§3.1–3.2, §4.2) | — |
//! | HSMM decoding | [`hsmm::decode`] | per-frame log emission scores (M) → committed gesture class of frame t − L, provisional class + expected remaining duration; offline: eq. (2) Viterbi segments (§3.2) | L frames (configurable); offline: whole sequence |
//! | animation | [`animation`] | committed class + predicted remaining duration, affect, speech flag → one arm pose per frame: unit selection (eq. 16–17), slerp resampling, minimum-jerk boundary blend, rest pose (§3.3, §4.4); the forearm's roll and a slow wander where the pool lacks them (beyond the paper) | 0 frames (causal blend); offline: whole sequence (DP) |
//! | the chain | [`pipeline`] | PCM → frames: the stages above, one session's state | the sum of the above |
//! | retargeting | [`retarget`] | the model's local arm rotations → a target skeleton's (VRM, VRM 0.x, Unity, Mixamo, UE5 or the model's own): its names, rest pose, axes and handedness; built once per session | 0 frames |
//! | VMC | [`vmc`] | a frame → one VMC OSC bundle (Unity `HumanBodyBones`, left-handed), no I/O; the server sends it over UDP | 0 frames |
//!
//! Beside the stages, still in the streaming core: [`model`] (everything
//! `synth`/`serve` need, one versioned gzip-JSON file; a default built in),
//! [`mocap`] (BVH in any skeleton ↔ quaternions, the arm joint map, the 24-D
//! arm features of §3.1) and [`clock`].
//!
//! The training side (`gestus-train`: corpora, gesture clustering,
//! training, evaluation) and the server (`gestus`) build on this crate;
//! nothing here knows of them, of an async runtime or of sockets. What both
//! sides share lives here too: [`segment`] (a gesture's span and class),
//! [`rng`] (the seeded generator), [`kmeans`] and [`settings`] (the TOML
//! error every settings file reports).
//!
//! Latency budget of a live stream, audio time to frame out: the audio
//! stage's chunk (10 ms; 20 ms at 22.05 kHz and 40 ms at 11.025 kHz, where
//! the rate ratio needs longer resampler chunks), plus the prosody
//! look-ahead (100 ms by default), plus the decoder's lag L (set per
//! stream). Affect lags its cause by about 3 s but holds nothing back: it is
//! a slow input to the emissions, not a stage frames wait for.
//!
//! The binary is built for baseline x86-64 (SSE2), so it runs anywhere. The
//! per-frame kernels that gain from wider vectors (the SVR kernel row, the
//! emission scores, the decoder step) are also compiled for AVX2, by
//! `multiversion`, and the AVX2 build is chosen at run time where the CPU
//! has it. Both give the same results bit for bit: Rust neither fuses a
//! multiply and an add nor reorders floating-point sums, so wider vectors
//! only do the same operations more at a time (the tests that hold the
//! three to plain references bit for bit run the AVX2 builds on a CPU that
//! has it).

pub mod affect;
pub mod animation;
pub mod audio;
pub mod clock;
pub(crate) mod exp;
pub mod hsmm;
pub mod kmeans;
pub mod mocap;
pub mod model;
pub mod pipeline;
pub mod prosody;
pub mod retarget;
pub mod rng;
pub mod segment;
pub mod settings;
pub mod vmc;
