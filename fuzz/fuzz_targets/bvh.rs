//! Any bytes as a BVH file, read as `Bvh::from_file` reads it (invalid
//! UTF-8 replaced).
#![no_main]
use gestus_core::mocap::Bvh;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let _ = Bvh::parse(&String::from_utf8_lossy(bytes));
});
