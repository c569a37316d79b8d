//! Every WAV encoding and rate the audio stage promises, read through the
//! same path as a live stream: a 200 Hz tone must come out as 200 Hz, at the
//! right level, with one frame per 25 ms.

use crate::common::tone;
use gestus_core::audio::wav::read_analysis;
use gestus_core::prosody::{ProsodyExtractor, ProsodyParams};

fn write(path: &std::path::Path, rate: u32, channels: u16, bits: u16, float: bool, x: &[f32]) {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate,
        bits_per_sample: bits,
        sample_format: if float {
            hound::SampleFormat::Float
        } else {
            hound::SampleFormat::Int
        },
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &s in x {
        // Every channel carries the tone, so the mono mix is the tone.
        for _ in 0..channels {
            match (float, bits) {
                (true, _) => w.write_sample(s).unwrap(),
                (false, 8) => w.write_sample((s * 127.0).round() as i8).unwrap(),
                (false, 16) => w.write_sample((s * 32767.0).round() as i16).unwrap(),
                (false, b) => {
                    let full = ((1i64 << (b - 1)) - 1) as f64;
                    w.write_sample((s as f64 * full).round() as i32).unwrap()
                }
            }
        }
    }
    w.finalize().unwrap();
}

#[test]
fn every_encoding_rate_and_channel_count_reads_the_same_tone() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (16_000u32, 1u16, 16u16, false),
        (16_000, 1, 8, false),
        (16_000, 1, 24, false),
        (16_000, 1, 32, false),
        (16_000, 1, 32, true),
        (8_000, 1, 16, false),
        (22_050, 2, 16, false),
        (44_100, 2, 24, false),
        (48_000, 6, 32, true),
        (96_000, 1, 16, false),
        (192_000, 1, 32, false),
    ];
    for (rate, channels, bits, float) in cases {
        let what = format!(
            "{rate} Hz, {channels} ch, {bits}-bit{}",
            if float { " float" } else { "" }
        );
        let p = dir
            .path()
            .join(format!("{rate}_{channels}_{bits}_{float}.wav"));
        write(
            &p,
            rate,
            channels,
            bits,
            float,
            &tone(200.0, 0.5, 2.0, rate as f64),
        );
        let x = read_analysis(&p).unwrap();
        assert_eq!(x.len(), 32_000, "{what}: 16 kHz length");
        let mut e = ProsodyExtractor::new(ProsodyParams::default());
        let mut frames = Vec::new();
        e.process(&x, &mut |f| frames.push(*f));
        e.finish(&mut |f| frames.push(*f));
        assert_eq!(frames.len(), 80, "{what}");
        for f in &frames[2..78] {
            assert!(
                (f.f0_hz - 200.0).abs() < 2.0,
                "{what}: {} Hz at {:.3} s",
                f.f0_hz,
                f.t_s()
            );
            // 0.5 amplitude: 84.95 dB (8-bit quantisation costs a little).
            assert!(
                (f.intensity_db - 84.95).abs() < 0.3,
                "{what}: {} dB",
                f.intensity_db
            );
        }
    }
}

/// Regression (fuzzing, `fuzz/README.md`): a float sample far beyond full
/// scale overflowed the resampler's FFT and rubato panicked. Now its chunk
/// is refused whole, recoverably, and the stream goes on as if it had never
/// come: the output equals the stream without it.
#[test]
fn a_chunk_with_a_sample_far_beyond_full_scale_is_refused_and_the_stream_goes_on() {
    use gestus_core::audio::{AudioError, AudioInput};
    let x = crate::common::tone(200.0, 0.5, 1.0, 48_000.0);
    let (a, b) = x.split_at(20_000);
    let run = |bad: Option<&[f32]>| {
        let mut input = AudioInput::new(48_000, 1).unwrap();
        let mut out = Vec::new();
        input
            .process_f32(a, &mut |s| out.extend_from_slice(s))
            .unwrap();
        if let Some(bad) = bad {
            let e = input
                .process_f32(bad, &mut |s| out.extend_from_slice(s))
                .unwrap_err();
            assert!(
                matches!(e, AudioError::OutOfRange { index: 20_003, .. }),
                "{e}"
            );
            assert!(e.is_recoverable());
        }
        input
            .process_f32(b, &mut |s| out.extend_from_slice(s))
            .unwrap();
        input.finish(&mut |s| out.extend_from_slice(s)).unwrap();
        out
    };
    let mut bad = vec![0.1f32; 4_800];
    bad[3] = 2.5e38;
    assert_eq!(run(Some(&bad)), run(None));
}

/// Regression (fuzzing, `fuzz/README.md`): a header promising 3.5 GB of
/// samples in a 2 KB file sized a 1.2 GB reservation before the first
/// sample was read. The duration is now at most what the file can hold,
/// and reading it ends in a clear `truncated` error.
#[test]
fn a_header_promising_more_than_the_file_holds_sizes_nothing_by_it() {
    use gestus_core::audio::wav::{WavError, WavSource};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lying.wav");
    write(&p, 48_000, 1, 32, true, &tone(200.0, 0.5, 0.01, 48_000.0));
    let mut bytes = std::fs::read(&p).unwrap();
    // The data chunk's length, after "data".
    let at = bytes.windows(4).position(|w| w == b"data").unwrap() + 4;
    bytes[at..at + 4].copy_from_slice(&0xd232_bd80u32.to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    for source in [
        WavSource::open(&p).unwrap(),
        WavSource::from_bytes("lying.wav", bytes.clone()).unwrap(),
    ] {
        assert!(source.duration_s() <= bytes.len() as f64 / 4.0 / 48_000.0);
        let e = source.analysis_samples().unwrap_err();
        assert!(matches!(e, WavError::Truncated { .. }), "{e}");
    }
}
