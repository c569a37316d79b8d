//! Speed of the streaming front end on one core: the prosody extractor alone
//! (16 kHz in) and with the audio stage resampling 44.1 kHz. Prints the time
//! per 25 ms frame and the real-time factor after criterion's own report.

use std::time::Instant;

use criterion::{criterion_group, Criterion, Throughput};
use gestus_core::audio::AudioInput;
use gestus_core::prosody::{ProsodyExtractor, ProsodyParams};

const SECONDS: usize = 10;

/// Speech-like audio: a gliding voiced complex, gated into syllables, plus noise.
fn speechlike(rate: usize) -> Vec<f32> {
    let mut seed = 7u32;
    (0..rate * SECONDS)
        .map(|i| {
            let t = i as f32 / rate as f32;
            let f0 = 110.0 + 50.0 * (t * 1.3).sin();
            let gate = (t * 4.0 * std::f32::consts::PI).sin().max(0.0);
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            let noise = (seed >> 9) as f32 / (1u32 << 23) as f32 - 0.5;
            let voice: f32 = (1..6)
                .map(|k| (2.0 * std::f32::consts::PI * f0 * k as f32 * t).sin() / k as f32)
                .sum();
            0.2 * gate * voice + 0.01 * noise
        })
        .collect()
}

fn run_prosody(x: &[f32], e: &mut ProsodyExtractor) -> u64 {
    let mut frames = 0;
    for c in x.chunks(160) {
        e.process(c, &mut |_| frames += 1);
    }
    e.finish(&mut |_| frames += 1);
    frames
}

fn run_front_end(x: &[f32], a: &mut AudioInput, e: &mut ProsodyExtractor) -> u64 {
    let mut frames = 0;
    for c in x.chunks(441) {
        a.process_f32(c, &mut |s| e.process(s, &mut |_| frames += 1))
            .unwrap();
    }
    a.finish(&mut |s| e.process(s, &mut |_| frames += 1))
        .unwrap();
    e.finish(&mut |_| frames += 1);
    frames
}

fn bench(c: &mut Criterion) {
    let x16 = speechlike(16_000);
    let x44 = speechlike(44_100);
    let frames = (SECONDS * 40) as u64;
    let mut g = c.benchmark_group("prosody");
    g.throughput(Throughput::Elements(frames));
    let mut e = ProsodyExtractor::new(ProsodyParams::default());
    g.bench_function("extractor_16k_10s", |b| {
        b.iter(|| run_prosody(&x16, &mut e))
    });
    g.bench_function("front_end_44k1_10s", |b| {
        b.iter(|| {
            let mut a = AudioInput::new(44_100, 1).unwrap();
            run_front_end(&x44, &mut a, &mut e)
        })
    });
    g.finish();
}

/// The figures the README quotes, measured directly.
fn summary() {
    let x16 = speechlike(16_000);
    let x44 = speechlike(44_100);
    let mut e = ProsodyExtractor::new(ProsodyParams::default());
    let reps = 20;
    for (name, resample) in [
        ("extractor, 16 kHz in", false),
        ("front end, 44.1 kHz in", true),
    ] {
        let start = Instant::now();
        let mut frames = 0;
        for _ in 0..reps {
            frames += if resample {
                let mut a = AudioInput::new(44_100, 1).unwrap();
                run_front_end(&x44, &mut a, &mut e)
            } else {
                run_prosody(&x16, &mut e)
            };
        }
        let s = start.elapsed().as_secs_f64();
        println!(
            "prosody {name}: {:.2} µs per 25 ms frame, real-time factor {:.0}× on one core",
            s / frames as f64 * 1e6,
            (reps * SECONDS) as f64 / s
        );
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
