//! The corpus side of training: the manifest ([`manifest`]); opening,
//! checking and loading a corpus ([`load`]: [`Corpus`], [`Session`]);
//! affect per frame and the emotion table ([`affect`]); optional ground
//! truth ([`truth`]); manifests for public datasets ([`import`]); the
//! synthetic corpus ([`synth`]), its planted gestures ([`gestures`]) and its
//! speech ([`speech`]); [`SeededRng`] re-exported from [`gestus_core::rng`].

pub mod affect;
pub mod gestures;
pub mod import;
mod load;
pub mod manifest;
pub mod speech;
pub mod synth;
pub mod truth;

pub use load::{
    length_tolerance_s, Corpus, CorpusError, Problem, Session, SessionAffect, SessionData,
    LENGTH_TOLERANCE_FRACTION, MANIFEST_FILE, MIN_LENGTH_TOLERANCE_S,
};
