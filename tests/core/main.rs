//! The streaming core's integration tests, in one binary: audio input,
//! prosody, affect, the HSMM decoders, motion capture and the model file;
//! and the source tree's own checks (layering, self-containment).

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/model.rs"]
mod fixture;

mod affect;
mod audio_formats;
mod decode;
mod layering;
mod mocap;
mod model;
mod prosody;
mod repository;
mod retarget;
