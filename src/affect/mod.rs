//! Affect estimation (§4.1, §5.1): one ε-SVR per attribute (activation,
//! valence, dominance), RBF kernel, C = 10, ε = 0.1 as in the paper, from
//! the normalised prosody features `f^p`; the estimate `f^â` in [−1, 1].
//!
//! Choices, each measured on the synthetic corpus (6 sessions × 2 min, 3
//! speakers, leave-one-speaker-out, pooled; `cargo run --release --example
//! affect_eval -- contexts|caps|smoothing`):
//! - **Solver**: our own SMO ([`svr`]), libsvm's ε-SVR; against
//!   scikit-learn's `SVR` on the same data (`bench/svr_vs_sklearn.py`) the
//!   predictions differ by RMS 2·10⁻⁴ at tolerance 10⁻³ and 6·10⁻⁶ at 10⁻⁶.
//! - **γ**: scikit-learn's `gamma = 'scale'`, `1 / (dims · var(X))` over the
//!   (subsampled) training inputs, unless set.
//! - **Context**: the SVR sees [`Context::CausalStats`] over the last 200
//!   frames (5 s): mean and standard deviation of each `f^p` component
//!   (12-D). Activation Pearson / MSE: frame `f^p` (the paper's input) 0.54 /
//!   0.068; causal mean 1 s 0.57 / 0.066, 5 s 0.43 / 0.082; mean + spread 1 s
//!   0.70 / 0.049, **5 s 0.78 / 0.038**, 10 s 0.71 / 0.049. The online
//!   normaliser (10 s) removes the slow level shifts the voice makes with
//!   affect, so a single frame says little; the spread over seconds (pitch
//!   range, loudness swings, syllable rate) is what survives.
//! - **Cap**: 2000 training frames per attribute, one drawn from each equal
//!   stretch of every session (seeded). Activation r / SVs per attribute /
//!   training s: 500 frames 0.79 / 329 / 0.3; 1000 0.78 / 625 / 0.8; 2000
//!   0.78 / 1210 / 2; 4000 0.77 / 2332 / 9; all (≈ 9600) 0.75 / 10 266 / 132.
//!   Neighbouring frames are near duplicates under a 5 s window, so the cap
//!   costs nothing here. The three SVRs share one kernel row ([`SvrSet`]):
//!   the default model's 3 904 support vectors are 1 899 distinct frames,
//!   so an evaluation computes 1 899 kernel values, ≈ 15 µs, every 4th
//!   frame (`cargo bench --bench pipeline`: 3.8 µs per frame).
//! - **Smoothing**: a one-pole low-pass on the clamped SVR outputs, τ =
//!   0.5 s (delay 19.5 frames). Over the 5 s window it changes little
//!   (activation r 0.78 at τ = 0, 0.5, 1 s; 0.74 at 4 s) but removes the
//!   frame-to-frame jitter of the sliding window's edges.
//! - **Delay**: the window's centre (99.5 frames) plus the smoother (19.5):
//!   119 frames, 3 s, behind the prosody frame. Affect here is a mood, with
//!   periods of 15–90 s in the synthetic corpus.
//!
//! Scores (held-out speaker, test `tests/affect.rs`; the paper's §5.1 on
//! CreativeIT in parentheses): activation MSE 0.043, Pearson 0.76 (0.045,
//! 0.40); valence 0.359, 0.02 (0.125, 0.29); dominance 0.228, 0.45 (0.112,
//! 0.29). Pooled over all three held-out speakers: activation 0.038 / 0.78,
//! valence 0.282 / −0.45, dominance 0.133 / 0.28. Valence is not recoverable
//! from this corpus: its only cue is +1 semitone of pitch level per unit
//! (`corpus::synth::voice_for`), which the normaliser removes, so the SVR
//! learns session accidents. To make it recoverable, `voice_for` should tie
//! valence to a cue `f^p` keeps, e.g. pitch range (`range_st += 1.5·val`) or
//! periodicity (breathier, lower-confidence voicing for negative valence).
//!
//! - [`svr`]: the model in plain form and the SMO solver (libsvm's ε-SVR).
//! - [`context`]: the SVR input window and the output smoother.
//! - [`AffectModel`]: the three trained SVRs, serde-ready, with
//!   [`AffectModel::validate`]; [`AffectModel::train`] fits them in
//!   parallel (rayon) from corpus sessions.
//! - [`AffectEstimator`]: the streaming stage, one prosody frame in, one
//!   [A, V, D] out, no allocation after `new`.

pub mod context;
pub mod metrics;
pub mod params;
pub mod reference;
pub mod svr;

use std::sync::Arc;

use ndarray::Array2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::corpus::SessionData;
use crate::prosody::ProsodyFrame;
use crate::rng::SeededRng;
pub use context::{Context, ContextWindow, Smoother};
pub use params::{AffectConfig, AffectParams};
pub use svr::{SvrModel, SvrSet};

