//! The hidden semi-Markov model of gesture classes (paper §3.1–3.2, §4.2):
//! Λ = (A, B, D, Π). States are the M gesture classes; A has no
//! self-transitions (a state's stay is its duration pmf instead); D holds a
//! duration pmf `d_i(τ)` per class over τ = 1..D_MAX frames (eq. 1, δ = one
//! 25 ms frame, D_max = 5 s); B is one of the emission structures of §4.2.
//!
//! - [`Hsmm`]: Π, A, D in the log domain, with the duration survival
//!   function precomputed (the decoders need it for a segment still open).
//! - [`Structure`]: the names of the emission structures of §4.2.
//! - [`emission`]: B — the emission structures `p`, `a`, `ap`, `p|a`,
//!   `p|ahat` and the affect-subset conditionals, one [`emission::EmissionModel`]
//!   per structure, writing log b_i(frame) for all classes per frame.
//! - [`gmm`]: the Gaussian mixtures under them (EM, allocation-free
//!   densities, the conditional GMM of eq. 6–10).
//! - [`decode`]: the offline Viterbi decoder (eq. 2) and the fixed-lag
//!   streaming decoder, from per-frame log emission scores.
//!
//! Not a streaming stage itself; the decoders built on it report their own
//! delays.

pub mod decode;
pub mod emission;
pub mod gmm;
mod semi_markov;
mod structure;

pub use semi_markov::{Hsmm, HsmmError, D_MAX_FRAMES};
pub(crate) use structure::PROSODY_IN_JOINT;
pub use structure::{AffectDims, AffectSource, Structure, AFFECT_DIMS, JOINT_DIMS, PROSODY_DIMS};
