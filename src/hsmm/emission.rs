//! The HSMM emission structures B of paper §4.2: per gesture class i a
//! density b_i over the frame's prosody f^p (6-D, [`crate::prosody::FEATURE_NAMES`])
//! and/or affect f^a (3-D: activation, valence, dominance).
//!
//! | [`Structure`] | CLI name | b_i | covariance |
//! |---|---|---|---|
//! | `Prosody` | `p` | GMM over f^p, eq. (3) | diagonal |
//! | `Affect` | `a` | GMM over f^a, eq. (3) | diagonal |
//! | `Joint` | `ap` | GMM over f^ap = [f^a f^p], eq. (4)–(5) | full, 9 × 9 |
//! | `ProsodyGivenAffect` | `p\|a`, `p\|ahat` | b_i(f^p \| f^a), eq. (6)–(10) | from the joint |
//! | `ProsodyGivenAffect` on a subset | `p\|A`, `p\|V`, `p\|D`, `p\|AV`, `p\|AD`, `p\|VD` and `p\|Ahat`, … `p\|VDhat` | b_i(f^p \| chosen affect dims) | from the joint |
//!
//! Names: a lower-case `a` is the whole affect vector; capitals name the
//! attributes (A activation, V valence, D dominance, always in that order;
//! `p|AVD` is accepted for `p|a`, and `p|â` for `p|ahat`); the suffix `hat`
//! marks the estimated affect f^â of the SVR. [`Structure::ALL`] lists all
//! seventeen, [`Structure::PAPER`] the paper's five.
//!
//! # The conditional structures
//! All of them come from the same joint 9-D full-covariance GMM per class
//! as `ap`: the conditional given all of f^a is eq. (6)–(10) directly
//! ([`ConditionalGmm`]); given a subset of the affect attributes, the
//! unused ones are marginalised out of the joint — for a Gaussian that is
//! selecting its sub-blocks — so the subsets are exact consequences of one
//! training run ([`EmissionModel::derive`]). `p|a` and `p|ahat` are the same
//! model; what differs is the affect fed to [`EmissionModel::log_likelihoods`]
//! at synthesis (annotated, or the SVR's estimate; see
//! [`Structure::affect_source`]). Both are trained on whichever affect
//! stream the trainer hands to [`frames_by_class`]: the trainer (`train`,
//! `HatAffect`) by default fits `p|ahat` a joint mixture of its own on
//! cross-fitted SVR estimates — what synthesis will see, and measured
//! better — and `ap`/`p|a` on the annotation as in the paper.
//!
//! # Training
//! [`EmissionModel::fit`]: every frame of every segment of class i (its
//! prosody row and affect row) trains b_i, classes in parallel with rayon,
//! each with its own seed derived from the given one, so the result does not
//! depend on the thread count. Variance floors are relative to the variance
//! pooled over all classes (see [`super::gmm`]). A class with fewer frames
//! than the structure has dimensions (an empty class, in practice: a gesture
//! segment is at least 12 frames) falls back to the **broad model**: a single
//! Gaussian over the pooled frames of all classes, which leaves the choice of
//! that class to the HSMM's durations and transitions; the fit reports it
//! ([`ClassFit::fallback`]) and logs a warning.
//!
//! **The affect floor.** In the joint mixtures (`ap` and every `p|…`) the
//! affect dimensions are floored at [`AFFECT_VARIANCE_FLOOR_RATIO`] (3 %)
//! of their pooled variance rather than the 0.1 % of the prosody ones.
//! Affect moves over tens of seconds, so a class's frames from a few
//! training speakers hold only a few distinct affect values: a component
//! then sees almost constant affect, Σ_aa is tiny, and the regression
//! Σ_pa Σ_aa⁻¹ of eq. (9) turns session accidents into steep slopes that a
//! new speaker's affect extrapolates wildly.
//!
//! **Relative affect** (issue 7). `ap` and `p|a` are trained on, and fed, the
//! annotated affect minus its own running mean over the prosody normaliser's
//! window ([`crate::affect::reference`];
//! [`EmissionParameters::relative_affect`]), not the affect itself: f^p is
//! normalised by the speaker's running statistics, so the affect level of a
//! session has nothing in f^p to answer to, and with absolute affect the joint
//! learnt the training sessions' levels — the held-out frames' log b of their
//! own planted class (M = 8, nats/frame): `p` 1.70, the joint's f^p marginal
//! 3.15, `p|a` 2.86 (worse than ignoring affect), `p|a` given relative affect
//! 3.17 (the table in [`crate::affect::reference`]). `p|ahat` keeps its
//! estimate as it is: the SVR computes it from f^p, so it is on f^p's reference
//! already (made relative, its D_KL^d at M = 8 went from 3.51 to 3.78). `a`
//! keeps the absolute affect, which is what says which gestures a mood favours.
//! Measured on the default synthetic corpus (`gestus eval … --structures
//! p,a,ap,p|a,p|ahat --sweep none --resamples 20`; lower is better; `p`
//! 3.61 and 0.19 / 0.22 / 0.28 at M = 8, 3.84 and 0.69 / 0.97 / 1.30 at
//! M = 40):
//!
//! | `p\|a` | D_KL^d, M = 8 | D_KL^gp(16 / 32 / 64), M = 8 | D_KL^d, M = 40 | D_KL^gp, M = 40 |
//! |---|---|---|---|---|
//! | absolute affect, per-class floor K / n_i (3–100 %) | 3.66 | 0.12 / 0.16 / 0.20 | 3.84 | 0.65 / 0.84 / 1.08 |
//! | relative affect, per-class floor K / n_i | 3.39 | 0.10 / 0.15 / 0.20 | 3.81 | 0.61 / 0.74 / 0.98 |
//! | **relative affect, 3 % floor (now)** | **3.45** | **0.11 / 0.15 / 0.19** | **3.73** | **0.58 / 0.74 / 0.95** |
//!
//! Only relative affect makes `p|a` beat `p` on durations at both M, and
//! significantly (paired t-test over the resamples: −0.16 nats, p = 2·10⁻⁵
//! at M = 8; −0.11, p = 3·10⁻⁴ at M = 40). The per-class floor K / n_i
//! (the squared standard error of a component's affect mean, tried first
//! for the same symptom) is not needed once its cause is gone, and without
//! it the M = 40 duration gain is significant (with it: −0.03, p = 0.23).
//! A longer prosody normaliser was the first suspect and is not the cause
//! (measurements in [`crate::prosody::normalise`]). `tests/eval.rs`
//! guards the ordering at M = 8 and M = 40.
//!
//! # Per frame
//! [`EmissionModel::log_likelihoods`] writes log b_i for all M classes:
//! O(M·K·d²), allocation-free (factors precomputed at fit or load time), each
//! class's components four at a time in vector registers and bit for bit the
//! one-component formula (see [`super::gmm`]). At M = 40, K = 4 (`cargo
//! bench --bench emission`, µs per frame, shared machine, three runs each):
//! `p` 1.6–1.8, `a` 1.4–1.6, `ap` 2.8–3.2, `p|ahat` 4.3–4.8, `p|AV`
//! 4.1–4.4; one component at a time they were 2.5–3.5, 2.5–2.8, 6.3–10.0,
//! 11.2–15.1 and 10.0–10.7. What is left of `p|ahat` is about half glibc's
//! `exp` and `ln` (6 and 2 calls per class), which stay for the same bits.
//!
//! # Files
//! [`EmissionParameters`] is the plain serialisable form: the structure's CLI
//! name, one [`Mixture`] per class (for `ap` and every `p|…`, the joint 9-D
//! mixture over [f^a f^p]) and whether it wants relative affect.
//! [`EmissionParameters::validate`] checks a loaded one; [`EmissionModel`]
//! (de)serialises through it.

