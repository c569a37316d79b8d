//! `gestus prosody` end to end: the CSV contract, and one clear line of error
//! (naming the file) with a non-zero exit for every kind of bad input.

use std::path::{Path, PathBuf};

use crate::common::{gestus, tone, SPEECH_WAV, SR};

fn write_wav(path: &Path, spec: hound::WavSpec, samples: &[f32]) {
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        match (spec.sample_format, spec.bits_per_sample) {
            (hound::SampleFormat::Float, _) => w.write_sample(s).unwrap(),
            (_, 8) => w.write_sample((s * 127.0) as i8).unwrap(),
            (_, 16) => w.write_sample((s * 32767.0) as i16).unwrap(),
            (_, b) => w
                .write_sample((s as f64 * ((1i64 << (b - 1)) - 1) as f64) as i32)
                .unwrap(),
        }
    }
    w.finalize().unwrap();
}

fn spec(rate: u32, bits: u16, float: bool) -> hound::WavSpec {
    hound::WavSpec {
        channels: 1,
        sample_rate: rate,
        bits_per_sample: bits,
        sample_format: if float {
            hound::SampleFormat::Float
        } else {
            hound::SampleFormat::Int
        },
    }
}

/// Asserts a failed run with one line of error that names `path` and says `what`.
fn assert_clear_error(args: &[&str], path: &Path, what: &str) {
    let (code, stdout, stderr) = gestus(args);
    assert_eq!(code, 1, "exit code for {what}; stderr: {stderr}");
    assert!(stdout.is_empty(), "stdout for {what}: {stdout}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "one line for {what}: {stderr}"
    );
    assert!(
        stderr.contains(&path.display().to_string()),
        "names the file: {stderr}"
    );
    assert!(
        stderr.to_lowercase().contains(what),
        "says {what}: {stderr}"
    );
}

fn tmp(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

#[test]
fn prosody_csv_has_the_documented_header_and_one_row_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    let wav = tmp(&dir, "tone.wav");
    write_wav(&wav, spec(16_000, 16, false), &tone(200.0, 0.5, 1.0, SR));
    let (code, stdout, stderr) = gestus(&["prosody", wav.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    let mut lines = stdout.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,f0_hz,confidence,intensity_db,z_intensity,z_log_f0,z_confidence,\
         d_intensity,d_log_f0,d_confidence"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 40);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 10);
        assert!((r[0] - 0.025 * (k + 1) as f64).abs() < 1e-9);
    }
    assert!((rows[20][1] - 200.0).abs() < 2.0, "f0 {}", rows[20][1]);
}

#[test]
fn a_missing_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "nope.wav");
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "cannot open");
}

#[test]
fn a_file_that_is_not_wav_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "text.wav");
    std::fs::write(&p, "this is not audio at all, just some text\n").unwrap();
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "not a wav file");
}

#[test]
fn a_truncated_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "cut.wav");
    write_wav(&p, spec(16_000, 16, false), &tone(200.0, 0.5, 1.0, SR));
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2 + 1]).unwrap();
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "truncated");
    // Cut inside the header, too.
    std::fs::write(&p, &bytes[..30]).unwrap();
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "not a wav file");
}

#[test]
fn zero_length_audio_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "empty.wav");
    write_wav(&p, spec(16_000, 16, false), &[]);
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "no audio samples");
}

#[test]
fn audio_shorter_than_a_frame_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "blip.wav");
    write_wav(&p, spec(16_000, 16, false), &[0.1; 100]);
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "too short");
}

/// A WAV header by hand, for encodings hound will not write.
fn raw_wav(format_tag: u16, bits: u16, rate: u32, data: &[u8]) -> Vec<u8> {
    let block = bits / 8;
    let mut v = Vec::new();
    v.extend_from_slice(b"RIFF");
    v.extend_from_slice(&(36 + data.len() as u32).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    v.extend_from_slice(&format_tag.to_le_bytes());
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&rate.to_le_bytes());
    v.extend_from_slice(&(rate * block as u32).to_le_bytes());
    v.extend_from_slice(&block.to_le_bytes());
    v.extend_from_slice(&bits.to_le_bytes());
    v.extend_from_slice(b"data");
    v.extend_from_slice(&(data.len() as u32).to_le_bytes());
    v.extend_from_slice(data);
    v
}

