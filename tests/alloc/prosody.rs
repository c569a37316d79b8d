//! Zero heap allocations per frame after warm-up: a counting global
//! allocator watches the audio input (resampling 44.1 kHz) and the prosody
//! extractor process ten seconds of audio in 10 ms chunks.

use gestus_core::audio::AudioInput;
use gestus_core::prosody::{ProsodyExtractor, ProsodyParams};

use crate::counting_alloc::allocations_in;

#[test]
fn no_allocation_per_frame_after_warm_up() {
    // The counter itself must see an allocation, or this test proves nothing.
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 64]))),
        1
    );
    let rate = 44_100usize;
    let x: Vec<f32> = (0..rate * 11)
        .map(|i| {
            let t = i as f32 / rate as f32;
            let f0 = 120.0 + 40.0 * (t * 0.7).sin();
            0.3 * (2.0 * std::f32::consts::PI * f0 * t).sin() * (t * 3.0).sin().abs()
        })
        .collect();
    let mut audio = AudioInput::new(rate as u32, 1).unwrap();
    let mut prosody = ProsodyExtractor::new(ProsodyParams::default());
    let mut frames = 0u64;
    let mut checksum = 0.0f32;
    let chunk = rate / 100;
    let (warm_up, measured) = x.split_at(rate);
    for c in warm_up.chunks(chunk) {
        audio
            .process_f32(c, &mut |s| prosody.process(s, &mut |f| checksum += f.f0_hz))
            .unwrap();
    }
    let allocations = allocations_in(|| {
        for c in measured.chunks(chunk) {
            audio
                .process_f32(c, &mut |s| {
                    prosody.process(s, &mut |f| {
                        frames += 1;
                        checksum += f.f0_hz;
                    })
                })
                .unwrap();
        }
    });
    println!("{frames} frames, {allocations} allocations (checksum {checksum})");
    assert!(frames >= 390, "only {frames} frames");
    assert_eq!(
        allocations, 0,
        "{allocations} allocations in {frames} frames"
    );
}
