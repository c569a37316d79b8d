//! Any text as a corpus session's affect CSV.
#![no_main]
use gestus_train::corpus::affect::AffectTrack;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let _ = AffectTrack::parse_csv(text);
});