use std::fmt;
use std::str::FromStr;

use multiversion::multiversion;
use ndarray::{Array2, ArrayView2, Axis};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::gmm::{
    ConditionalGmm, Covariance, FitReport, Gmm, GmmConfig, GmmError, GmmParams, Mixture,
};
use crate::segment::GestureSegment;

/// Variance floor of the affect dimensions of the joint mixtures, as a
/// fraction of their variance pooled over all classes (module doc).
pub const AFFECT_VARIANCE_FLOOR_RATIO: f64 = 0.03;

/// Dimensions of f^p.
pub const PROSODY_DIMS: usize = 6;
/// Dimensions of f^a: activation, valence, dominance.
pub const AFFECT_DIMS: usize = 3;
/// Dimensions of f^ap = [f^a f^p].
pub const JOINT_DIMS: usize = AFFECT_DIMS + PROSODY_DIMS;
/// Where f^p sits in f^ap.
const PROSODY_IN_JOINT: std::ops::Range<usize> = AFFECT_DIMS..JOINT_DIMS;
/// The attribute letters, in the order of f^a.
const AFFECT_LETTERS: [char; AFFECT_DIMS] = ['A', 'V', 'D'];

/// A non-empty subset of the affect attributes a conditional structure is
/// given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct AffectDims(u8);

