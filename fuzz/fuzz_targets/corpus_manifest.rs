//! Any text as a corpus's `corpus.toml`.
#![no_main]
use gestus_train::corpus::manifest::Manifest;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let _ = Manifest::parse(text);
});