#[test]
fn unsupported_encodings_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "alaw.wav");
    std::fs::write(&p, raw_wav(6, 8, 8_000, &[0x55; 8_000])).unwrap();
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "unsupported");
    let p = tmp(&dir, "double.wav");
    std::fs::write(&p, raw_wav(3, 64, 16_000, &[0; 16_000 * 8])).unwrap();
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "unsupported");
}

#[test]
fn an_unsupported_sample_rate_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "4k.wav");
    write_wav(&p, spec(4_000, 16, false), &tone(200.0, 0.5, 1.0, 4_000.0));
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "sample rate");
}

#[test]
fn nan_and_infinite_samples_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bad) in [("nan.wav", f32::NAN), ("inf.wav", f32::INFINITY)] {
        let p = tmp(&dir, name);
        let mut x = tone(200.0, 0.5, 1.0, SR);
        x[9_000] = bad;
        write_wav(&p, spec(16_000, 32, true), &x);
        assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "not a finite number");
    }
}

/// Regression (fuzzing, `fuzz/README.md`): a float sample far beyond full
/// scale overflowed the resampler's FFT, and rubato panicked.
#[test]
fn a_float_sample_far_beyond_full_scale_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "huge.wav");
    let mut x = tone(200.0, 0.5, 1.0, 48_000.0);
    x[9_000] = 2.5e38;
    write_wav(&p, spec(48_000, 32, true), &x);
    assert_clear_error(&["prosody", p.to_str().unwrap()], &p, "beyond ±1000");
}

#[test]
fn bad_settings_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(&dir, "tone.wav");
    write_wav(&p, spec(16_000, 16, false), &tone(200.0, 0.5, 1.0, SR));
    let (code, _, stderr) = gestus(&["prosody", p.to_str().unwrap(), "--f0-min-hz", "5"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("f0_min_hz"), "{stderr}");
    for w in ["0", "1.5", "heavy"] {
        let (code, stdout, stderr) =
            gestus(&["synth", p.to_str().unwrap(), "--emission-weight", w]);
        assert_eq!(code, 2, "{w}: {stderr}");
        assert!(stdout.is_empty());
        assert!(
            stderr.contains("--emission-weight") && stderr.contains("(0, 1]"),
            "{w}: {stderr}"
        );
    }
}

#[test]
fn a_config_file_applies_and_a_bad_one_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let wav = tmp(&dir, "tone.wav");
    // A 100 Hz sine is below a 150–600 Hz search: every frame must read unvoiced.
    write_wav(&wav, spec(16_000, 16, false), &tone(100.0, 0.5, 1.0, SR));
    let cfg = tmp(&dir, "narrow.toml");
    std::fs::write(&cfg, "[prosody]\nf0_min_hz = 150.0\n").unwrap();
    let (code, stdout, stderr) = gestus(&[
        "prosody",
        wav.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout
            .lines()
            .skip(1)
            .all(|l| l.split(',').nth(1) == Some("0.00")),
        "{stdout}"
    );
    let bad = tmp(&dir, "bad.toml");
    std::fs::write(&bad, "[prosody]\nf0_mx_hz = 400.0\n").unwrap();
    assert_clear_error(
        &[
            "prosody",
            wav.to_str().unwrap(),
            "--config",
            bad.to_str().unwrap(),
        ],
        &bad,
        "f0_mx_hz",
    );
}

#[test]
fn the_readme_command_runs_on_the_shipped_sample() {
    let sample = SPEECH_WAV;
    let (code, stdout, stderr) = gestus(&["prosody", sample]);
    assert_eq!(code, 0, "{stderr}");
    let rows: Vec<&str> = stdout.lines().skip(1).collect();
    assert_eq!(rows.len(), 240, "six seconds at 40 fps");
    let voiced = rows
        .iter()
        .filter(|r| r.split(',').nth(1) != Some("0.00"))
        .count();
    assert!(voiced > 60, "only {voiced} voiced frames in the sample");
}

