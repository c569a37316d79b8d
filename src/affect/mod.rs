//! Affect estimation (§4.1, §5.1): one ε-SVR per attribute (activation,
//! valence, dominance), RBF kernel, C = 10, ε = 0.1 as in the paper, from
//! the normalised prosody features `f^p`; the estimate `f^â` in [−1, 1].
//!
//! Choices and their measurements are listed below.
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
pub mod svr;

use ndarray::Array2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::corpus::{SeededRng, SessionData};
use crate::prosody::ProsodyFrame;
pub use context::{Context, ContextWindow, Smoother};
pub use params::{AffectConfig, AffectParams};
pub use svr::SvrModel;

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
        let mut fitted = targets
            .par_iter()
            .map(|t| {
                let y: Vec<f64> = keep.iter().map(|&k| t[k]).collect();
                svr::fit(&x, dims, &y, &settings)
            })
            .collect::<Result<Vec<_>, _>>()?
            .into_iter();
        let mut next = || fitted.next().ok_or(AffectError::EmptyTrainingSet);
        Ok(AffectModel {
            context,
            smoothing_time_constant_s: params.smoothing_time_constant_s,
            activation: next()?,
            valence: next()?,
            dominance: next()?,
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

/// The streaming affect stage: one [`ProsodyFrame`] in, [A, V, D] in
/// [−1, 1] out. Allocates in `new` only.
#[derive(Clone, Debug)]
pub struct AffectEstimator {
    model: AffectModel,
    window: ContextWindow,
    smoother: Smoother,
    input: Vec<f64>,
}

impl AffectEstimator {
    /// Checks the model ([`AffectModel::validate`]) and sets up the stream.
    pub fn new(model: AffectModel) -> Result<Self, AffectError> {
        model.validate()?;
        Ok(AffectEstimator {
            window: ContextWindow::new(model.context),
            smoother: Smoother::new(model.smoothing_time_constant_s),
            input: vec![0.0; model.context.dims()],
            model,
        })
    }

    pub fn model(&self) -> &AffectModel {
        &self.model
    }

    /// The estimate's delay behind the prosody, frames: the window's centre
    /// plus the smoother's group delay.
    pub fn delay_frames(&self) -> f64 {
        (self.model.context.frames() - 1) as f64 / 2.0 + self.smoother.delay_frames()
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
        self.window.push(&frame.features, &mut self.input);
        let svrs = self.model.svrs();
        let raw: [f64; 3] = std::array::from_fn(|d| svrs[d].predict(&self.input).clamp(-1.0, 1.0));
        Ok(self.smoother.push(raw).map(|v| v as f32))
    }

    /// Forgets the stream.
    pub fn reset(&mut self) {
        self.window.reset();
        self.smoother.reset();
    }
}
