//! Known answers for the prosody extractor: tones, harmonic complexes, a
//! missing fundamental, a glide, noise, silence, DC, the intensity of a sine,
//! and invariance to chunking.

use crate::common::{harmonics, interior, prosody, tone, white_noise, SeededRng, SR};
use gestus_core::audio::AudioInput;
use gestus_core::prosody::{ProsodyExtractor, ProsodyFrame, ProsodyParams};
use proptest::prelude::*;

const F0S_HZ: [f64; 10] = [
    60.0, 75.0, 100.0, 130.0, 180.0, 240.0, 320.0, 420.0, 510.0, 600.0,
];

fn assert_f0_within(frames: &[ProsodyFrame], f0_hz: f64, tolerance: f64, what: &str) {
    for f in interior(frames) {
        let err = (f.f0_hz as f64 - f0_hz).abs() / f0_hz;
        assert!(
            err <= tolerance,
            "{what}: frame {} at {:.3} s reads {} Hz, want {f0_hz} Hz ± {:.0} %",
            f.index,
            f.t_s(),
            f.f0_hz,
            tolerance * 100.0
        );
    }
}

#[test]
fn pure_tones_across_the_range_read_within_one_percent() {
    for &f0 in &F0S_HZ {
        let frames = prosody(&tone(f0, 0.5, 1.0, SR));
        assert_f0_within(&frames, f0, 0.01, "tone");
        assert!(interior(&frames).iter().all(|f| f.confidence > 0.9));
    }
}

#[test]
fn harmonic_complexes_read_their_fundamental() {
    let amps: Vec<f64> = (1..=10).map(|k| 0.4 / k as f64).collect();
    for &f0 in &F0S_HZ {
        let frames = prosody(&harmonics(f0, &amps, 1.0, SR));
        assert_f0_within(&frames, f0, 0.01, "harmonic complex");
    }
}

#[test]
fn a_missing_fundamental_is_still_heard() {
    // Harmonics 2..6 only: no energy at F0, the period is still 1/F0.
    for &f0 in &F0S_HZ {
        if f0 * 6.0 > 7_500.0 {
            continue;
        }
        let amps = [0.0, 0.3, 0.25, 0.2, 0.15, 0.1];
        let frames = prosody(&harmonics(f0, &amps, 1.0, SR));
        assert_f0_within(&frames, f0, 0.01, "missing fundamental");
    }
}

#[test]
fn a_pitch_glide_is_tracked() {
    // Exponential glide 90 → 360 Hz over 2 s: f(t) = 90·4^(t/2).
    let n = (2.0 * SR) as usize;
    let mut phase = 0.0f64;
    let x: Vec<f32> = (0..n)
        .map(|i| {
            let t = i as f64 / SR;
            phase += 2.0 * std::f64::consts::PI * 90.0 * 4f64.powf(t / 2.0) / SR;
            (0.5 * phase.sin()) as f32
        })
        .collect();
    for f in interior(&prosody(&x)) {
        let want = 90.0 * 4f64.powf(f.t_s() / 2.0);
        let err = (f.f0_hz as f64 - want).abs() / want;
        assert!(
            err < 0.02,
            "glide at {:.3} s: {} Hz, want {want:.1}",
            f.t_s(),
            f.f0_hz
        );
    }
}

#[test]
fn white_noise_is_unvoiced() {
    for seed in 1..4 {
        let frames = prosody(&white_noise(0.3, 2.0, seed));
        let voiced = frames.iter().filter(|f| f.is_voiced()).count();
        assert_eq!(
            voiced,
            0,
            "seed {seed}: {voiced} of {} noise frames voiced",
            frames.len()
        );
    }
}

