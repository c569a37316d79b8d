//! The trained affect model ([`AffectModel`], what the model bundle stores)
//! and the streaming stage that runs it ([`AffectEstimator`]): one prosody
//! frame in, [A, V, D] in [−1, 1] out, no allocation after `new`.
//!
//! Delay: the context window's centre, plus the hold between SVR
//! evaluations (1.5 frames), plus the smoother's group delay
//! ([`AffectEstimator::delay_frames`]).

use std::sync::Arc;

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use super::context::{Context, ContextWindow, Smoother};
use super::error::AffectError;
use super::svr::{SvrModel, SvrSet};
use crate::prosody::ProsodyFrame;

/// The attributes, in the order of every `[A, V, D]` array.
pub const ATTRIBUTES: [&str; 3] = ["activation", "valence", "dominance"];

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
        if self.frames.is_multiple_of(SVR_EVERY_FRAMES) {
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