impl AffectDims {
    /// Activation, valence and dominance: the whole f^a.
    pub const ALL: AffectDims = AffectDims(0b111);
    pub const ACTIVATION: AffectDims = AffectDims(0b001);
    pub const VALENCE: AffectDims = AffectDims(0b010);
    pub const DOMINANCE: AffectDims = AffectDims(0b100);
    pub const ACTIVATION_VALENCE: AffectDims = AffectDims(0b011);
    pub const ACTIVATION_DOMINANCE: AffectDims = AffectDims(0b101);
    pub const VALENCE_DOMINANCE: AffectDims = AffectDims(0b110);
    /// Every subset: all three, the single attributes, the pairs.
    pub const SUBSETS: [AffectDims; 7] = [
        AffectDims::ALL,
        AffectDims::ACTIVATION,
        AffectDims::VALENCE,
        AffectDims::DOMINANCE,
        AffectDims::ACTIVATION_VALENCE,
        AffectDims::ACTIVATION_DOMINANCE,
        AffectDims::VALENCE_DOMINANCE,
    ];

    /// The indices into f^a (0 activation, 1 valence, 2 dominance), in order.
    pub fn indices(self) -> Vec<usize> {
        (0..AFFECT_DIMS)
            .filter(|j| self.0 & (1 << j) != 0)
            .collect()
    }

    /// "a" for all three, else the capitals in A, V, D order.
    fn letters(self) -> String {
        if self == AffectDims::ALL {
            return "a".into();
        }
        self.indices().iter().map(|&j| AFFECT_LETTERS[j]).collect()
    }

    /// The subset named by `letters` ("a", "AVD", or capitals in A, V, D
    /// order).
    fn parse(letters: &str) -> Option<AffectDims> {
        if letters == "a" || letters == "AVD" {
            return Some(AffectDims::ALL);
        }
        let mut mask = 0u8;
        for c in letters.chars() {
            mask |= 1 << AFFECT_LETTERS.iter().position(|&l| l == c)?;
        }
        let dims = AffectDims(mask);
        (mask != 0 && dims.letters() == letters).then_some(dims)
    }
}

/// Which affect stream drives a structure at synthesis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AffectSource {
    /// The annotated f^a (corpus ground truth, or a client's own affect).
    Annotated,
    /// The SVR's estimate f^â from prosody (§4.1).
    Estimated,
}

/// An emission structure of §4.2 (the module doc has the table and names).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Structure {
    /// `p`: GMM over f^p, diagonal covariances.
    Prosody,
    /// `a`: GMM over f^a, diagonal covariances.
    Affect,
    /// `ap`: GMM over [f^a f^p], full covariances.
    Joint,
    /// `p|…`: prosody given the `given` affect attributes, from the joint.
    ProsodyGivenAffect {
        given: AffectDims,
        source: AffectSource,
    },
}

const fn conditional(given: AffectDims, source: AffectSource) -> Structure {
    Structure::ProsodyGivenAffect { given, source }
}

impl Structure {
    /// `p|a`.
    pub const PROSODY_GIVEN_AFFECT: Structure =
        conditional(AffectDims::ALL, AffectSource::Annotated);
    /// `p|ahat`.
    pub const PROSODY_GIVEN_ESTIMATED_AFFECT: Structure =
        conditional(AffectDims::ALL, AffectSource::Estimated);
    /// The paper's five: `p`, `a`, `ap`, `p|a`, `p|ahat`.
    pub const PAPER: [Structure; 5] = [
        Structure::Prosody,
        Structure::Affect,
        Structure::Joint,
        Structure::PROSODY_GIVEN_AFFECT,
        Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
    ];
    /// All seventeen: the paper's five, then `p|A`, `p|Ahat`, `p|V`, …,
    /// `p|VDhat`.
    pub const ALL: [Structure; 17] = {
        let mut all = [Structure::Prosody; 17];
        let mut i = 0;
        while i < 5 {
            all[i] = Structure::PAPER[i];
            i += 1;
        }
        let mut s = 1;
        while s < AffectDims::SUBSETS.len() {
            all[3 + 2 * s] = conditional(AffectDims::SUBSETS[s], AffectSource::Annotated);
            all[4 + 2 * s] = conditional(AffectDims::SUBSETS[s], AffectSource::Estimated);
            s += 1;
        }
        all
    };

    /// Which affect stream this structure reads at synthesis; `None` for `p`.
    pub fn affect_source(self) -> Option<AffectSource> {
        match self {
            Structure::Prosody => None,
            Structure::Affect | Structure::Joint => Some(AffectSource::Annotated),
            Structure::ProsodyGivenAffect { source, .. } => Some(source),
        }
    }