/// The attributes, in the order of every `[A, V, D]` array.
pub const ATTRIBUTES: [&str; 3] = ["activation", "valence", "dominance"];

/// Why affect could not be trained or estimated. Nothing in `affect`
/// panics on input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AffectError {
    #[error("invalid affect parameter `{name}`: {reason}")]
    InvalidParameter { name: &'static str, reason: String },
    #[error("no training frames for the affect SVRs")]
    EmptyTrainingSet,
    #[error("session {session}: {what} has {found} values per frame/frames, expected {expected}")]
    DimensionMismatch {
        session: String,
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("session {session}: non-finite {what} at frame {frame}, column {column}")]
    NonFinite {
        session: String,
        what: &'static str,
        frame: usize,
        column: usize,
    },
    #[error("prosody frame {frame}: non-finite feature in column {column}")]
    NonFiniteInput { frame: u64, column: usize },
    #[error("SVR solver did not converge within {iterations} iterations")]
    NotConverged { iterations: usize },
    #[error("invalid affect model ({what}): {problem}")]
    InvalidModel { what: &'static str, problem: String },
}

/// The trained affect estimator in plain form (what the model bundle
/// stores): the input context, the output smoothing and one SVR per
/// attribute.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AffectModel {
    pub context: Context,
    /// Time constant of the one-pole output smoother, s (0: none).
    pub smoothing_time_constant_s: f64,
    pub activation: SvrModel,
    pub valence: SvrModel,
    pub dominance: SvrModel,
}

impl AffectModel {
    /// The SVRs in [A, V, D] order.
    pub fn svrs(&self) -> [&SvrModel; 3] {
        [&self.activation, &self.valence, &self.dominance]
    }

    /// Checks every dimension and value, so that a model read from a file
    /// can be trusted by [`AffectEstimator::new`].
    pub fn validate(&self) -> Result<(), AffectError> {
        if let Some(problem) = self.context.problem() {
            return Err(AffectError::InvalidModel {
                what: "context",
                problem,
            });
        }
        if !(self.smoothing_time_constant_s.is_finite()
            && (0.0..=60.0).contains(&self.smoothing_time_constant_s))
        {
            return Err(AffectError::InvalidModel {
                what: "smoothing",
                problem: format!(
                    "time constant {} s must be within 0 to 60",
                    self.smoothing_time_constant_s
                ),
            });
        }
        for (svr, name) in self.svrs().into_iter().zip(ATTRIBUTES) {
            svr.validate(name)?;
            if svr.dims != self.context.dims() {
                return Err(AffectError::InvalidModel {
                    what: name,
                    problem: format!(
                        "input dimension {} but the context gives {}",
                        svr.dims,
                        self.context.dims()
                    ),
                });
            }
        }
        Ok(())
    }

    /// Trains the three SVRs from corpus sessions (prosody `f^p` and
    /// annotated affect per frame), at most `max_training_frames` frames,
    /// drawn with `seed`.
    pub fn train(
        sessions: &[SessionData],
        params: &AffectParams,
        seed: u64,
    ) -> Result<AffectModel, AffectError> {
        AffectModel::train_with_progress(sessions, params, seed, &|| ())
    }

    /// [`AffectModel::train`], calling `svr_done` as each attribute's SVR
    /// is fitted (from the worker threads; for a progress bar).
    pub fn train_with_progress(
        sessions: &[SessionData],
        params: &AffectParams,
        seed: u64,
        svr_done: &(dyn Fn() + Sync),
    ) -> Result<AffectModel, AffectError> {
        let context = params.context;
        let dims = context.dims();
        let mut inputs = Vec::new();
        let mut targets: [Vec<f64>; 3] = Default::default();
        let mut per_session = Vec::with_capacity(sessions.len());
        for s in sessions {
            check_session(s)?;
            let mut window = ContextWindow::new(context);
            let start = inputs.len();
            inputs.resize(start + s.frames() * dims, 0.0);
            for (frame, out) in s.prosody.iter().zip(inputs[start..].chunks_exact_mut(dims)) {
                window.push(&frame.features, out);
            }
            for (d, t) in targets.iter_mut().enumerate() {
                t.extend(s.affect.column(d).iter().map(|&v| f64::from(v)));
            }
            per_session.push(s.frames());
        }
        let total: usize = per_session.iter().sum();
        if total == 0 {
            return Err(AffectError::EmptyTrainingSet);
        }
        let keep = stratified_sample(&per_session, params.max_training_frames, seed);
        let x: Vec<f64> = keep
            .iter()
            .flat_map(|&k| inputs[k * dims..(k + 1) * dims].iter().copied())
            .collect();
        let gamma = params.gamma.unwrap_or_else(|| scale_gamma(&x, dims));
        let settings = svr::SvrSettings {
            c: params.c,
            epsilon: params.epsilon,
            gamma,
            tolerance: params.tolerance,
            kernel_cache_mb: params.kernel_cache_mb,
            max_iterations: params.max_iterations,
        };
        let fitted: Vec<SvrModel> = targets
            .par_iter()
            .map(|t| {
                let y: Vec<f64> = keep.iter().map(|&k| t[k]).collect();
                let fitted = svr::fit(&x, dims, &y, &settings);
                svr_done();
                fitted
            })
            .collect::<Result<_, _>>()?;
        let [activation, valence, dominance]: [SvrModel; 3] = fitted
            .try_into()
            .map_err(|_| AffectError::EmptyTrainingSet)?;
        Ok(AffectModel {
            context,
            smoothing_time_constant_s: params.smoothing_time_constant_s,
            activation,
            valence,
            dominance,
        })
    }

