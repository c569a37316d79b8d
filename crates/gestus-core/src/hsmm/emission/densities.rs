//! The emission densities of one structure for all M classes: training
//! ([`EmissionModel::fit`]), the stored form ([`EmissionParameters`]) and
//! the per-frame scores ([`EmissionModel::log_likelihoods`]).

use multiversion::multiversion;
use ndarray::{Array2, ArrayView2, Axis};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::error::EmissionError;
use super::frames::ClassFrames;
use crate::hsmm::gmm::conditional::ConditionalGmm;
use crate::hsmm::gmm::density::Gmm;
use crate::hsmm::gmm::error::GmmError;
use crate::hsmm::gmm::fit::{FitReport, GmmConfig, GmmParams};
use crate::hsmm::gmm::mixture::Mixture;
use crate::hsmm::{Structure, AFFECT_DIMS, JOINT_DIMS, PROSODY_DIMS, PROSODY_IN_JOINT};

/// Variance floor of the affect dimensions of the joint mixtures, as a
/// fraction of their variance pooled over all classes (module doc).
pub const AFFECT_VARIANCE_FLOOR_RATIO: f64 = 0.03;

/// One class's training outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassFit {
    /// The class's training frames.
    pub frames: usize,
    /// Whether it got the broad model (too few frames).
    pub fallback: bool,
    /// The EM report of its mixture (of the pooled fit for a fallback).
    pub report: FitReport,
}

/// A trained emission model with the per-class outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct EmissionFit {
    pub model: EmissionModel,
    pub classes: Vec<ClassFit>,
}

/// The plain serialisable form of an [`EmissionModel`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmissionParameters {
    /// The structure, by its CLI name.
    pub structure: Structure,
    /// One mixture per gesture class: over f^p (`p`, 6-D diagonal), f^a
    /// (`a`, 3-D diagonal) or [f^a f^p] (`ap` and every `p|…`, 9-D full).
    pub classes: Vec<Mixture>,
    /// Whether the mixtures learnt affect relative to its running mean
    /// ([`crate::affect::reference`]), so the affect given to
    /// [`EmissionModel::log_likelihoods`] must pass through that stage
    /// first. Absent (older bundles): absolute affect.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub relative_affect: bool,
}

