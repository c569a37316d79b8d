//! `gestus serve --mic` through the real capture path (cpal → ALSA) with no
//! sound card: ALSA's `file` plugin reads the "microphone" from a FIFO this
//! test writes to (`HOME` points ALSA at the test's `.asoundrc`). The file
//! plugin must be the PCM cpal opens: it injects its input file only into
//! plain reads, and ALSA's converting plugins (`plug`, `linear`, `rate`)
//! read their slave through mmap, so in front of it they capture silence
//! or drop periods. What the device offers is therefore set by the file
//! plugin's slave:
//!
//! - `null`: any format and rate, so gestus takes f32 at 16 kHz mono (its
//!   documented preference); unpaced, so the test paces the device by
//!   writing 20 ms chunks (a whole number of periods) at twice real time.
//! - a JACK client on a `jackd` dummy backend (packages jackd2 and
//!   libasound2-plugins), started by the test at 48 or 44.1 kHz: only that
//!   rate, so gestus resamples; f32 only, or through `lfloat` every integer
//!   format, of which gestus takes i16. JACK paces the reads; the FIFO is
//!   kept ahead of them.
//!
//! A u16 device cannot be made this way: no ALSA plugin but `hw` offers u16
//! without also offering i16 (`linear`, `lfloat`, `route` take any integer
//! format), and gestus prefers i16; u16 is covered by the configuration
//! choice's unit tests (crates/gestus-core/src/audio/mic.rs) and cpal's own conversion.
//!
//! The mic session's frames must be exactly `gestus synth`'s on a WAV of the
//! same samples at the same rate (synth resamples the same way, in chunks
//! of its own, and the resampler's output does not depend on them): proof
//! that the capture delivered the file's samples, none lost, none added,
//! converted as the WAV reader converts them.
#![cfg(feature = "mic")]

mod common;
#[path = "common/server.rs"]
mod server_common;

use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use server_common::{drain, frames_of, next, Seen};

/// How long a started server may take to listen.
const STARTUP: Duration = Duration::from_secs(60);

/// A temporary HOME whose `.asoundrc` makes the default ALSA device (and
/// maybe others) read from `HOME/mic.fifo`; and that FIFO.
struct AlsaHome {
    dir: tempfile::TempDir,
}

/// An ALSA `file` PCM named `name` on `slave`, reading `fifo`.
fn file_device(name: &str, slave: &str, fifo: &Path, hint: &str) -> String {
    format!(
        "pcm.{name} {{\n    type file\n    slave.pcm {slave}\n    file \"/dev/null\"\n    \
         infile \"{}\"\n    format \"raw\"\n{hint}}}\n",
        fifo.display()
    )
}

impl AlsaHome {
    fn new(asoundrc: impl FnOnce(&Path) -> String) -> AlsaHome {
        let dir = tempfile::tempdir().unwrap();
        let rc = asoundrc(&dir.path().join("mic.fifo"));
        std::fs::write(dir.path().join(".asoundrc"), rc).unwrap();
        AlsaHome { dir }
    }

    fn with_fifo(asoundrc: impl FnOnce(&Path) -> String) -> AlsaHome {
        let home = AlsaHome::new(asoundrc);
        let status = Command::new("mkfifo").arg(home.fifo()).status().unwrap();
        assert!(status.success(), "mkfifo failed");
        home
    }

    /// The file plugin on `null` (module doc), as the default device and as
    /// one named `gestusmic`.
    fn capturing() -> AlsaHome {
        AlsaHome::with_fifo(|fifo| {
            file_device("!default", "\"null\"", fifo, "")
                + &file_device(
                    "gestusmic",
                    "\"null\"",
                    fifo,
                    "    hint { show on description \"gestus test microphone\" }\n",
                )
        })
    }

