//! Writes `examples/speech.wav`, the speech sample the README runs: six
//! seconds of the synthetic corpus's source–filter speech (seed 1).
//!
//! `cargo run --example speech_sample` regenerates it.

use gestus_core::audio::wav::write_mono_i16;
use gestus_train::corpus::speech::{synthesise, Voice, SPEECH_RATE_HZ};

fn main() -> anyhow::Result<()> {
    let utterance = synthesise(6.0, &Voice::default(), &[], 1);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/speech.wav");
    write_mono_i16(path, SPEECH_RATE_HZ, &utterance.samples)?;
    println!("wrote {path}");
    Ok(())
}
