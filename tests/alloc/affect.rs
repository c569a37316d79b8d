//! Zero heap allocations per frame: a counting global allocator watches the
//! affect estimator process a minute of prosody frames after `new`.

use gestus_core::affect::{AffectConfig, AffectEstimator};
use gestus_core::prosody::ProsodyFrame;
use gestus_core::rng::SeededRng;
use gestus_train::corpus::SessionData;
use ndarray::Array2;

use crate::counting_alloc::allocations_in;

fn frames(n: usize, seed: u64) -> Vec<ProsodyFrame> {
    let mut rng = SeededRng::new(seed);
    (0..n)
        .map(|k| ProsodyFrame {
            index: k as u64,
            features: std::array::from_fn(|_| rng.normal() as f32),
            ..ProsodyFrame::default()
        })
        .collect()
}

#[test]
fn no_allocation_per_frame_after_new() {
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 64]))),
        1
    );
    let prosody = frames(1000, 1);
    let affect = Array2::from_shape_fn((1000, 3), |(k, d)| {
        ((k as f32 / 100.0).sin() * [0.8, 0.4, -0.6][d]).clamp(-1.0, 1.0)
    });
    let session = SessionData {
        id: "a".into(),
        group: "g".into(),
        gesture: Array2::zeros((1000, 24)),
        prosody,
        affect,
        labels: None,
        f0_hz: None,
    };
    let params = AffectConfig {
        max_training_frames: Some(300),
        ..AffectConfig::default()
    }
    .check()
    .unwrap();
    let model = gestus_train::train::affect::train(&[session], &params, 1).unwrap();
    let mut live = AffectEstimator::new(model).unwrap();
    let stream = frames(2400, 2);
    let mut sum = 0.0f32;
    let n = allocations_in(|| {
        for f in &stream {
            let avd = live.process(f).unwrap();
            sum += avd[0] + avd[1] + avd[2];
        }
        live.reset();
        sum += live.process(&stream[0]).unwrap()[0];
    });
    assert!(sum.is_finite());
    assert_eq!(n, 0, "{n} allocations in 2400 frames");
}
