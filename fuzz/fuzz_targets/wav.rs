//! Any bytes as a WAV file, opened and read whole to 16 kHz mono as
//! `gestus synth`, `prosody` and `affect` read their input. Must return
//! an error or the samples, never panic or allocate past the bound.
#![no_main]
use gestus_core::audio::wav::WavSource;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    if let Ok(source) = WavSource::from_bytes("fuzz.wav", bytes.to_vec()) {
        let _ = source.analysis_samples();
    }
});