    /// The file plugin on a JACK client (module doc); `integer`: through
    /// `lfloat`, so that the device offers integer formats only.
    fn through_jack(integer: bool) -> AlsaHome {
        let jack = r#"{ type jack capture_ports { 0 "system:capture_1" } }"#;
        let slave = if integer {
            format!("{{ type lfloat slave {{ pcm {jack} format FLOAT_LE }} }}")
        } else {
            jack.to_string()
        };
        AlsaHome::with_fifo(|fifo| file_device("!default", &slave, fifo, ""))
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn fifo(&self) -> PathBuf {
        self.path().join("mic.fifo")
    }
}

/// A `jackd` with the dummy backend (one capture port) at `rate_hz`, under
/// a name of its own; stopped when dropped.
struct Jackd {
    child: Child,
    name: String,
}

impl Jackd {
    fn start(rate_hz: u32) -> Jackd {
        let name = format!("gestus-test-{}-{rate_hz}", std::process::id());
        let child = Command::new("jackd")
            .args(["--no-realtime", "--name", &name, "-d", "dummy"])
            .args(["-r", &rate_hz.to_string(), "-p", "1024", "-C", "1", "-P", "0"])
            .env("JACK_NO_AUDIO_RESERVATION", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot run jackd ({e}): the test needs the apt packages jackd2 and libasound2-plugins")
            });
        let jackd = Jackd { child, name };
        // It serves once its socket is in /dev/shm.
        let socket = format!("jack_{}_", jackd.name);
        let deadline = Instant::now() + STARTUP;
        while !std::fs::read_dir("/dev/shm").unwrap().any(|e| {
            e.unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(&socket)
        }) {
            assert!(
                Instant::now() < deadline,
                "jackd {} did not start",
                jackd.name
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        jackd
    }

    /// What a JACK client needs to find this server (and no other).
    fn env(&self) -> [(&str, &str); 2] {
        [
            ("JACK_DEFAULT_SERVER", self.name.as_str()),
            ("JACK_NO_START_SERVER", "1"),
        ]
    }
}

impl Drop for Jackd {
    fn drop(&mut self) {
        // SIGTERM, so that it removes its files from /dev/shm.
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

/// `gestus serve ARGS --listen 127.0.0.1:0` with `HOME` set; its stderr is
/// collected, the listening address read from it.
struct Serve {
    child: Child,
    lines: mpsc::Receiver<String>,
    stderr: Vec<String>,
}

impl Serve {
    fn spawn(home: &AlsaHome, args: &[&str], env: &[(&str, &str)]) -> Serve {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gestus"))
            .arg("serve")
            .args(args)
            .args(["--listen", "127.0.0.1:0"])
            .envs(env.iter().copied())
            .env("HOME", home.path())
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run gestus serve");
        let stderr = BufReader::new(child.stderr.take().unwrap());
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in stderr.lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        Serve {
            child,
            lines,
            stderr: Vec::new(),
        }
    }

    /// The address the server listens on (panics with its stderr if it
    /// exits or stays silent).
    fn addr(&mut self) -> String {
        let deadline = Instant::now() + STARTUP;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    let addr = line
                        .strip_prefix("gestus: listening on ")
                        .and_then(|rest| rest.split_whitespace().next())
                        .map(String::from);
                    self.stderr.push(line);
                    if let Some(addr) = addr {
                        return addr;
                    }
                }
                Err(_) => break,
            }
        }
        let _ = self.child.kill();
        panic!("gestus serve did not listen:\n{}", self.stderr.join("\n"));
    }

    /// Waits for the exit (killing it after `patience`): (status code, stderr).
    fn wait(mut self, patience: Duration) -> (Option<i32>, String) {
        let deadline = Instant::now() + patience;
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status.code();
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        // The reader thread ends with the process's stderr.
        self.stderr.extend(self.lines.iter());
        (status, self.stderr.join("\n"))
    }

    fn terminate(&self) {
        let status = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }
}

/// examples/speech.wav's samples (16 kHz mono 16-bit).
fn speech() -> Vec<i16> {
    let mut reader = hound::WavReader::open(common::SPEECH_WAV).unwrap();
    assert_eq!(reader.spec().sample_rate, 16_000);
    reader.samples::<i16>().map(Result::unwrap).collect()
}

/// `samples` (16 kHz) at `rate_hz` by linear interpolation: any audio at
/// that rate will do, since the comparison is with synth on the same samples.
fn at_rate(samples: &[i16], rate_hz: u32) -> Vec<i16> {
    let step = 16_000.0 / f64::from(rate_hz);
    let n = (samples.len() as f64 / step) as usize;
    (0..n)
        .map(|i| {
            let x = i as f64 * step;
            let k = x as usize;
            let (a, b) = (samples[k], *samples.get(k + 1).unwrap_or(&samples[k]));
            (f64::from(a) + (x - k as f64) * (f64::from(b) - f64::from(a))).round() as i16
        })
        .collect()
}

fn write_wav(path: &Path, rate_hz: u32, samples: &[i16]) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: rate_hz,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        w.write_sample(s).unwrap();
    }
    w.finalize().unwrap();
}

