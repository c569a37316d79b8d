//! The streaming core's integration tests, in one binary: audio input,
//! prosody, affect, the HSMM decoders, motion capture and the model file.

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/model.rs"]
mod fixture;

mod affect;
mod audio_formats;
mod decode;
mod mocap;
mod model;
mod prosody;
