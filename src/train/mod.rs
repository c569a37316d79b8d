//! Training (paper §3.1, §4.1, §4.2, §5.1): from a corpus to everything
//! `synth` and `serve` need. [`hsmm`] estimates Π, A and D from the gesture
//! segments of clustering.

pub mod hsmm;