#[test]
fn silence_and_dc_are_unvoiced_with_zero_confidence() {
    for x in [
        vec![0.0f32; 16_000],
        vec![0.25f32; 16_000],
        vec![-1.0f32; 16_000],
    ] {
        let frames = prosody(&x);
        assert_eq!(frames.len(), 40);
        for f in &frames {
            assert_eq!(f.f0_hz, 0.0);
            assert_eq!(f.confidence, 0.0);
            assert!(f.features.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn a_quiet_pause_between_tones_is_unvoiced() {
    let mut x = tone(150.0, 0.5, 1.0, SR);
    x.extend(white_noise(0.0005, 0.5, 9));
    x.extend(tone(150.0, 0.5, 1.0, SR));
    let frames = prosody(&x);
    let pause = &frames[42..58];
    assert!(pause.iter().all(|f| !f.is_voiced()), "pause frames voiced");
}

#[test]
fn intensity_of_a_sine_of_known_amplitude() {
    // Mean square A²/2 in dB re (2·10⁻⁵)²: A = 1 gives 90.97 dB.
    for &amplitude in &[1.0, 0.5, 0.1, 0.01] {
        let frames = prosody(&tone(220.0, amplitude, 1.0, SR));
        let want = 10.0 * (amplitude * amplitude / 2.0 / 4.0e-10f64).log10();
        for f in interior(&frames) {
            assert!(
                (f.intensity_db as f64 - want).abs() < 0.1,
                "amplitude {amplitude}: {} dB, want {want:.2} dB",
                f.intensity_db
            );
        }
    }
}

#[test]
fn one_frame_per_full_hop_with_centres_on_the_clock() {
    for n in [400usize, 799, 800, 1200, 16_000, 16_399] {
        let frames = prosody(&tone(200.0, 0.3, n as f64 / SR, SR));
        assert_eq!(frames.len(), n / 400, "{n} samples");
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(f.index, k as u64);
            assert!((f.t_s() - 0.025 * (k + 1) as f64).abs() < 1e-12);
        }
    }
    assert!(prosody(&[0.1; 399]).is_empty());
}

#[test]
fn the_normalised_features_settle_on_a_steady_voice() {
    // Ten seconds of a steady vowel-like complex: z-scores of a constant
    // signal must not drift off, and deltas must vanish.
    let amps = [0.3, 0.2, 0.1, 0.05];
    let frames = prosody(&harmonics(140.0, &amps, 10.0, SR));
    for f in &frames[300..390] {
        assert!(
            f.features.iter().all(|v| v.is_finite() && v.abs() < 3.0),
            "{f:?}"
        );
        assert!(f.features[3..].iter().all(|d| d.abs() < 0.05), "{f:?}");
    }
}

/// Speech-like test audio: voiced stretches of varying pitch, noise, silence.
fn mixed_audio(seconds: f64, seed: u64) -> Vec<f32> {
    let mut rng = SeededRng::new(seed);
    let mut x = Vec::new();
    while (x.len() as f64) < seconds * SR {
        let len = 0.1 + 0.4 * rng.uniform();
        match rng.next_u64() % 3 {
            0 => x.extend(harmonics(
                80.0 + 300.0 * rng.uniform(),
                &[0.3, 0.2, 0.1],
                len,
                SR,
            )),
            1 => x.extend(white_noise(0.05, len, rng.next_u64())),
            _ => x.extend(std::iter::repeat_n(0.0, (len * SR) as usize)),
        }
    }
    x
}

fn in_chunks(x: &[f32], sizes: &[usize], rate_hz: u32) -> Vec<ProsodyFrame> {
    let mut audio = AudioInput::new(rate_hz, 1).unwrap();
    let mut e = ProsodyExtractor::new(ProsodyParams::default());
    let mut out = Vec::new();
    let mut rest = x;
    let mut i = 0;
    while !rest.is_empty() {
        let n = sizes[i % sizes.len()].min(rest.len());
        audio
            .process_f32(&rest[..n], &mut |s| e.process(s, &mut |f| out.push(*f)))
            .unwrap();
        rest = &rest[n..];
        i += 1;
    }
    audio
        .finish(&mut |s| e.process(s, &mut |f| out.push(*f)))
        .unwrap();
    e.finish(&mut |f| out.push(*f));
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// The same audio in random chunk sizes (1 sample to several seconds)
    /// gives bit-identical frames, at 16 kHz and through the resampler.
    #[test]
    fn chunking_never_changes_a_frame(
        seed in 0u64..1000,
        sizes in prop::collection::vec(
            prop_oneof![1usize..8, 8usize..2000, 2000usize..100_000], 1..12),
        resample in any::<bool>(),
    ) {
        let rate = if resample { 44_100 } else { 16_000 };
        let x16 = mixed_audio(3.0, seed);
        let x: Vec<f32> = if resample {
            // 44.1 kHz audio: the same mixture rendered at the higher rate.
            let n = x16.len() * 441 / 160;
            (0..n).map(|i| x16[i * 160 / 441]).collect()
        } else {
            x16
        };
        let whole = in_chunks(&x, &[usize::MAX], rate);
        let chunked = in_chunks(&x, &sizes, rate);
        prop_assert_eq!(whole.len(), chunked.len());
        for (a, b) in whole.iter().zip(&chunked) {
            prop_assert_eq!(a, b);
        }
    }
}

/// Extractors sharing one plan, taking turns chunk by chunk as a server's
/// sessions do, give each stream exactly the frames of an extractor of its
/// own: the plan holds nothing a stream writes.
#[test]
fn streams_sharing_a_plan_match_streams_on_their_own() {
    let params = ProsodyParams::default();
    let plan = ProsodyExtractor::plan(&params);
    let streams: Vec<Vec<f32>> = (0..3).map(|seed| mixed_audio(2.0, seed)).collect();
    let alone: Vec<Vec<ProsodyFrame>> = streams
        .iter()
        .map(|x| in_chunks(x, &[usize::MAX], 16_000))
        .collect();
    let mut shared: Vec<_> = streams
        .iter()
        .map(|_| ProsodyExtractor::with_plan(params.clone(), plan.clone()))
        .collect();
    let mut out = vec![Vec::new(); streams.len()];
    let chunk = 320;
    let longest = streams.iter().map(Vec::len).max().unwrap_or(0);
    for at in (0..longest).step_by(chunk) {
        for (s, x) in streams.iter().enumerate() {
            let piece = &x[at.min(x.len())..(at + chunk).min(x.len())];
            shared[s].process(piece, &mut |f| out[s].push(*f));
        }
    }
    for (s, e) in shared.iter_mut().enumerate() {
        e.finish(&mut |f| out[s].push(*f));
    }
    assert!(alone.iter().all(|frames| frames.len() > 50));
    assert_eq!(out, alone);
}
