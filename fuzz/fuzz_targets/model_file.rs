//! Any bytes as a model file (gzip-compressed JSON), read and checked as
//! `Model::load` does.
#![no_main]
use gestus_core::model::Model;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let _ = Model::from_file_bytes(bytes);
});