impl EmissionParameters {
    /// Checks the class count, each mixture's dimensions and covariance form
    /// against the structure, each mixture ([`Mixture::validate`]) and, for
    /// the conditional structures, that every conditional covariance is
    /// positive definite. Never panics.
    pub fn validate(&self) -> Result<(), EmissionError> {
        EmissionModel::from_parameters(self.clone()).map(drop)
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Densities {
    /// `p`, `a`, `ap`: a GMM per class over the structure's features.
    Mixtures(Vec<Gmm>),
    /// `p|…`: a conditional GMM per class.
    Conditionals(Vec<ConditionalGmm>),
}

/// The emission densities b_i of all M classes for one structure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "EmissionParameters", into = "EmissionParameters")]
pub struct EmissionModel {
    structure: Structure,
    densities: Densities,
    relative_affect: bool,
}

impl TryFrom<EmissionParameters> for EmissionModel {
    type Error = EmissionError;

    fn try_from(parameters: EmissionParameters) -> Result<EmissionModel, EmissionError> {
        EmissionModel::from_parameters(parameters)
    }
}

impl From<EmissionModel> for EmissionParameters {
    fn from(model: EmissionModel) -> EmissionParameters {
        model.parameters()
    }
}

/// Class `class`'s own seed, so that classes fitted in any order on any
/// number of threads draw the same numbers.
fn class_seed(seed: u64, class: usize) -> u64 {
    seed ^ (class as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

impl EmissionModel {
    /// Builds (and validates) the model stored in `parameters`.
    pub fn from_parameters(parameters: EmissionParameters) -> Result<Self, EmissionError> {
        let EmissionParameters {
            structure,
            classes,
            relative_affect,
        } = parameters;
        if relative_affect && !structure.uses_joint() {
            return Err(EmissionError::Invalid(format!(
                "`{structure}` has no joint mixture to have learnt relative affect"
            )));
        }
        if classes.is_empty() {
            return Err(EmissionError::Invalid("no gesture classes".into()));
        }
        let (dims, covariance) = (structure.mixture_dims(), structure.covariance());
        for (class, mixture) in classes.iter().enumerate() {
            if mixture.dims != dims || mixture.covariance != covariance {
                return Err(EmissionError::Invalid(format!(
                    "class {class}: a {}-D {:?} mixture, but `{structure}` needs {dims}-D {covariance:?}",
                    mixture.dims, mixture.covariance
                )));
            }
        }
        let with_class =
            |class: usize| move |source: GmmError| EmissionError::Class { class, source };
        let densities = match structure {
            Structure::ProsodyGivenAffect { given, .. } => {
                let given = given.indices();
                let target: Vec<usize> = PROSODY_IN_JOINT.collect();
                Densities::Conditionals(
                    classes
                        .into_iter()
                        .enumerate()
                        .map(|(class, joint)| {
                            ConditionalGmm::new(joint, &given, &target).map_err(with_class(class))
                        })
                        .collect::<Result<_, _>>()?,
                )
            }
            _ => Densities::Mixtures(
                classes
                    .into_iter()
                    .enumerate()
                    .map(|(class, mixture)| Gmm::new(mixture).map_err(with_class(class)))
                    .collect::<Result<_, _>>()?,
            ),
        };
        Ok(EmissionModel {
            structure,
            densities,
            relative_affect,
        })
    }

    /// The plain parameters (one mixture per class).
    pub fn parameters(&self) -> EmissionParameters {
        let classes = match &self.densities {
            Densities::Mixtures(gmms) => gmms.iter().map(|g| g.mixture().clone()).collect(),
            Densities::Conditionals(c) => c.iter().map(|c| c.joint().clone()).collect(),
        };
        EmissionParameters {
            structure: self.structure,
            classes,
            relative_affect: self.relative_affect,
        }
    }

    pub fn structure(&self) -> Structure {
        self.structure
    }

    /// Whether [`EmissionModel::log_likelihoods`] wants the affect relative
    /// to its running mean ([`EmissionParameters::relative_affect`]).
    pub fn relative_affect(&self) -> bool {
        self.relative_affect
    }

    /// M, the number of gesture classes.
    pub fn classes(&self) -> usize {
        match &self.densities {
            Densities::Mixtures(g) => g.len(),
            Densities::Conditionals(c) => c.len(),
        }
    }

    /// Trains `structure` with `components` (K) per class from each class's
    /// frames (see [`frames_by_class`](super::frames::frames_by_class)), seeded with `seed`. `ap` and every
    /// `p|…` train the same joint mixtures: train one and [`derive`] the
    /// others.
    ///
    /// [`derive`]: EmissionModel::derive
    pub fn fit(
        structure: Structure,
        frames_by_class: &[ClassFrames],
        components: usize,
        seed: u64,
    ) -> Result<EmissionFit, EmissionError> {
        if frames_by_class.is_empty() {
            return Err(EmissionError::InvalidFrames("no gesture classes".into()));
        }
        for (class, frames) in frames_by_class.iter().enumerate() {
            if frames.prosody.len() != frames.affect.len() {
                return Err(EmissionError::InvalidFrames(format!(
                    "class {class}: {} prosody rows but {} affect rows",
                    frames.prosody.len(),
                    frames.affect.len()
                )));
            }
        }
        let params = GmmConfig {
            components,
            covariance: structure.covariance(),
            seed,
            ..GmmConfig::default()
        }
        .check()
        .map_err(|e| EmissionError::Invalid(e.to_string()))?;
        let d = structure.mixture_dims();
        let features: Vec<Array2<f64>> = frames_by_class
            .iter()
            .map(|f| f.features(structure))
            .collect();
        for (class, data) in features.iter().enumerate() {
            if let Some(((frame, column), _)) = data.indexed_iter().find(|(_, v)| !v.is_finite()) {
                return Err(EmissionError::InvalidFrames(format!(
                    "class {class}, frame {frame}: feature {column} of `{structure}` is not finite"
                )));
            }
        }
        let views: Vec<ArrayView2<'_, f64>> = features.iter().map(|f| f.view()).collect();
        let pooled = ndarray::concatenate(Axis(0), &views)
            .map_err(|e| EmissionError::InvalidFrames(e.to_string()))?;
        if pooled.nrows() < d {
            return Err(EmissionError::InvalidFrames(format!(
                "{} frames over all classes, fewer than the {d} dimensions of `{structure}`",
                pooled.nrows()
            )));
        }
        let mut reference_variance = pooled.var_axis(Axis(0), 0.0).to_vec();
        if structure.uses_joint() {
            // The affect dimensions' floor is AFFECT_VARIANCE_FLOOR_RATIO of
            // their pooled variance, whatever the configured ratio.
            let boost = AFFECT_VARIANCE_FLOOR_RATIO / params.config().variance_floor_ratio;
            for v in &mut reference_variance[..AFFECT_DIMS] {
                *v *= boost.max(1.0);
            }
        }
        let broad = if features.iter().any(|f| f.nrows() < d) {
            let one = GmmConfig {
                components: 1,
                ..params.config().clone()
            }
            .check()
            .map_err(|e| EmissionError::Invalid(e.to_string()))?;
            Some(
                one.fit_with_reference_variance(pooled.view(), &reference_variance)
                    .map_err(|e| EmissionError::InvalidFrames(format!("pooled frames: {e}")))?,
            )
        } else {
            None
        };
        let fits: Vec<(Gmm, ClassFit)> = features
            .par_iter()
            .enumerate()
            .map(|(class, data)| fit_class(class, data, &params, &reference_variance, &broad))
            .collect::<Result<_, _>>()?;
        let (mixtures, classes): (Vec<Gmm>, Vec<ClassFit>) = fits.into_iter().unzip();
        let model = EmissionModel::from_parameters(EmissionParameters {
            structure,
            classes: mixtures.into_iter().map(Mixture::from).collect(),
            relative_affect: false,
        })?;
        Ok(EmissionFit { model, classes })
    }

    /// The model of `structure` from this one's joint mixtures, with no
    /// training: `ap` and every `p|…` share them (the subsets by
    /// marginalising the joint, see the module doc).
    pub fn derive(&self, structure: Structure) -> Result<EmissionModel, EmissionError> {
        if !(self.structure.uses_joint() && structure.uses_joint()) {
            return Err(EmissionError::Invalid(format!(
                "`{structure}` cannot be derived from `{}` (only `ap` and `p|…` share the joint mixtures)",
                self.structure
            )));
        }
        let mut parameters = self.parameters();
        parameters.structure = structure;
        EmissionModel::from_parameters(parameters)
    }

    /// log b_i of the frame for every class i into `out` (length M):
    /// `prosody` is f^p, `affect` f^a or f^â as [`Structure::affect_source`]
    /// says (ignored by `p`). Allocation-free, O(M·K·d²); finite for finite
    /// input.
    pub fn log_likelihoods(
        &self,
        prosody: &[f32; PROSODY_DIMS],
        affect: &[f32; AFFECT_DIMS],
        out: &mut [f64],
    ) {
        log_likelihoods_of(self, prosody, affect, out)
    }

    #[inline(always)]
    fn log_likelihoods_inline(
        &self,
        prosody: &[f32; PROSODY_DIMS],
        affect: &[f32; AFFECT_DIMS],
        out: &mut [f64],
    ) {
        assert_eq!(out.len(), self.classes(), "one output per gesture class");
        let mut joint = [0.0; JOINT_DIMS];
        for (x, v) in joint.iter_mut().zip(affect.iter().chain(prosody)) {
            *x = f64::from(*v);
        }
        match &self.densities {
            Densities::Mixtures(gmms) => {
                let features = self.structure.features(&joint);
                for (o, gmm) in out.iter_mut().zip(gmms) {
                    *o = gmm.log_density(features);
                }
            }
            Densities::Conditionals(conditionals) => {
                for (o, conditional) in out.iter_mut().zip(conditionals) {
                    *o = conditional.log_density(&joint);
                }
            }
        }
    }
}

/// Fits one class, or hands it the broad model if it has too few frames.
fn fit_class(
    class: usize,
    data: &Array2<f64>,
    params: &GmmParams,
    reference_variance: &[f64],
    broad: &Option<(Gmm, FitReport)>,
) -> Result<(Gmm, ClassFit), EmissionError> {
    let frames = data.nrows();
    if let (true, Some((gmm, report))) = (frames < data.ncols(), broad) {
        tracing::warn!(
            "gesture class {class} has {frames} training frames; it gets the broad model \
             (one Gaussian over all classes' frames)"
        );
        let fit = ClassFit {
            frames,
            fallback: true,
            report: report.clone(),
        };
        return Ok((gmm.clone(), fit));
    }
    let (gmm, report) = params
        .with_seed(class_seed(params.config().seed, class))
        .fit_with_reference_variance(data.view(), reference_variance)
        .map_err(|source| EmissionError::Class { class, source })?;
    let fit = ClassFit {
        frames,
        fallback: false,
        report,
    };
    Ok((gmm, fit))
}

/// [`EmissionModel::log_likelihoods`], compiled for AVX2 as well and
/// chosen when the CPU has it (see the crate doc: the same results bit for
/// bit).
#[multiversion(targets("x86_64+avx2"))]
fn log_likelihoods_of(
    e: &EmissionModel,
    prosody: &[f32; PROSODY_DIMS],
    affect: &[f32; AFFECT_DIMS],
    out: &mut [f64],
) {
    e.log_likelihoods_inline(prosody, affect, out)
}
