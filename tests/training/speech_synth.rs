//! The synthetic corpus's speech is speech-like enough to test with: the
//! prosody extractor tracks its planted F0 (gross pitch error ≤ 2 %) and its
//! voicing, for low, middle and high voices.

use gestus_core::prosody::{ProsodyExtractor, ProsodyParams};
use gestus_train::corpus::speech::{synthesise, Voice};

#[test]
fn the_extractor_tracks_the_planted_f0() {
    let voices = [
        Voice {
            base_f0_hz: 85.0,
            range_st: 4.0,
            loudness: 0.3,
            syllable_rate_hz: 3.5,
        },
        Voice::default(),
        Voice {
            base_f0_hz: 200.0,
            range_st: 7.0,
            loudness: 0.7,
            syllable_rate_hz: 5.0,
        },
        Voice {
            base_f0_hz: 260.0,
            range_st: 9.0,
            loudness: 0.9,
            syllable_rate_hz: 4.5,
        },
    ];
    let (mut scored, mut gross, mut voicing_errors, mut voicing_scored) = (0, 0, 0, 0);
    for (i, voice) in voices.iter().enumerate() {
        for seed in 0..3 {
            let u = synthesise(20.0, voice, &[], 100 * i as u64 + seed);
            let mut e = ProsodyExtractor::new(ProsodyParams::default());
            let mut frames = Vec::new();
            e.process(&u.samples, &mut |f| frames.push(*f));
            e.finish(&mut |f| frames.push(*f));
            assert_eq!(frames.len(), u.f0_truth_hz.len());
            for (f, &truth) in frames.iter().zip(&u.f0_truth_hz) {
                if truth < 0.0 {
                    continue;
                }
                voicing_scored += 1;
                if (truth > 0.0) != f.is_voiced() {
                    voicing_errors += 1;
                }
                if truth > 0.0 && f.is_voiced() {
                    scored += 1;
                    if ((f.f0_hz - truth) / truth).abs() > 0.2 {
                        gross += 1;
                    }
                }
            }
        }
    }
    let gpe = gross as f64 / scored as f64;
    let vde = voicing_errors as f64 / voicing_scored as f64;
    println!(
        "synthetic speech: GPE {:.2} % over {scored} frames, VDE {:.2} %",
        gpe * 100.0,
        vde * 100.0
    );
    assert!(scored > 2000, "only {scored} voiced frames scored");
    assert!(gpe <= 0.02, "gross pitch error {:.2} %", gpe * 100.0);
    assert!(vde <= 0.10, "voicing decision error {:.2} %", vde * 100.0);
}

#[test]
fn the_same_seed_gives_the_same_speech() {
    let a = synthesise(3.0, &Voice::default(), &[1.0, 2.0], 5);
    let b = synthesise(3.0, &Voice::default(), &[1.0, 2.0], 5);
    assert_eq!(a.samples, b.samples);
    let c = synthesise(3.0, &Voice::default(), &[1.0, 2.0], 6);
    assert_ne!(a.samples, c.samples);
}

#[test]
fn stressed_syllables_fall_on_the_requested_times() {
    let stress = [0.8, 2.1, 3.4];
    let u = synthesise(4.5, &Voice::default(), &stress, 3);
    for &t in &stress {
        let s = u
            .syllables
            .iter()
            .find(|s| s.stressed && t >= s.start_s && t < s.nucleus_end_s + 0.05);
        assert!(
            s.is_some(),
            "no stressed syllable at {t} s: {:?}",
            u.syllables
        );
    }
}
