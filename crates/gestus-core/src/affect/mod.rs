//! Affect estimation (§4.1, §5.1): one ε-SVR per attribute (activation,
//! valence, dominance), RBF kernel, C = 10, ε = 0.1 as in the paper, from
//! the normalised prosody features `f^p`; the estimate `f^â` in [−1, 1].
//!
//! Choices:
//! - **Solver**: our own SMO ([`svr`]), libsvm's ε-SVR.
//! - **γ**: scikit-learn's `gamma = 'scale'`, `1 / (dims · var(X))` over the
//!   (subsampled) training inputs, unless set.
//! - **Context**: the SVR sees [`Context::CausalStats`] over the last 200
//!   frames (5 s): mean and standard deviation of each `f^p` component
//!   (12-D). The online normaliser removes the slow level shifts the voice
//!   makes with affect, so a single frame says little; the spread over
//!   seconds (pitch range, loudness swings, syllable rate) is what survives.
//! - **Cap**: 2000 training frames per attribute, one drawn from each equal
//!   stretch of every session (seeded); neighbouring frames are near
//!   duplicates under a 5 s window. The three SVRs share one kernel row
//!   ([`SvrSet`]): each distinct support vector's kernel value is computed
//!   once.
//! - **Hold**: the SVRs run every [`SVR_EVERY_FRAMES`] frames and their
//!   output is held in between.
//! - **Smoothing**: a one-pole low-pass on the clamped SVR outputs, τ =
//!   0.5 s, against the frame-to-frame jitter of the sliding window's edges.
//!
//! Delay behind the prosody frame: the window's centre (99.5 frames), the
//! hold (1.5) and the smoother (19.5), 120.5 frames (3 s). Affect here is a
//! mood, slow beside the gestures.
//!
//! - [`svr`]: the model in plain form and the SMO solver (libsvm's ε-SVR).
//! - [`context`]: the SVR input window and the output smoother.
//! - [`estimator`]: [`AffectModel`], the three trained SVRs, serde-ready,
//!   with [`AffectModel::validate`]; [`AffectEstimator`], the streaming
//!   stage, one prosody frame in, one [A, V, D] out, no allocation after
//!   `new`. Training from corpus sessions lives on the training side
//!   (`gestus_train::train::affect::train`).
//! - [`reference`](mod@reference): the affect relative to its running mean.
//! - [`metrics`]: MSE and Pearson's r.

mod context;
mod error;
mod estimator;
pub mod metrics;
mod params;
pub mod reference;
pub mod svr;

pub use context::{Context, ContextWindow, Smoother};
pub use error::AffectError;
pub use estimator::{AffectEstimator, AffectModel, SharedAffect, ATTRIBUTES, SVR_EVERY_FRAMES};
pub use params::{AffectConfig, AffectParams};
