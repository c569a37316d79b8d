//! The training side's integration tests, in one binary: corpus import and
//! synthesis, clustering, training and evaluation (arm-motion figures
//! included).

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/npz.rs"]
mod npz;
#[path = "../common/planted.rs"]
mod planted;
#[path = "../common/recovery.rs"]
mod recovery;

mod cluster_planted;
mod corpus;
mod corpus_synth;
mod eval;
mod motion;
mod speech_synth;
mod train;