    /// Whether its densities are (derived from) the joint 9-D mixture.
    pub fn uses_joint(self) -> bool {
        matches!(
            self,
            Structure::Joint | Structure::ProsodyGivenAffect { .. }
        )
    }

    /// Dimensions of the mixture trained for this structure.
    fn mixture_dims(self) -> usize {
        match self {
            Structure::Prosody => PROSODY_DIMS,
            Structure::Affect => AFFECT_DIMS,
            _ => JOINT_DIMS,
        }
    }

    /// The covariance form of the trained mixture.
    fn covariance(self) -> Covariance {
        if self.uses_joint() {
            Covariance::Full
        } else {
            Covariance::Diagonal
        }
    }

    /// The frame's features this structure's mixture is over, from f^ap.
    fn features(self, joint: &[f64; JOINT_DIMS]) -> &[f64] {
        match self {
            Structure::Prosody => &joint[PROSODY_IN_JOINT],
            Structure::Affect => &joint[..AFFECT_DIMS],
            _ => joint,
        }
    }
}

impl fmt::Display for Structure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Structure::Prosody => f.write_str("p"),
            Structure::Affect => f.write_str("a"),
            Structure::Joint => f.write_str("ap"),
            Structure::ProsodyGivenAffect { given, source } => {
                let hat = match source {
                    AffectSource::Annotated => "",
                    AffectSource::Estimated => "hat",
                };
                write!(f, "p|{}{hat}", given.letters())
            }
        }
    }
}

impl FromStr for Structure {
    type Err = EmissionError;

    fn from_str(name: &str) -> Result<Structure, EmissionError> {
        let unknown = || EmissionError::UnknownStructure(name.to_string());
        match name {
            "p" => return Ok(Structure::Prosody),
            "a" => return Ok(Structure::Affect),
            "ap" => return Ok(Structure::Joint),
            "p|â" => return Ok(Structure::PROSODY_GIVEN_ESTIMATED_AFFECT),
            _ => {}
        }
        let letters = name.strip_prefix("p|").ok_or_else(unknown)?;
        let (letters, source) = match letters.strip_suffix("hat") {
            Some(letters) => (letters, AffectSource::Estimated),
            None => (letters, AffectSource::Annotated),
        };
        let given = AffectDims::parse(letters).ok_or_else(unknown)?;
        Ok(conditional(given, source))
    }
}

impl TryFrom<String> for Structure {
    type Error = EmissionError;

    fn try_from(name: String) -> Result<Structure, EmissionError> {
        name.parse()
    }
}

impl From<Structure> for String {
    fn from(structure: Structure) -> String {
        structure.to_string()
    }
}

/// Why an emission model could not be built, trained or loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EmissionError {
    #[error(
        "unknown emission structure `{0}` (known: p, a, ap, p|a, p|ahat, and p|X or p|Xhat \
         with X one of A, V, D, AV, AD, VD)"
    )]
    UnknownStructure(String),
    /// One class's mixture could not be fitted or is invalid.
    #[error("emission of gesture class {class}: {source}")]
    Class {
        class: usize,
        #[source]
        source: GmmError,
    },
    /// The parameters do not fit the structure (class count, dimensions,
    /// covariance form), or a model cannot be derived from another.
    #[error("emission model: {0}")]
    Invalid(String),
    /// The training frames are inconsistent with the segments.
    #[error("emission training frames: {0}")]
    InvalidFrames(String),
}

/// The training frames of one gesture class: row r of `prosody` and of
/// `affect` is the same frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ClassFrames {
    /// f^p per frame.
    pub prosody: Vec<[f32; PROSODY_DIMS]>,
    /// f^a per frame (annotated or estimated: the trainer's choice).
    pub affect: Vec<[f32; AFFECT_DIMS]>,
}

impl ClassFrames {
    /// Frames of the class.
    pub fn len(&self) -> usize {
        self.prosody.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prosody.is_empty()
    }

    /// The n × d matrix of the features `structure` is trained on.
    fn features(&self, structure: Structure) -> Array2<f64> {
        let d = structure.mixture_dims();
        let mut out = Array2::zeros((self.len(), d));
        for ((mut row, p), a) in out
            .rows_mut()
            .into_iter()
            .zip(&self.prosody)
            .zip(&self.affect)
        {
            let mut joint = [0.0; JOINT_DIMS];
            for (x, v) in joint.iter_mut().zip(a.iter().chain(p)) {
                *x = f64::from(*v);
            }
            for (x, v) in row.iter_mut().zip(structure.features(&joint)) {
                *x = *v;
            }
        }
        out
    }
}