    /// Batch estimate of one stream: `T × 3` [A, V, D], the same numbers
    /// [`AffectEstimator`] gives frame by frame.
    pub fn predict(&self, prosody: &[ProsodyFrame]) -> Result<Array2<f32>, AffectError> {
        let mut estimator = AffectEstimator::new(self.clone())?;
        let mut out = Array2::zeros((prosody.len(), 3));
        for (frame, mut row) in prosody.iter().zip(out.rows_mut()) {
            let avd = estimator.process(frame)?;
            row.iter_mut().zip(avd).for_each(|(o, v)| *o = v);
        }
        Ok(out)
    }
}

fn check_session(s: &SessionData) -> Result<(), AffectError> {
    let mismatch = |what, expected, found| AffectError::DimensionMismatch {
        session: s.id.clone(),
        what,
        expected,
        found,
    };
    if s.affect.ncols() != 3 {
        return Err(mismatch("affect", 3, s.affect.ncols()));
    }
    if s.affect.nrows() != s.frames() {
        return Err(mismatch("affect (frames)", s.frames(), s.affect.nrows()));
    }
    let non_finite = |what, frame, column| AffectError::NonFinite {
        session: s.id.clone(),
        what,
        frame,
        column,
    };
    for (k, f) in s.prosody.iter().enumerate() {
        if let Some(c) = f.features.iter().position(|v| !v.is_finite()) {
            return Err(non_finite("prosody feature", k, c));
        }
    }
    for ((k, c), v) in s.affect.indexed_iter() {
        if !v.is_finite() {
            return Err(non_finite("affect", k, c));
        }
    }
    Ok(())
}

/// Indices into the concatenated sessions: each session gets a share of
/// `cap` proportional to its length, and one frame drawn uniformly from
/// each of that many equal stretches of it, so that the sample covers every
/// session and all of its time.
fn stratified_sample(lengths: &[usize], cap: Option<usize>, seed: u64) -> Vec<usize> {
    let total: usize = lengths.iter().sum();
    let cap = cap.unwrap_or(total).min(total);
    if cap == total {
        return (0..total).collect();
    }
    let mut rng = SeededRng::new(seed);
    let mut keep = Vec::with_capacity(cap);
    let (mut offset, mut before) = (0usize, 0usize);
    for &len in lengths {
        // Cumulative rounding, so the shares add up to `cap` exactly.
        let upto = ((before + len) as u128 * cap as u128 / total as u128) as usize;
        let share = upto - (before as u128 * cap as u128 / total as u128) as usize;
        for i in 0..share {
            let lo = i * len / share;
            let hi = ((i + 1) * len / share).max(lo + 1);
            keep.push(offset + lo + rng.below((hi - lo) as u64) as usize);
        }
        offset += len;
        before += len;
    }
    keep
}

/// scikit-learn's `gamma = 'scale'`: `1 / (dims · var(X))`, 1 if X is
/// constant.
fn scale_gamma(x: &[f64], dims: usize) -> f64 {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    if var > 0.0 {
        1.0 / (dims as f64 * var)
    } else {
        1.0
    }
}

/// The SVRs are evaluated every this many frames (100 ms) and their output
/// held in between: affect moves over seconds, the window spans 5 s, and
/// the SVRs are most of a stream's per-frame cost. Adds 1.5 frames of delay.
pub const SVR_EVERY_FRAMES: u64 = 4;

/// The streaming affect stage: one [`ProsodyFrame`] in, [A, V, D] in
/// [−1, 1] out. Allocates in `new` only.
#[derive(Clone, Debug)]
pub struct AffectEstimator {
    shared: Arc<SharedAffect>,
    kernel: Vec<f64>,
    window: ContextWindow,
    smoother: Smoother,
    input: Vec<f64>,
    raw: [f64; 3],
    frames: u64,
}

