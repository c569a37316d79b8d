//! Affect-estimator parameters, linfa style: a plain [`AffectConfig`]
//! checked once by [`AffectConfig::check`] into the [`AffectParams`] that
//! training trusts.

use super::context::Context;
use super::error::AffectError;

/// Unchecked affect-estimator parameters. C and ε are the paper's (§5.1);
/// the rest is this module's choice (see the module doc of [`super`]).
#[derive(Clone, Debug, PartialEq)]
pub struct AffectConfig {
    /// SVR penalty C (paper: 10).
    pub c: f64,
    /// SVR tube half-width ε (paper: 0.1).
    pub epsilon: f64,
    /// γ of the RBF kernel; `None` is scikit-learn's `gamma = 'scale'`,
    /// `1 / (dims · var(X))` over the training inputs.
    pub gamma: Option<f64>,
    /// The SVR input built from the prosody stream.
    pub context: Context,
    /// Training frames kept per attribute (stratified over sessions and
    /// time, seeded); `None` keeps all. Prediction cost grows with it.
    pub max_training_frames: Option<usize>,
    /// Time constant of the one-pole output smoother, s (0: none).
    pub smoothing_time_constant_s: f64,
    /// Solver stopping tolerance on the maximal KKT violation (libsvm: 10⁻³).
    pub tolerance: f64,
    /// Kernel-row cache per attribute, MB.
    pub kernel_cache_mb: usize,
    /// Solver iteration limit per attribute.
    pub max_iterations: usize,
}

impl Default for AffectConfig {
    fn default() -> Self {
        AffectConfig {
            c: 10.0,
            epsilon: 0.1,
            gamma: None,
            context: Context::CausalStats { frames: 200 },
            max_training_frames: Some(2000),
            smoothing_time_constant_s: 0.5,
            tolerance: 1e-3,
            kernel_cache_mb: 100,
            max_iterations: 10_000_000,
        }
    }
}

/// Checked [`AffectConfig`].
#[derive(Clone, Debug, PartialEq)]
pub struct AffectParams(AffectConfig);

impl std::ops::Deref for AffectParams {
    type Target = AffectConfig;
    fn deref(&self) -> &AffectConfig {
        &self.0
    }
}

fn invalid(name: &'static str, reason: impl Into<String>) -> AffectError {
    AffectError::InvalidParameter {
        name,
        reason: reason.into(),
    }
}

impl AffectConfig {
    pub fn check(self) -> Result<AffectParams, AffectError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.c) {
            return Err(invalid(
                "c",
                format!("{} must be finite and positive", self.c),
            ));
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(invalid(
                "epsilon",
                format!("{} must be finite and ≥ 0", self.epsilon),
            ));
        }
        if let Some(g) = self.gamma {
            if !positive(g) {
                return Err(invalid("gamma", format!("{g} must be finite and positive")));
            }
        }
        if let Some(p) = self.context.problem() {
            return Err(invalid("context", p));
        }
        if self.max_training_frames == Some(0) {
            return Err(invalid("max_training_frames", "must be at least 1"));
        }
        if !(self.smoothing_time_constant_s.is_finite()
            && (0.0..=60.0).contains(&self.smoothing_time_constant_s))
        {
            return Err(invalid(
                "smoothing_time_constant_s",
                format!(
                    "{} must be within 0 to 60 s",
                    self.smoothing_time_constant_s
                ),
            ));
        }
        if !positive(self.tolerance) {
            return Err(invalid("tolerance", "must be finite and positive"));
        }
        if self.kernel_cache_mb == 0 {
            return Err(invalid("kernel_cache_mb", "must be at least 1"));
        }
        if self.max_iterations == 0 {
            return Err(invalid("max_iterations", "must be at least 1"));
        }
        Ok(AffectParams(self))
    }
}