/// Gathers, per class `0..classes`, every frame of every segment of that
/// class: its row of the session's `prosody` (T × 6) and `affect` (T × 3 —
/// annotated, or the SVR's estimate to train on what synthesis sees).
pub fn frames_by_class(
    segments: &[GestureSegment],
    prosody: &[ArrayView2<'_, f32>],
    affect: &[ArrayView2<'_, f32>],
    classes: usize,
) -> Result<Vec<ClassFrames>, EmissionError> {
    let bad = |s: String| Err(EmissionError::InvalidFrames(s));
    if prosody.len() != affect.len() {
        return bad(format!(
            "{} prosody sessions but {} affect sessions",
            prosody.len(),
            affect.len()
        ));
    }
    for (s, (p, a)) in prosody.iter().zip(affect).enumerate() {
        if p.ncols() != PROSODY_DIMS || a.ncols() != AFFECT_DIMS {
            return bad(format!(
                "session {s}: prosody is {:?}, affect {:?} (want T × {PROSODY_DIMS}, T × {AFFECT_DIMS})",
                p.dim(),
                a.dim()
            ));
        }
    }
    let mut out = vec![ClassFrames::default(); classes];
    for segment in segments {
        let GestureSegment {
            session,
            start_frame,
            end_frame,
            class,
        } = *segment;
        if class >= classes || session >= prosody.len() {
            return bad(format!(
                "segment {segment:?}: class or session out of range ({classes} classes, {} sessions)",
                prosody.len()
            ));
        }
        let frames = prosody[session].nrows().min(affect[session].nrows());
        if start_frame > end_frame || end_frame > frames {
            return bad(format!(
                "segment {segment:?} runs past the session's {frames} frames"
            ));
        }
        let target = &mut out[class];
        for t in start_frame..end_frame {
            target
                .prosody
                .push(std::array::from_fn(|j| prosody[session][[t, j]]));
            target
                .affect
                .push(std::array::from_fn(|j| affect[session][[t, j]]));
        }
    }
    Ok(out)
}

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
    /// frames (see [`frames_by_class`]), seeded with `seed`. `ap` and every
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::affect::AffectEstimator;
    use crate::corpus::speech::{synthesise, Voice};
    use crate::hsmm::gmm::tests::{
        assert_close_log, assert_same, random_full_mixture, standard_normal, ReferenceConditional,
        ReferenceGmm,
    };
    use crate::prosody::{ProsodyExtractor, ProsodyFrame};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// M classes whose prosody and affect means differ, with prosody
    /// correlated with affect within each class.
    fn planted_frames(classes: usize, frames: usize, seed: u64) -> Vec<ClassFrames> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..classes)
            .map(|i| {
                let centre = 3.0 * i as f32;
                let mut out = ClassFrames::default();
                for _ in 0..frames {
                    let a: [f32; 3] = std::array::from_fn(|j| {
                        0.2 * i as f32 * (j as f32 - 1.0) + 0.3 * standard_normal(&mut rng) as f32
                    });
                    let p: [f32; 6] = std::array::from_fn(|j| {
                        centre + a[j % 3] * 2.0 + standard_normal(&mut rng) as f32
                    });
                    out.prosody.push(p);
                    out.affect.push(a);
                }
                out
            })
            .collect()
    }

    /// One class's density, one component at a time.
    enum Reference {
        Mixture(ReferenceGmm),
        Conditional(ReferenceConditional),
    }

    #[test]
    fn default_model_log_likelihoods_equal_the_reference_bit_for_bit() {
        let model = crate::model::Model::default_model().unwrap();
        // Real inputs: synthetic speech through the model's own prosody
        // extractor and affect SVRs, then the same frames pushed far out.
        let speech = synthesise(12.0, &Voice::default(), &[], 7).samples;
        let mut extractor = ProsodyExtractor::new(model.prosody_params().unwrap());
        let mut estimator = AffectEstimator::new(model.affect.clone()).unwrap();
        let mut frames = Vec::new();
        let mut push = |f: &ProsodyFrame| frames.push((f.features, estimator.process(f).unwrap()));
        extractor.process(&speech, &mut push);
        extractor.finish(&mut push);
        assert!(frames.len() > 400, "{} frames", frames.len());
        let far: Vec<_> = frames
            .iter()
            .step_by(10)
            .flat_map(|(p, a)| [1e3f32, 1e6].map(|s| (p.map(|v| v * s + s), a.map(|v| v * s - s))))
            .collect();
        frames.extend(far);
        let target: Vec<usize> = PROSODY_IN_JOINT.collect();
        assert_eq!(model.structures(), Structure::ALL);
        for structure in model.structures() {
            let emission = model.emission_model(structure).unwrap();
            let classes = emission.parameters().classes;
            let mut out = vec![0.0; classes.len()];
            let references: Vec<Reference> = classes
                .iter()
                .map(|mixture| match structure {
                    Structure::ProsodyGivenAffect { given, .. } => Reference::Conditional(
                        ReferenceConditional::new(mixture, &given.indices(), &target),
                    ),
                    _ => Reference::Mixture(ReferenceGmm::new(mixture)),
                })
                .collect();
            for (p, a) in &frames {
                emission.log_likelihoods(p, a, &mut out);
                let x: [f64; JOINT_DIMS] =
                    std::array::from_fn(|j| f64::from(if j < 3 { a[j] } else { p[j - 3] }));
                for (i, (value, reference)) in out.iter().zip(&references).enumerate() {
                    let expected = match reference {
                        Reference::Conditional(r) => r.log_density(&x),
                        Reference::Mixture(r) => r.log_density(structure.features(&x)),
                    };
                    assert_same(*value, expected, &format!("`{structure}` class {i}"));
                }
            }
        }
    }

    #[test]
    fn structure_names_round_trip() {
        let names: Vec<String> = Structure::ALL.iter().map(|s| s.to_string()).collect();
        assert_eq!(
            names,
            [
                "p", "a", "ap", "p|a", "p|ahat", "p|A", "p|Ahat", "p|V", "p|Vhat", "p|D", "p|Dhat",
                "p|AV", "p|AVhat", "p|AD", "p|ADhat", "p|VD", "p|VDhat"
            ]
        );
        for s in Structure::ALL {
            assert_eq!(s.to_string().parse::<Structure>().unwrap(), s);
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{s}\""));
            assert_eq!(serde_json::from_str::<Structure>(&json).unwrap(), s);
        }
        assert_eq!(
            "p|AVD".parse::<Structure>().unwrap(),
            Structure::PROSODY_GIVEN_AFFECT
        );
        assert_eq!(
            "p|â".parse::<Structure>().unwrap(),
            Structure::PROSODY_GIVEN_ESTIMATED_AFFECT
        );
        for bad in [
            "", "P", "pa", "p|", "p|hat", "p|VA", "p|AA", "p|X", "p|ahatt", "a|p",
        ] {
            assert!(
                matches!(
                    bad.parse::<Structure>(),
                    Err(EmissionError::UnknownStructure(_))
                ),
                "{bad}"
            );
        }
        assert_eq!(Structure::Prosody.affect_source(), None);
        assert_eq!(
            "p|VDhat".parse::<Structure>().unwrap().affect_source(),
            Some(AffectSource::Estimated)
        );
    }

    #[test]
    fn frames_are_gathered_by_class() {
        let prosody = Array2::from_shape_fn((10, 6), |(t, j)| (t * 10 + j) as f32);
        let affect = Array2::from_shape_fn((10, 3), |(t, j)| -((t * 10 + j) as f32));
        let segments = [
            GestureSegment {
                session: 0,
                start_frame: 0,
                end_frame: 4,
                class: 1,
            },
            GestureSegment {
                session: 0,
                start_frame: 4,
                end_frame: 7,
                class: 0,
            },
            GestureSegment {
                session: 0,
                start_frame: 7,
                end_frame: 10,
                class: 1,
            },
        ];
        let frames = frames_by_class(&segments, &[prosody.view()], &[affect.view()], 3).unwrap();
        assert_eq!(
            frames.iter().map(ClassFrames::len).collect::<Vec<_>>(),
            [3, 7, 0]
        );
        assert_eq!(frames[0].prosody[0], [40.0, 41.0, 42.0, 43.0, 44.0, 45.0]);
        assert_eq!(frames[1].affect[4], [-70.0, -71.0, -72.0]);
        let past_end = [GestureSegment {
            session: 0,
            start_frame: 8,
            end_frame: 11,
            class: 0,
        }];
        assert!(frames_by_class(&past_end, &[prosody.view()], &[affect.view()], 3).is_err());
        assert!(frames_by_class(&segments, &[prosody.view()], &[affect.view()], 1).is_err());
        assert!(frames_by_class(&segments, &[affect.view()], &[affect.view()], 3).is_err());
    }

    #[test]
    fn fitted_prosody_model_prefers_the_true_class() {
        let frames = planted_frames(4, 300, 1);
        for structure in [Structure::Prosody, Structure::Joint] {
            let fit = EmissionModel::fit(structure, &frames, 2, 7).unwrap();
            assert!(fit.classes.iter().all(|c| !c.fallback));
            let mut out = [0.0; 4];
            let mut correct = 0;
            for (i, class) in frames.iter().enumerate() {
                for (p, a) in class.prosody.iter().zip(&class.affect).take(100) {
                    fit.model.log_likelihoods(p, a, &mut out);
                    let best = (0..4).max_by(|&x, &y| out[x].total_cmp(&out[y])).unwrap();
                    correct += usize::from(best == i);
                }
            }
            assert!(correct > 380, "{structure}: {correct} of 400");
        }
    }

    #[test]
    fn conditional_emissions_are_joint_over_affect_marginal() {
        let frames = planted_frames(3, 400, 2);
        let joint = EmissionModel::fit(Structure::Joint, &frames, 3, 1)
            .unwrap()
            .model;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for structure in Structure::ALL
            .into_iter()
            .filter(|s| s.uses_joint() && *s != Structure::Joint)
        {
            let Structure::ProsodyGivenAffect { given, .. } = structure else {
                unreachable!()
            };
            let model = joint.derive(structure).unwrap();
            let given = given.indices();
            let both: Vec<usize> = given.iter().copied().chain(PROSODY_IN_JOINT).collect();
            let mut out = [0.0; 3];
            for _ in 0..20 {
                let p: [f32; 6] = std::array::from_fn(|_| 4.0 * standard_normal(&mut rng) as f32);
                let a: [f32; 3] = std::array::from_fn(|_| rng.random::<f32>() * 2.0 - 1.0);
                model.log_likelihoods(&p, &a, &mut out);
                let x: Vec<f64> = a.iter().chain(&p).map(|&v| f64::from(v)).collect();
                for (i, mixture) in joint.parameters().classes.iter().enumerate() {
                    let joint_density = Gmm::new(mixture.select(&both).unwrap()).unwrap();
                    let affect_density = Gmm::new(mixture.select(&given).unwrap()).unwrap();
                    let xb: Vec<f64> = both.iter().map(|&j| x[j]).collect();
                    let xg: Vec<f64> = given.iter().map(|&j| x[j]).collect();
                    let expected = joint_density.log_density(&xb) - affect_density.log_density(&xg);
                    assert_close_log(out[i], expected);
                }
            }
        }
        // p|a and p|ahat are one model; fitting p|a directly gives it too.
        let direct = EmissionModel::fit(Structure::PROSODY_GIVEN_AFFECT, &frames, 3, 1)
            .unwrap()
            .model;
        assert_eq!(direct.parameters().classes, joint.parameters().classes);
        assert!(Structure::PAPER[..2]
            .iter()
            .all(|&s| joint.derive(s).is_err()));
    }

    #[test]
    fn fit_is_deterministic_on_any_thread_count() {
        let frames = planted_frames(5, 200, 3);
        let fit = || {
            EmissionModel::fit(Structure::Joint, &frames, 3, 42)
                .unwrap()
                .model
        };
        let single = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(fit);
        assert_eq!(fit(), single);
    }

    #[test]
    fn tiny_classes_fall_back_to_the_broad_model() {
        let mut frames = planted_frames(3, 200, 4);
        frames[1] = ClassFrames::default();
        frames[2].prosody.truncate(5);
        frames[2].affect.truncate(5);
        let fit = EmissionModel::fit(Structure::PROSODY_GIVEN_AFFECT, &frames, 4, 0).unwrap();
        let fallback: Vec<bool> = fit.classes.iter().map(|c| c.fallback).collect();
        assert_eq!(fallback, [false, true, true]);
        let classes = fit.model.parameters().classes;
        assert_eq!(classes[1], classes[2]);
        assert_eq!(classes[1].components(), 1);
        let mut out = [0.0; 3];
        fit.model.log_likelihoods(&[0.0; 6], &[0.0; 3], &mut out);
        assert!(out.iter().all(|v| v.is_finite()));
        let empty = vec![ClassFrames::default(); 2];
        assert!(EmissionModel::fit(Structure::Prosody, &empty, 2, 0).is_err());
        let mut nan = planted_frames(2, 50, 4);
        nan[1].affect[3][2] = f32::NAN;
        let error = EmissionModel::fit(Structure::Joint, &nan, 2, 0).unwrap_err();
        assert!(error.to_string().contains("class 1, frame 3"), "{error}");
    }

    #[test]
    fn far_inputs_give_finite_log_likelihoods() {
        let frames = planted_frames(2, 200, 5);
        let joint = EmissionModel::fit(Structure::Joint, &frames, 2, 0)
            .unwrap()
            .model;
        for structure in Structure::ALL {
            let model = if structure.uses_joint() {
                joint.derive(structure).unwrap()
            } else {
                EmissionModel::fit(structure, &frames, 2, 0).unwrap().model
            };
            let mut out = [0.0; 2];
            model.log_likelihoods(&[1e6; 6], &[-1e6; 3], &mut out);
            assert!(out.iter().all(|v| v.is_finite()), "{structure}: {out:?}");
        }
    }

    #[test]
    fn parameters_validate_and_round_trip() {
        let frames = planted_frames(2, 200, 6);
        let model = EmissionModel::fit(Structure::PROSODY_GIVEN_ESTIMATED_AFFECT, &frames, 2, 0)
            .unwrap()
            .model;
        let json = serde_json::to_string(&model).unwrap();
        assert!(json.contains("\"structure\":\"p|ahat\""));
        let back: EmissionModel = serde_json::from_str(&json).unwrap();
        assert_eq!(back, model);
        let good = model.parameters();
        good.validate().unwrap();

        let mut wrong_structure = good.clone();
        wrong_structure.structure = Structure::Prosody;
        assert!(matches!(
            wrong_structure.validate(),
            Err(EmissionError::Invalid(_))
        ));
        let mut no_classes = good.clone();
        no_classes.classes.clear();
        assert!(no_classes.validate().is_err());
        let mut corrupt = good.clone();
        corrupt.classes[1].weights[0] += 0.1;
        assert!(matches!(
            corrupt.validate(),
            Err(EmissionError::Class { class: 1, .. })
        ));
        let mut not_pd = good.clone();
        not_pd.classes[0].covariances[..81]
            .iter_mut()
            .for_each(|v| *v = 1.0);
        assert!(not_pd.validate().is_err());

        let mut value: serde_json::Value = serde_json::from_str(&json).unwrap();
        value["classes"][0]["dims"] = serde_json::json!(6);
        assert!(serde_json::from_value::<EmissionModel>(value).is_err());
        assert!(
            serde_json::from_str::<EmissionModel>("{\"structure\":\"p|Q\",\"classes\":[]}")
                .is_err()
        );
    }

    #[test]
    fn random_joint_mixtures_give_exact_subset_conditionals() {
        // Independent of any fit: hand-made joint mixtures with strong
        // affect–prosody correlations.
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let classes: Vec<Mixture> = (0..3)
            .map(|_| random_full_mixture(9, 4, &mut rng))
            .collect();
        let joint = EmissionModel::from_parameters(EmissionParameters {
            structure: Structure::Joint,
            classes: classes.clone(),
            relative_affect: false,
        })
        .unwrap();
        let model = joint.derive("p|AD".parse().unwrap()).unwrap();
        let mut out = [0.0; 3];
        let p = [0.5, -1.0, 2.0, 0.0, 0.3, -0.7];
        let a = [0.2, 0.9, -0.4];
        model.log_likelihoods(&p, &a, &mut out);
        for (i, mixture) in classes.iter().enumerate() {
            let both = [0, 2, 3, 4, 5, 6, 7, 8];
            let xb: Vec<f64> = [a[0], a[2]]
                .iter()
                .chain(&p)
                .map(|&v| f64::from(v))
                .collect();
            let expected = Gmm::new(mixture.select(&both).unwrap())
                .unwrap()
                .log_density(&xb)
                - Gmm::new(mixture.select(&[0, 2]).unwrap())
                    .unwrap()
                    .log_density(&[f64::from(a[0]), f64::from(a[2])]);
            assert_close_log(out[i], expected);
        }
    }

    #[test]
    fn relative_affect_survives_the_file_and_derivation_and_only_joints_take_it() {
        let frames = planted_frames(2, 200, 5);
        let mut joint = EmissionModel::fit(Structure::Joint, &frames, 2, 1)
            .unwrap()
            .model
            .parameters();
        let json = serde_json::to_string(&joint).unwrap();
        assert!(!json.contains("relative_affect"), "written only when true");
        joint.relative_affect = true;
        let model = EmissionModel::from_parameters(joint.clone()).unwrap();
        assert!(model.relative_affect());
        let back: EmissionModel =
            serde_json::from_str(&serde_json::to_string(&model).unwrap()).unwrap();
        assert!(back.relative_affect());
        assert!(model
            .derive(Structure::PROSODY_GIVEN_AFFECT)
            .unwrap()
            .relative_affect());
        let mut p = EmissionModel::fit(Structure::Prosody, &frames, 2, 1)
            .unwrap()
            .model
            .parameters();
        p.relative_affect = true;
        let err = EmissionModel::from_parameters(p).unwrap_err().to_string();
        assert!(
            err.contains("`p`") && err.contains("relative affect"),
            "{err}"
        );
    }
}