/// The read-only part of affect estimation: the checked model and its
/// SVRs' support vectors laid out for [`SvrSet::predict`]. One per model,
/// shared by every stream (a server's sessions): 180 KiB of support vectors
/// read every fourth frame stay in the caches instead of one copy per
/// session.
#[derive(Debug)]
pub struct SharedAffect {
    model: AffectModel,
    svrs: SvrSet,
}

impl SharedAffect {
    /// Checks the model ([`AffectModel::validate`]).
    pub fn new(model: AffectModel) -> Result<Arc<Self>, AffectError> {
        model.validate()?;
        Ok(Arc::new(SharedAffect {
            svrs: SvrSet::new(&model.svrs()),
            model,
        }))
    }
}

impl AffectEstimator {
    /// Checks the model ([`AffectModel::validate`]) and sets up the stream.
    pub fn new(model: AffectModel) -> Result<Self, AffectError> {
        Ok(AffectEstimator::with_shared(SharedAffect::new(model)?))
    }

    /// A stream of an already checked model, shared with other streams.
    pub fn with_shared(shared: Arc<SharedAffect>) -> Self {
        let context = shared.model.context;
        AffectEstimator {
            kernel: vec![0.0; shared.svrs.distinct_support_vectors()],
            window: ContextWindow::new(context),
            smoother: Smoother::new(shared.model.smoothing_time_constant_s),
            input: vec![0.0; context.dims()],
            raw: [0.0; 3],
            frames: 0,
            shared,
        }
    }

    pub fn model(&self) -> &AffectModel {
        &self.shared.model
    }

    /// The estimate's delay behind the prosody, frames: the window's centre,
    /// the hold between SVR evaluations and the smoother's group delay.
    pub fn delay_frames(&self) -> f64 {
        (self.shared.model.context.frames() - 1) as f64 / 2.0
            + (SVR_EVERY_FRAMES - 1) as f64 / 2.0
            + self.smoother.delay_frames()
    }

    /// The next frame's [A, V, D]. A frame with a non-finite feature is
    /// refused and leaves the state as it was.
    pub fn process(&mut self, frame: &ProsodyFrame) -> Result<[f32; 3], AffectError> {
        if let Some(column) = frame.features.iter().position(|v| !v.is_finite()) {
            return Err(AffectError::NonFiniteInput {
                frame: frame.index,
                column,
            });
        }
        self.window.add(&frame.features);
        if self.frames % SVR_EVERY_FRAMES == 0 {
            self.window.input(&mut self.input);
            self.shared
                .svrs
                .predict(&self.input, &mut self.kernel, &mut self.raw);
            self.raw = self.raw.map(|v| v.clamp(-1.0, 1.0));
        }
        self.frames += 1;
        Ok(self.smoother.push(self.raw).map(|v| v as f32))
    }

    /// Forgets the stream.
    pub fn reset(&mut self) {
        self.window.reset();
        self.smoother.reset();
        self.frames = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stratified_sample_covers_every_session_evenly() {
        let keep = stratified_sample(&[1000, 3000], Some(400), 5);
        assert_eq!(keep.len(), 400);
        assert_eq!(keep.iter().filter(|&&k| k < 1000).count(), 100);
        // One frame in each stretch of 10 frames, strictly increasing.
        assert!(keep.windows(2).all(|w| w[0] < w[1]));
        assert!(keep.iter().enumerate().all(|(i, &k)| k / 10 == i));
        assert_eq!(keep, stratified_sample(&[1000, 3000], Some(400), 5));
        assert_ne!(keep, stratified_sample(&[1000, 3000], Some(400), 6));
        assert_eq!(
            stratified_sample(&[3, 4], Some(100), 5),
            (0..7).collect::<Vec<_>>()
        );
    }

    #[test]
    fn causal_window_gives_mean_and_spread_of_what_it_has_seen() {
        let mut w = ContextWindow::new(Context::CausalStats { frames: 2 });
        let mut out = [0.0; 12];
        w.push(&[1.0; 6], &mut out);
        assert_eq!(
            out,
            [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        w.push(&[3.0; 6], &mut out);
        assert_eq!(&out[..7], &[2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 1.0]);
        w.push(&[7.0; 6], &mut out);
        assert_eq!(&out[..7], &[5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 2.0]);
    }

    #[test]
    fn smoother_step_response_and_delay() {
        let mut s = Smoother::new(1.0);
        // 40 frames of τ = 1 s: the step reaches 1 − e⁻¹.
        s.push([0.0; 3]);
        let mut y = [0.0; 3];
        for _ in 0..40 {
            y = s.push([1.0; 3]);
        }
        assert!((y[0] - (1.0 - (-1.0f64).exp())).abs() < 1e-9);
        assert!(
            (s.delay_frames() - 39.5).abs() < 0.01,
            "{}",
            s.delay_frames()
        );
        assert_eq!(Smoother::new(0.0).delay_frames(), 0.0);
    }
}
