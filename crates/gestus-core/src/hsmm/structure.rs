//! The names of the HSMM emission structures B of paper §4.2: per gesture
//! class i a density b_i over the frame's prosody f^p (6-D,
//! [`crate::prosody::FEATURE_NAMES`]) and/or affect f^a (3-D: activation,
//! valence, dominance), and the layout of f^ap = [f^a f^p].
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

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::emission::error::EmissionError;
use super::gmm::mixture::Covariance;

/// Dimensions of f^p.
pub const PROSODY_DIMS: usize = 6;
/// Dimensions of f^a: activation, valence, dominance.
pub const AFFECT_DIMS: usize = 3;
/// Dimensions of f^ap = [f^a f^p].
pub const JOINT_DIMS: usize = AFFECT_DIMS + PROSODY_DIMS;
/// Where f^p sits in f^ap.
pub(crate) const PROSODY_IN_JOINT: std::ops::Range<usize> = AFFECT_DIMS..JOINT_DIMS;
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
    pub(crate) fn mixture_dims(self) -> usize {
        match self {
            Structure::Prosody => PROSODY_DIMS,
            Structure::Affect => AFFECT_DIMS,
            _ => JOINT_DIMS,
        }
    }

    /// The covariance form of the trained mixture.
    pub(crate) fn covariance(self) -> Covariance {
        if self.uses_joint() {
            Covariance::Full
        } else {
            Covariance::Diagonal
        }
    }

    /// The frame's features this structure's mixture is over, from f^ap.
    pub(crate) fn features(self, joint: &[f64; JOINT_DIMS]) -> &[f64] {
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
