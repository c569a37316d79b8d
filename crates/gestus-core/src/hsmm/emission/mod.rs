//! The HSMM emissions B of paper §4.2: for one [`Structure`] (the names are
//! in [`crate::hsmm::structure`]), a density b_i per gesture class over the
//! frame's prosody f^p and/or affect f^a, trained from the frames of the
//! class's gesture segments and scored once per frame. Delay: none (a frame's
//! scores depend on that frame alone).
//!
//! # The conditional structures
//! All of them come from the same joint 9-D full-covariance GMM per class
//! as `ap`: the conditional given all of f^a is eq. (6)–(10) directly
//! ([`crate::hsmm::gmm::ConditionalGmm`]); given a subset of the affect
//! attributes, the unused ones are marginalised out of the joint — for a
//! Gaussian that is selecting its sub-blocks — so the subsets are exact
//! consequences of one training run ([`EmissionModel::derive`]). `p|a` and
//! `p|ahat` are the same model; what differs is the affect fed to
//! [`EmissionModel::log_likelihoods`] at synthesis (annotated, or the SVR's
//! estimate; see [`Structure::affect_source`]). Both are trained on
//! whichever affect stream the trainer hands to [`frames_by_class`]: by
//! default `p|ahat` gets a joint mixture of its own, fitted on cross-fitted
//! SVR estimates (what synthesis will see), and `ap`/`p|a` the annotation,
//! as in the paper.
//!
//! # Training
//! [`EmissionModel::fit`]: every frame of every segment of class i (its
//! prosody row and affect row) trains b_i, classes in parallel with rayon,
//! each with its own seed derived from the given one, so the result does not
//! depend on the thread count. Variance floors are relative to the variance
//! pooled over all classes (see [`crate::hsmm::gmm`]). A class with fewer
//! frames than the structure has dimensions (an empty class, in practice: a
//! gesture segment is at least 12 frames) falls back to the **broad model**:
//! a single Gaussian over the pooled frames of all classes, which leaves the
//! choice of that class to the HSMM's durations and transitions; the fit
//! reports it ([`ClassFit::fallback`]) and logs a warning.
//!
//! **The affect floor.** In the joint mixtures (`ap` and every `p|…`) the
//! affect dimensions are floored at [`AFFECT_VARIANCE_FLOOR_RATIO`] (3 %)
//! of their pooled variance rather than the 0.1 % of the prosody ones.
//! Affect moves over tens of seconds, so a class's frames from a few
//! training speakers hold only a few distinct affect values: a component
//! then sees almost constant affect, Σ_aa is tiny, and the regression
//! Σ_pa Σ_aa⁻¹ of eq. (9) would turn session accidents into steep slopes
//! that a new speaker's affect extrapolates wildly.
//!
//! **Relative affect.** `ap` and `p|a` are trained on, and fed, the
//! annotated affect minus its own running mean over the prosody normaliser's
//! window ([`crate::affect::reference`];
//! [`EmissionParameters::relative_affect`]): f^p is normalised by the
//! speaker's running statistics, so a session's affect level has nothing in
//! f^p to answer to, and with absolute affect the joint would learn the
//! training sessions' levels. `p|ahat` keeps its estimate as it is (the SVR
//! computes it from f^p, so it is on f^p's reference already); `a` keeps the
//! absolute affect, which is what says which gestures a mood favours.
//!
//! # Per frame
//! [`EmissionModel::log_likelihoods`] writes log b_i for all M classes:
//! O(M·K·d²), allocation-free (factors precomputed at fit or load time), each
//! class's components four at a time in vector registers and bit for bit the
//! one-component formula (see [`crate::hsmm::gmm`]); compiled for AVX2 as
//! well, chosen at run time.
//!
//! # Files
//! [`EmissionParameters`] is the plain serialisable form: the structure's CLI
//! name, one [`crate::hsmm::gmm::Mixture`] per class (for `ap` and every
//! `p|…`, the joint 9-D mixture over [f^a f^p]) and whether it wants relative
//! affect. [`EmissionParameters::validate`] checks a loaded one;
//! [`EmissionModel`] (de)serialises through it.

mod densities;
pub(crate) mod error;
mod frames;

pub use densities::{
    ClassFit, EmissionFit, EmissionModel, EmissionParameters, AFFECT_VARIANCE_FLOOR_RATIO,
};
pub use error::EmissionError;
pub use frames::{frames_by_class, ClassFrames};

#[cfg(test)]
mod tests;
