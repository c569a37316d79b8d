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
//! **Why decoded segments are short, and why the emissions keep weight 1.**
//! Eq. (2) multiplies d_i(τ) by the τ per-frame emissions as if the frames
//! were independent; prosody is strongly correlated from frame to frame, so
//! a segment's summed log b outweighs log d_i(τ) and the decoder cuts
//! segments wherever the frame-level scores prefer another class (the
//! prosody structures' decoded gestures have a mode near 0.3 s, the
//! corpus's 0.8–2 s). An emission weight w (ψ with w·Σ log b) counters
//! that; measured on the default synthetic corpus (`gestus eval`, M = 40,
//! with a per-class affect floor on every joint mixture, `p|ahat`'s too,
//! and absolute affect — before `affect::reference`;
//! D_KL^d / D_KL^gp(16), mean decoded duration against the originals' 30.7
//! frames):
//!
//! | w | `p` | `a` | `ap` | `p\|a` | `p\|ahat` | mean frames (`p`) |
//! |---|---|---|---|---|---|---|
//! | 1 | 3.85 / 0.71 | 4.29 / 1.61 | 3.66 / 0.73 | 3.87 / 0.67 | 3.70 / 0.59 | 21.0 |
//! | 0.5 | 3.11 / 0.60 | 4.19 / 1.60 | 3.16 / 0.78 | 3.19 / 0.73 | 3.03 / 0.59 | 26.3 |
//! | 0.25 | 2.74 / 0.56 | 4.05 / 1.61 | 2.85 / 0.84 | 2.88 / 0.75 | 2.65 / 0.60 | 34.8 |
//! | 0.1 | 3.24 / 0.66 | 3.98 / 1.59 | 3.40 / 0.92 | 3.20 / 0.99 | 3.17 / 0.84 | 58.5 |
//!
//! One weight for every structure cuts D_KL^d by up to 1.1 nats but breaks
//! the paper's ordering: the full-covariance structures (`ap`, `p|a`) lose
//! their D_KL^gp advantage over `p` (w = 0.5: `p` 3.11 / 0.60 / 0.82 / 1.15,
//! `p|a` 3.19 / 0.73 / 0.90 / 1.13 for D_KL^d / D_KL^gp(16 / 32 / 64); at
//! M = 8 `p|a` keeps D_KL^gp but loses D_KL^d, 2.81 vs 2.74). So the
//! decoders implement eq. (2) as the paper writes it, weight 1; a weight per
//! structure set from its own log-likelihood autocorrelation is the open
//! next step (it would be stored in the model bundle, old bundles reading
//! as 1).
//!
//! Written by hand: no crate does explicit-duration HSMM decoding.

mod fixed_lag;
mod lattice;
mod offline;

pub use fixed_lag::{Committed, DecoderTables, FixedLagDecoder, Provisional};
pub use offline::{viterbi, Segment, ViterbiPath};

/// Why a sequence of log emission scores cannot be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    #[error("decoder: frame {frame} has {got} log emission scores, the HSMM has {want} states")]
    WrongLength {
        frame: usize,
        got: usize,
        want: usize,
    },
    #[error(
        "decoder: frame {frame}, state {state}: log emission {value} (want a finite number or −∞)"
    )]
    BadEmission {
        frame: usize,
        state: usize,
        value: f64,
    },
    #[error("decoder: no segmentation of the sequence has a finite score (emissions of −∞, or a single state whose longest duration is shorter than the sequence)")]
    NoPath,
    #[error("decoder: frame {frame} ends every path (its emissions rule out every class the model allows there); the frame was not taken")]
    ImpossibleFrame { frame: usize },
}
