//! Decoding gesture classes from per-frame log emission scores with the
//! HSMM's Π, A and D (paper §3.2, eq. 2): which class is active at each
//! frame and for how long.
//!
//! - [`viterbi`]: offline, the best segmentation of a whole sequence.
//!   Delay: the whole sequence.
//! - [`FixedLagDecoder`]: streaming, commits the label of frame `t − L` when
//!   frame `t` arrives, and gives a provisional (class, elapsed, expected
//!   remaining duration) for frame `t`. Delay: `L` frames
//!   ([`FixedLagDecoder::lag_frames`]).
//!
//! Both take one `log b_i(f_t)` per state per frame, so they do not depend on
//! the emission structure. −∞ is allowed (the state cannot emit that frame);
//! NaN and +∞ are rejected with [`DecodeError::BadEmission`].
//!
//! # The recursion
//!
//! Eq. (2) in the log domain,
//! `ψ_t(i) = max_{τ,j} ψ_{t−τ}(j) + log a_ji + log d_i(τ) + Σ_{k=t−τ+1..t} log b_i(f_k)`,
//! where the first segment enters with `log π_i` instead of `ψ + log a`.
//! It is evaluated as `ψ_t(i) = C_t(i) + max_τ [ε_{t−τ}(i) − C_{t−τ}(i) + log d_i(τ)]`
//! with `C` the cumulative emission sums of state `i` (a segment's emission
//! score is one subtraction) and `ε_s(i) = max_j ψ_s(j) + log a_ji` the score
//! of entering `i` after frame `s`, computed once per frame. Cost per frame:
//! O(M² + M·D). −∞ emissions are kept out of `C` (so that −∞ − −∞ never
//! happens): instead the durations a segment may have are cut at the latest
//! frame its state cannot emit.
//!
//! **The last segment is right-censored**: it is scored with the survival
//! function `log S_i(τ) = log P(duration ≥ τ)` instead of `log d_i(τ)`,
//! because the gesture may go on after the stream (or, for the streaming
//! decoder, the frames seen so far) ends. Both decoders use exactly this rule,
//! and the streaming decoder's best partial path at `t` is the best path whose
//! open segment is scored this way.
//!
//! Scores are renormalised every D frames (the running maximum is moved into
//! an offset and each state's emission sum restarts at zero), so they never
//! drift towards ±∞ over hours of audio. Both decoders run the same recursion
//! with the same renormalisation schedule, so a fixed-lag decoder whose lag
//! covers the whole stream gives the offline path bit for bit. Ties are broken
//! the same way in both: the longest duration, then the lowest state index.
//!
//! **Emission weight.** Eq. (2) multiplies d_i(τ) by the τ per-frame
//! emissions as if the frames were independent; prosody is strongly
//! correlated from frame to frame, so a segment's summed log b outweighs
//! log d_i(τ) and decoded segments come out shorter than the corpus's
//! (median 0.4 s on real speech, against gestures of 0.4–3 s). The decoders
//! implement eq. (2) as the paper writes it; a caller that wants the
//! durations to count lets them see `w · log b_i(f_t)` with `w < 1`, one
//! weight per structure calibrated on held-out data
//! ([`crate::model::Model::emission_weight`]; `gestus eval` reports both).
//! - [`MinimumRun`] ([`min_run`]): for serving, committed labels that do not
//!   flicker between classes. Delay: 0 frames.
//!
//! Written by hand: no crate does explicit-duration HSMM decoding.

mod error;
mod fixed_lag;
mod lattice;
mod min_run;
mod offline;
mod tables;
mod tiles;

pub use error::DecodeError;
pub use fixed_lag::{Committed, DecoderTables, FixedLagDecoder, Provisional};
pub use min_run::{MinimumRun, MIN_RUN_FRAMES, MIN_RUN_QUANTILE};
pub use offline::{viterbi, Segment, ViterbiPath};