#[cfg(not(feature = "mic"))]
#[test]
fn without_the_mic_feature_mic_says_so() {
    let (code, _, err) = gestus(&["serve", "--mic", "--listen", "127.0.0.1:0"]);
    assert_eq!(code, 1);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("built without the `mic` feature"), "{err}");
}

/// `gestus bench load` runs real sessions against a real `gestus serve`
/// child and accounts for every frame of every run (no timing is
/// asserted: the lateness depends on the machine). Cells are found by
/// their header, so a new column cannot shift what is read.
#[test]
fn the_load_benchmark_delivers_every_frame_of_a_small_step() {
    let (code, stdout, stderr) = gestus(&[
        "bench",
        "load",
        "--sessions",
        "3",
        "--seconds",
        "2",
        "--repeats",
        "2",
    ]);
    assert_eq!(code, 0, "stderr: {stderr}");
    let cells = |l: &str| {
        l.split('|')
            .map(str::trim)
            .map(String::from)
            .collect::<Vec<_>>()
    };
    let header = stdout
        .lines()
        .find(|l| l.starts_with("sessions |"))
        .map(cells)
        .unwrap_or_else(|| panic!("no header: {stdout}"));
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h.starts_with(name))
            .unwrap_or_else(|| panic!("no column {name:?}: {header:?}"))
    };
    let rows: Vec<Vec<String>> = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with("3 |"))
        .map(cells)
        .collect();
    assert_eq!(rows.len(), 2, "one row per run: {stdout}");
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row[column("run")], (i + 1).to_string(), "{row:?}");
        // 3 sessions × 2 s × 40 fps, at the client and at the subscriber.
        assert_eq!(
            row[column("frames received/expected")],
            "480/480",
            "{row:?}"
        );
        let send_late_ms: f64 = row[column("generator send lateness")]
            .parse()
            .unwrap_or_else(|_| panic!("generator send lateness: {row:?}"));
        assert!(send_late_ms >= 0.0, "{row:?}");
        assert_eq!(row[column("errors")], "0", "{row:?}");
    }
    assert!(
        stdout.contains("largest sustained: 3 sessions")
            || stdout.contains("no session count sustained"),
        "{stdout}"
    );
}

/// `gestus bench load --vmc`: the server also sends every session's frames
/// as VMC to the benchmark, which counts one datagram per frame.
#[test]
fn the_load_benchmark_with_vmc_receives_a_bundle_per_frame() {
    let (code, stdout, stderr) = gestus(&[
        "bench",
        "load",
        "--sessions",
        "2",
        "--seconds",
        "2",
        "--repeats",
        "1",
        "--vmc",
    ]);
    assert_eq!(code, 0, "stderr: {stderr}");
    assert!(
        stdout.contains("also sent as VMC to 127.0.0.1:"),
        "{stdout}"
    );
    let header: Vec<&str> = stdout
        .lines()
        .find(|l| l.starts_with("sessions |"))
        .unwrap_or_else(|| panic!("no header: {stdout}"))
        .split('|')
        .map(str::trim)
        .collect();
    let vmc = header
        .iter()
        .position(|h| *h == "VMC datagrams received/frames")
        .unwrap_or_else(|| panic!("no VMC column: {header:?}"));
    let row: Vec<&str> = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("2 |"))
        .unwrap_or_else(|| panic!("no row: {stdout}"))
        .split('|')
        .map(str::trim)
        .collect();
    // 2 sessions × 2 s × 40 fps, over loopback.
    assert_eq!(row[vmc], "160/160", "{row:?}");
}

#[test]
fn the_load_benchmark_refuses_a_zero_session_count() {
    let (code, _, stderr) = gestus(&["bench", "load", "--sessions", "0"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--sessions"), "{stderr}");
    let (code, _, stderr) = gestus(&["bench", "load", "--sessions", "3", "--repeats", "0"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--repeats"), "{stderr}");
}
