//! `gestus serve --mic` through the real capture path (cpal → ALSA) with no
//! sound card: ALSA's `file` plugin reads the "microphone" from a FIFO this
//! test writes to (`HOME` points ALSA at the test's `.asoundrc`). Reads block
//! on the FIFO, so the test paces the device; it writes 20 ms chunks, a whole
//! number of ALSA periods, so every read gets a full period (a short read
//! would be zero-filled by the plugin). The plugin sits directly on the
//! `null` device: ALSA's converting plugins (`plug`, `linear`) drop periods
//! when reading a file plugin, so the PCM's format is whatever gestus asks
//! for — f32 at 16 kHz, mono, by its documented preference — and the test
//! writes `f32le`.
//!
//! The mic session's frames must be exactly `gestus synth`'s on the same
//! audio: proof that the capture delivered the file's samples, none lost,
//! none added.
#![cfg(feature = "mic")]

mod common;
#[path = "common/server.rs"]
mod server_common;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use server_common::{drain, frames_of, next, Seen};

/// How long a started server may take to listen.
const STARTUP: Duration = Duration::from_secs(60);

/// A temporary HOME whose `.asoundrc` makes the default ALSA device (and one
/// named `gestusmic`) read from `HOME/mic.fifo`; and that FIFO.
struct AlsaHome {
    dir: tempfile::TempDir,
}

impl AlsaHome {
    fn new(asoundrc: impl FnOnce(&Path) -> String) -> AlsaHome {
        let dir = tempfile::tempdir().unwrap();
        let rc = asoundrc(&dir.path().join("mic.fifo"));
        std::fs::write(dir.path().join(".asoundrc"), rc).unwrap();
        AlsaHome { dir }
    }

    /// The file-plugin configuration described in the module doc.
    fn capturing() -> AlsaHome {
        let home = AlsaHome::new(|fifo| {
            let device = |name: &str, hint: &str| {
                format!(
                    "pcm.{name} {{\n    type file\n    slave.pcm \"null\"\n    file \"/dev/null\"\n    \
                     infile \"{}\"\n    format \"raw\"\n{hint}}}\n",
                    fifo.display()
                )
            };
            device("!default", "")
                + &device(
                    "gestusmic",
                    "    hint { show on description \"gestus test microphone\" }\n",
                )
        });
        let status = Command::new("mkfifo").arg(home.fifo()).status().unwrap();
        assert!(status.success(), "mkfifo failed");
        home
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn fifo(&self) -> PathBuf {
        self.path().join("mic.fifo")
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
    fn spawn(home: &AlsaHome, args: &[&str]) -> Serve {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gestus"))
            .arg("serve")
            .args(args)
            .args(["--listen", "127.0.0.1:0"])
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
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/speech.wav");
    let mut reader = hound::WavReader::open(path).unwrap();
    assert_eq!(reader.spec().sample_rate, 16_000);
    reader.samples::<i16>().map(Result::unwrap).collect()
}

fn write_wav(path: &Path, samples: &[i16]) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 16_000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        w.write_sample(s).unwrap();
    }
    w.finalize().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mic_session_streams_exactly_what_the_sound_card_captured() {
    use futures_util::StreamExt;

    // 6 s of speech, then silence so that every speech frame is committed
    // (decoder lag 1 s + look-ahead) before the capture stops.
    let mut audio = speech();
    let speech_frames = gestus::clock::frames_in(audio.len() as f64 / 16_000.0) as usize;
    audio.extend(std::iter::repeat_n(0, 16_000 * 5 / 2));
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("captured.wav");
    write_wav(&wav, &audio);
    let lag_ms = gestus::config::ServerParams::default().lag_ms;
    let expected = common::synth_frames(&wav, lag_ms);

    let home = AlsaHome::capturing();
    // Read-write: opening never blocks, and the reader never sees EOF while
    // the test holds it.
    let fifo = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(home.fifo())
        .unwrap();
    let mut serve = Serve::spawn(&home, &["--mic"]);
    let addr = serve.addr();

    let url = format!("ws://{addr}/v1/sessions/mic/frames");
    let (mut sub, _) = tokio_tungstenite::connect_async(&url)
        .await
        .unwrap_or_else(|e| panic!("connect {url}: {e}"));
    let Seen::Json(session) = next(&mut sub).await else {
        panic!("no session message")
    };
    assert_eq!(session["id"], "mic");
    assert_eq!(session["sample_rate"], 16_000, "{session}");
    assert_eq!(session["channels"], 1);

    // The "sound card": 20 ms chunks at twice real time.
    let writer = std::thread::spawn(move || {
        let mut fifo = fifo;
        let chunk_s = 0.02;
        let started = Instant::now();
        for (k, chunk) in audio.chunks(320).enumerate() {
            // What a 16-bit WAV reads as: sample / 32768.
            let bytes: Vec<u8> = chunk
                .iter()
                .flat_map(|&s| (f32::from(s) / 32768.0).to_le_bytes())
                .collect();
            fifo.write_all(&bytes).unwrap();
            let due = started + Duration::from_secs_f64(k as f64 * chunk_s / 2.0);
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
    assert_eq!(close, 1001, "the subscriber: the tail, `end`, going away");
    assert_eq!(
        texts
            .last()
            .map(|t| serde_json::from_str::<serde_json::Value>(t).unwrap()["type"].clone()),
        Some("end".into())
    );
    let (status, stderr) = serve.wait(Duration::from_secs(30));
    assert_eq!(
        status,
        Some(0),
        "gestus serve did not exit cleanly:\n{stderr}"
    );
    assert!(stderr.contains("microphone capturing"), "{stderr}");

    let frames = frames_of(&texts);
    assert_eq!(
        frames[..speech_frames],
        expected[..speech_frames],
        "the mic session's frames are synth's on the same audio"
    );
}

/// Runs `gestus serve ARGS` that must fail: its one-line error.
fn serve_error(home: &AlsaHome, args: &[&str]) -> String {
    let (status, stderr) = Serve::spawn(home, args).wait(Duration::from_secs(60));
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
