//! Arbitrary PCM in arbitrary chunks into a stream session: a `start` built
//! from the input (any rate, channel count, format, lag; checked as the
//! server checks it), then each chunk as one binary message, then the end.
//! A chunk the server refuses (not whole samples, NaN samples) ends the
//! session as it ends a connection. Must never panic.
#![no_main]
use std::sync::{Arc, OnceLock};

use gestus::server::fuzzing::PcmSession;
use gestus_core::model::Model;
use gestus_core::pipeline::SharedModel;
use libfuzzer_sys::arbitrary::{self, Arbitrary};
use libfuzzer_sys::fuzz_target;

/// Rates a client may name, and out-of-range ones.
const RATES_HZ: [u32; 10] = [
    16_000, 8_000, 11_025, 22_050, 44_100, 48_000, 96_000, 192_000, 7_999, 192_001,
];

#[derive(Arbitrary, Debug)]
struct Stream {
    rate: u8,
    channels: u8,
    f32le: bool,
    lag_ms: u16,
    chunks: Vec<Vec<u8>>,
}

fn model() -> &'static (Model, Arc<SharedModel>) {
    static MODEL: OnceLock<(Model, Arc<SharedModel>)> = OnceLock::new();
    MODEL.get_or_init(|| {
        let model = Model::default_model().expect("the built-in model loads");
        let shared = SharedModel::new(&model).expect("the built-in model is valid");
        (model, shared)
    })
}

fuzz_target!(|s: Stream| {
    let (model, shared) = model();
    let start = format!(
        r#"{{"type":"start","sample_rate":{},"format":"{}","channels":{},"lag_ms":{},"pace":"asap"}}"#,
        RATES_HZ[s.rate as usize % RATES_HZ.len()],
        if s.f32le { "f32le" } else { "s16le" },
        s.channels % 9,
        s.lag_ms % 3000,
    );
    let Ok(mut session) = PcmSession::start(model, shared, &start) else {
        return;
    };
    for chunk in &s.chunks {
        if session.push(chunk).is_err() {
            return;
        }
    }
    let _ = session.finish();
});