/// What a 16-bit WAV reads as (sample / 32768), as f32le.
fn f32le(samples: &[i16]) -> Vec<u8> {
    samples
        .iter()
        .flat_map(|&s| (f32::from(s) / 32768.0).to_le_bytes())
        .collect()
}

fn s16le(samples: &[i16]) -> Vec<u8> {
    samples.iter().flat_map(|s| s.to_le_bytes()).collect()
}

/// Runs `gestus serve --mic` (with `env`) on `home`'s default device, which
/// captures at `rate_hz` in the format `encode` writes, and feeds it speech:
/// the mic session's frames must be synth's on a WAV of the same samples.
/// Then SIGTERM: the subscriber gets the tail, `end` and close 1001, and
/// the server exits 0. Returns its stderr.
async fn captured_is_synth(
    home: &AlsaHome,
    env: &[(&str, &str)],
    rate_hz: u32,
    encode: fn(&[i16]) -> Vec<u8>,
) -> String {
    use futures_util::StreamExt;

    // 6 s of speech, then silence so that every speech frame is committed
    // (decoder lag 1 s + look-ahead) before the capture stops.
    let mut audio = at_rate(&speech(), rate_hz);
    let rate = f64::from(rate_hz);
    let speech_frames = gestus_core::clock::frames_in(audio.len() as f64 / rate) as usize;
    audio.extend(std::iter::repeat_n(0, rate_hz as usize * 5 / 2));
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("captured.wav");
    write_wav(&wav, rate_hz, &audio);
    let lag_ms = gestus::server::settings::ServerParams::default().lag_ms;
    let expected = common::synth_frames(&wav, lag_ms);

    // Read-write: opening never blocks, and the reader never sees EOF while
    // the test holds it.
    let fifo = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(home.fifo())
        .unwrap();
    // Room for seconds of audio, so that a reader paced by JACK, which the
    // writer outruns, always finds whole periods.
    // SAFETY: fcntl on an open descriptor.
    let resized = unsafe { libc::fcntl(fifo.as_raw_fd(), libc::F_SETPIPE_SZ, 1 << 20) };
    assert!(
        resized > 0,
        "F_SETPIPE_SZ: {}",
        std::io::Error::last_os_error()
    );
    let mut serve = Serve::spawn(home, &["--mic"], env);
    let addr = serve.addr();

    let url = format!("ws://{addr}/v1/sessions/mic/frames");
    let (mut sub, _) = tokio_tungstenite::connect_async(&url)
        .await
        .unwrap_or_else(|e| panic!("connect {url}: {e}"));
    let Seen::Json(session) = next(&mut sub).await else {
        panic!("no session message")
    };
    assert_eq!(session["id"], "mic");
    assert_eq!(session["sample_rate"], rate_hz, "{session}");
    assert_eq!(session["channels"], 1);

    // The "sound card": half a second at once (so that the first reads find
    // whole periods), then 20 ms chunks at twice real time.
    let writer = std::thread::spawn(move || {
        let mut fifo = fifo;
        let (first, rest) = audio.split_at(rate_hz as usize / 2);
        fifo.write_all(&encode(first)).unwrap();
        let started = Instant::now();
        for (k, chunk) in rest.chunks(rate_hz as usize / 50).enumerate() {
            fifo.write_all(&encode(chunk)).unwrap();
            let due = started + Duration::from_secs_f64(k as f64 * 0.02 / 2.0);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        fifo
    });

    let mut texts = Vec::new();
    while frames_of(&texts).len() < speech_frames {
        match tokio::time::timeout(Duration::from_secs(60), sub.next()).await {
            Ok(Some(Ok(tokio_tungstenite::tungstenite::Message::Text(t)))) => {
                server_common::validated(&t);
                texts.push(t.to_string());
            }
            Ok(Some(Ok(_))) => {}
            other => panic!(
                "the mic session stopped after {} frames: {other:?}",
                frames_of(&texts).len()
            ),
        }
    }
    let fifo = writer.join().unwrap();

    // SIGTERM stops the capture and drains the session; closing the FIFO
    // releases ALSA's blocked read.
    serve.terminate();
    drop(fifo);
    let (rest, close) = drain(&mut sub).await;
    texts.extend(rest);
    let (status, stderr) = serve.wait(Duration::from_secs(30));
    assert_eq!(
        status,
        Some(0),
        "gestus serve did not exit cleanly:\n{stderr}"
    );
    assert_eq!(close, 1001, "the subscriber: the tail, `end`, going away");
    let last: serde_json::Value = serde_json::from_str(texts.last().unwrap()).unwrap();
    assert_eq!(last["type"], "end", "{last}");
    assert!(stderr.contains("microphone capturing"), "{stderr}");

    let frames = frames_of(&texts);
    assert_eq!(
        frames[..speech_frames],
        expected[..speech_frames],
        "the mic session's frames are synth's on the same audio"
    );
    stderr
}

/// Asserts that the capture's log line says the device was opened at
/// `rate_hz` in `format`.
fn assert_opened_with(stderr: &str, rate_hz: u32, format: &str) {
    let line = capturing_line(stderr);
    assert!(
        line.contains(&format!("sample_rate_hz={rate_hz}")),
        "{line}"
    );
    assert!(line.contains(&format!("format={format}")), "{line}");
}

/// The capture's log line, what the device was opened with, without the
/// terminal colours.
fn capturing_line(stderr: &str) -> String {
    let line = stderr
        .lines()
        .find(|l| l.contains("microphone capturing"))
        .unwrap();
    let mut plain = String::new();
    let mut rest = line;
    while let Some((before, after)) = rest.split_once('\x1b') {
        plain.push_str(before);
        rest = after.split_once('m').map_or("", |(_, tail)| tail);
    }
    plain + rest
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mic_session_streams_exactly_what_the_sound_card_captured() {
    let stderr = captured_is_synth(&AlsaHome::capturing(), &[], 16_000, f32le).await;
    assert_opened_with(&stderr, 16_000, "f32");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_48_khz_f32_device_is_resampled_as_synth_resamples() {
    let jackd = Jackd::start(48_000);
    let home = AlsaHome::through_jack(false);
    let stderr = captured_is_synth(&home, &jackd.env(), 48_000, f32le).await;
    assert_opened_with(&stderr, 48_000, "f32");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_44_1_khz_i16_device_is_converted_and_resampled_as_synth_does() {
    let jackd = Jackd::start(44_100);
    let home = AlsaHome::through_jack(true);
    let stderr = captured_is_synth(&home, &jackd.env(), 44_100, s16le).await;
    assert_opened_with(&stderr, 44_100, "i16");
}

/// Runs `gestus serve ARGS` that must fail: its one-line error.
fn serve_error(home: &AlsaHome, args: &[&str]) -> String {
    let (status, stderr) = Serve::spawn(home, args, &[]).wait(Duration::from_secs(60));
    assert_eq!(status, Some(1), "{stderr}");
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("gestus: "))
        .collect();
    assert_eq!(errors.len(), 1, "one error line:\n{stderr}");
    errors[0].to_string()
}

#[test]
fn an_unknown_device_is_one_line_naming_it_and_listing_the_devices() {
    let home = AlsaHome::capturing();
    let line = serve_error(&home, &["--mic", "--device", "nosuch"]);
    assert!(
        line.starts_with(
            "gestus: --mic: no input device named 'nosuch' (available input devices: "
        ),
        "{line}"
    );
    assert!(line.contains("gestusmic"), "{line}");
}

#[test]
fn a_default_device_that_cannot_open_is_one_line() {
    let home = AlsaHome::new(|_| "pcm.!default { type hw card 99 }\n".into());
    let line = serve_error(&home, &["--mic"]);
    assert!(
        line.starts_with("gestus: --mic: input device 'default': "),
        "{line}"
    );
    assert!(line.contains("available input devices: "), "{line}");
}
