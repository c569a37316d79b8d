//! Recording live sessions (`docs/recording.md`): a recording made over
//! WebSocket and finished by SIGTERM's drain reads back through the BVH
//! reader with every frame and equals `gestus synth` on its own WAV; record
//! a server killed outright leaves valid files missing at most the last
//! second; a write error stops the recording, not the session; record
//! requests without the token, past `max_recordings` or
//! twice are refused
//! with their `error` while the session streams on; `max_bytes` stops a
//! recording with valid files; a mid-session recording is aligned with its
//! audio; `GET /v1/recordings` lists them; a `mixamo` session records
//! Mixamo joints.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::common;
use crate::server_common::*;
use futures_util::{SinkExt, StreamExt};
use gestus::server::record::RecordParams;
use gestus::server::settings::ServerParams;
use gestus_core::clock::frames_in;
use gestus_core::mocap::Bvh;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::Message;

const TOKEN: &str = "rec-t0ken";

fn params(dir: &Path, max_bytes: u64, max_recordings: usize) -> ServerParams {
    ServerParams {
        token: Some(TOKEN.into()),
        subscriber_queue: 8192,
        record: RecordParams {
            dir: Some(dir.to_path_buf()),
            max_bytes,
            max_recordings,
        },
        ..ServerParams::default()
    }
}

fn stream_path() -> String {
    format!("/v1/stream?token={TOKEN}")
}

fn bearer() -> String {
    format!("Authorization: Bearer {TOKEN}\r\n")
}

/// `POST /v1/sessions/{id}/record` with the token: (status, body, validated).
async fn record(server: &TestServer, id: &str) -> (u16, Value) {
    let (status, body) = server
        .request("POST", &format!("/v1/sessions/{id}/record"), &bearer())
        .await;
    (status, validated(&body))
}

async fn recordings(server: &TestServer) -> Vec<Value> {
    let (status, body) = server.get("/v1/recordings", &bearer()).await;
    assert_eq!(status, 200, "{body}");
    validated(&body)["recordings"].as_array().unwrap().clone()
}

/// The files of every recording in `dir`, by extension.
fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    v.sort();
    v
}

/// A WAV's 16-bit samples.
fn wav_i16(path: &Path) -> (hound::WavSpec, Vec<i16>) {
    let mut r = hound::WavReader::open(path).unwrap();
    let spec = r.spec();
    (spec, r.samples::<i16>().map(Result::unwrap).collect())
}

fn i16_of(bytes: &[u8]) -> Vec<i16> {
    bytes
        .chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect()
}

/// The number of motion lines after `Frame Time:` and the `Frames:` count.
fn bvh_counts(path: &Path) -> (usize, usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let declared = text
        .lines()
        .find_map(|l| l.strip_prefix("Frames:"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let motion = text
        .lines()
        .skip_while(|l| !l.starts_with("Frame Time:"))
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .count();
    (declared, motion)
}

/// Runs `gestus synth` on `wav` with `args`: its BVH and frame lines.
fn synth(wav: &Path, args: &[&str]) -> (Bvh, Vec<String>) {
    let out = common::synth_files(wav, args);
    (
        Bvh::from_file(&out.bvh).unwrap(),
        common::lines_of(&out.frames),
    )
}

/// Every rotation of `a` equals `b`'s to well within the BVH's printed
/// precision (1e-6°, about 2e-8 rad).
fn assert_same_motion(a: &Bvh, b: &Bvh) {
    assert_eq!(a.frames(), b.frames());
    assert_eq!(a.skeleton().joints(), b.skeleton().joints());
    for f in 0..a.frames() {
        for (j, (qa, qb)) in a.rotations(f).iter().zip(b.rotations(f)).enumerate() {
            let angle = qa.angle_to(qb);
            assert!(angle < 1e-7, "frame {f} joint {j}: {angle} rad apart");
        }
    }
}

/// Sends `bytes` in 8000-byte messages.
async fn send_all(ws: &mut Ws, bytes: &[u8]) {
    for chunk in bytes.chunks(8000) {
        send_pcm(ws, chunk.to_vec()).await;
    }
}

fn record_messages(texts: &[String]) -> Vec<Value> {
    texts
        .iter()
        .filter(|t| t.starts_with(r#"{"type":"record""#))
        .map(|t| serde_json::from_str(t).unwrap())
        .collect()
}

/// What a realtime stream to `gestus serve` saw when the server got a
/// signal mid-stream.
struct Signalled {
    /// The server's recording directory.
    rec: PathBuf,
    _tmp: tempfile::TempDir,
    /// The samples of `examples/speech.wav`, as sent.
    speech: Vec<i16>,
    texts: Vec<String>,
    close: u16,
    status: std::process::ExitStatus,
    log: String,
}

/// `gestus serve` on a free port with the configuration file `config`
/// (and, with `file_size_limit`, RLIMIT_FSIZE at that many bytes and
/// SIGXFSZ ignored, so that a write past it fails with EFBIG as on a full
/// disk): the child, its address, and a thread collecting its log.
fn serve(
    config: &Path,
    file_size_limit: Option<u64>,
) -> (
    std::process::Child,
    String,
    std::thread::JoinHandle<Vec<String>>,
) {
    use std::os::unix::process::CommandExt;
    let mut command = Command::new(env!("CARGO_BIN_EXE_gestus"));
    command
        .args(["serve", "--listen", "127.0.0.1:0", "--config"])
        .arg(config)
        .env_remove("GESTUS_TOKEN")
        .env_remove("RUST_LOG")
        .stderr(Stdio::piped());
    if let Some(limit) = file_size_limit {
        let rlimit = libc::rlimit {
            rlim_cur: limit as libc::rlim_t,
            rlim_max: limit as libc::rlim_t,
        };
        // SAFETY: setrlimit and signal are async-signal-safe, and the
        // closure touches nothing else.
        unsafe {
            command.pre_exec(move || {
                if libc::setrlimit(libc::RLIMIT_FSIZE, &rlimit) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                Ok(())
            });
        }
    }
    let mut child = command.spawn().unwrap();
    let (addr, stderr) = listening(&mut child);
    let log = std::thread::spawn(move || stderr.map_while(Result::ok).collect::<Vec<_>>());
    (child, addr, log)
}

/// Runs `gestus serve` with a `[record] dir`, streams `examples/speech.wav`
/// with `"record": true` in `realtime` (100 ms messages), and sends
/// `signal` to the server after 3 of its 6 seconds.
async fn record_until_signal(signal: &str) -> Signalled {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    let config = tmp.path().join("gestus.toml");
    std::fs::write(&config, format!("[record]\ndir = {:?}\n", rec.display())).unwrap();
    let (mut child, addr, log) = serve(&config, None);

    let (spec, speech) = wav_i16(Path::new(common::SPEECH_WAV));
    assert_eq!((spec.sample_rate, spec.channels), (16_000, 1));
    let bytes: Vec<u8> = speech.iter().flat_map(|s| s.to_le_bytes()).collect();
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/stream"))
        .await
        .unwrap();
    let (mut tx, mut rx) = ws.split();
    let mut start = start_s16(16_000, "realtime", 500);
    start["record"] = json!(true);
    tx.send(Message::Text(start.to_string().into()))
        .await
        .unwrap();
    assert_eq!(
        validated(&next_text(&mut rx).await.unwrap())["type"],
        "session"
    );
    let reader = tokio::spawn(async move { drain(&mut rx).await });
    for (k, c) in bytes.chunks(3200).enumerate() {
        if k == 30 {
            let kill = Command::new("kill")
                .args([signal, &child.id().to_string()])
                .status()
                .unwrap();
            assert!(kill.success());
            break;
        }
        tx.send(Message::Binary(c.to_vec().into())).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (texts, close) = tokio::time::timeout(PATIENCE, reader)
        .await
        .unwrap()
        .unwrap();
    let status = child.wait().unwrap();
    let log = log.join().unwrap().join("\n");
    Signalled {
        rec,
        _tmp: tmp,
        speech,
        texts,
        close,
        status,
        log,
    }
}

/// The must-show: `gestus serve` records a `realtime` stream started with
/// `"record": true`; SIGTERM comes while the client is still streaming, and
/// the drain finishes the files: the BVH reads back with every frame the
/// client got (its `Frames:` equal to its motion lines), the JSON lines are
/// the frames as received, the WAV is the audio as sent, and `gestus synth`
/// on that WAV gives the same BVH rotations and the same frame lines.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_finished_by_sigterm_equals_synth_on_its_wav() {
    let Signalled {
        rec,
        _tmp,
        speech,
        texts,
        close,
        status,
        log,
    } = record_until_signal("-TERM").await;
    assert!(status.success(), "{status:?}: {log}");
    assert_eq!(close, 1001, "the drain ended the session");
    let frames = frames_of(&texts);
    assert!(
        frames.len() > 40 && (frames.len() as u64) < frames_in(6.0),
        "SIGTERM came mid-stream: {} frames",
        frames.len()
    );
    let notices = record_messages(&texts);
    assert_eq!(notices.len(), 2, "{notices:?}");
    assert_eq!(notices[0]["state"], "started");
    assert_eq!(
        (&notices[1]["state"], &notices[1]["reason"]),
        (&json!("stopped"), &json!("end"))
    );
    assert_eq!(notices[1]["frames"], frames.len());
    assert!(log.contains("recording finished"), "{log}");

    let [bvh] = files(&rec, "bvh").try_into().unwrap();
    let [jsonl] = files(&rec, "jsonl").try_into().unwrap();
    let [wav] = files(&rec, "wav").try_into().unwrap();
    let recorded = Bvh::from_file(&bvh).unwrap();
    assert_eq!(recorded.frames(), frames.len(), "every frame is in the BVH");
    assert_eq!(bvh_counts(&bvh), (frames.len(), frames.len()));
    assert_eq!(common::lines_of(&jsonl), frames, "the frames as received");
    let (wav_spec, audio) = wav_i16(&wav);
    assert_eq!(
        (
            wav_spec.sample_rate,
            wav_spec.channels,
            wav_spec.bits_per_sample
        ),
        (16_000, 1, 16)
    );
    assert!(audio.len() >= 2 * 16_000, "{} samples", audio.len());
    assert_eq!(audio[..], speech[..audio.len()], "the audio as sent");

    let (synth_bvh, synth_frames) = synth(&wav, &["--lag-ms", "500"]);
    assert_eq!(synth_frames, frames, "synth on the WAV: the same frames");
    assert_same_motion(&recorded, &synth_bvh);
}

/// A server killed outright (SIGKILL) mid-recording leaves files that read
/// back: the BVH's `Frames:` equals its motion lines, a whole number of
/// one-second writes, missing at most the last second of the frames made
/// (more than the client got, which waits for their time); the JSON lines
/// are the same frames; the WAV is valid and a prefix of the audio sent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crash_leaves_every_file_valid_but_for_the_last_second() {
    let killed = record_until_signal("-KILL").await;
    assert!(!killed.status.success());
    let received = frames_of(&killed.texts);
    assert!(received.len() > 40, "{} frames", received.len());
    let [bvh] = files(&killed.rec, "bvh").try_into().unwrap();
    let [jsonl] = files(&killed.rec, "jsonl").try_into().unwrap();
    let [wav] = files(&killed.rec, "wav").try_into().unwrap();
    let recorded = Bvh::from_file(&bvh).unwrap();
    let n = recorded.frames();
    assert_eq!(bvh_counts(&bvh), (n, n));
    assert!(n > 0 && n.is_multiple_of(40), "{n} frames");
    assert!(n + 40 > received.len(), "{n} of {} frames", received.len());
    let lines = common::lines_of(&jsonl);
    assert_eq!(lines.len(), n);
    let common_len = n.min(received.len());
    assert_eq!(lines[..common_len], received[..common_len]);
    let (_, audio) = wav_i16(&wav);
    assert!(audio.len() >= 16_000, "{} samples", audio.len());
    assert_eq!(audio[..], killed.speech[..audio.len()]);
}

/// A write that fails (here EFBIG past the server's file size limit, as on
/// a full disk) stops the recording, not the session: the client gets every
/// frame and `end`, and a `record` message says `write_error`; the server
/// logs one line; the files written so far read back; a realtime session
/// beside it notices nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_write_error_stops_the_recording_not_the_session() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    let config = tmp.path().join("gestus.toml");
    std::fs::write(&config, format!("[record]\ndir = {:?}\n", rec.display())).unwrap();
    let (mut child, addr, log) = serve(&config, Some(60_000));
    let neighbour = Neighbour::start(addr.parse().unwrap(), speech(3.0, 52)).await;
    let samples = speech(4.0, 51);
    let wav = tmp.path().join("in.wav");
    gestus_core::audio::wav::write_mono_i16(&wav, 16_000, &samples).unwrap();
    let expected = common::synth_frames(&wav, 250);
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/stream"))
        .await
        .unwrap();
    let mut s = start_s16(16_000, "asap", 250);
    s["record"] = json!(true);
    start(&mut ws, s).await;
    send_all(&mut ws, &s16le(&samples)).await;
    send_json(&mut ws, json!({"type":"stop"})).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    assert_eq!(frames_of(&texts), expected, "the session lost nothing");
    let notices = record_messages(&texts);
    assert_eq!(notices.len(), 2, "{notices:?}");
    assert_eq!(
        (&notices[1]["state"], &notices[1]["reason"]),
        (&json!("stopped"), &json!("write_error"))
    );
    neighbour.finish().await;
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    assert!(child.wait().unwrap().success());
    let log = log.join().unwrap().join("\n");
    assert_eq!(
        log.matches("cannot write").count(),
        1,
        "one line for the failure: {log}"
    );
    assert!(log.contains("File too large"), "{log}");
    let [bvh] = files(&rec, "bvh").try_into().unwrap();
    let recorded = Bvh::from_file(&bvh).unwrap();
    assert!(recorded.frames() < expected.len());
    let [wav] = files(&rec, "wav").try_into().unwrap();
    let (_, audio) = wav_i16(&wav);
    assert_eq!(audio[..], i16_of(&s16le(&samples))[..audio.len()]);
}

/// A session that streams, and must get every frame `gestus synth` makes
/// of its audio, whatever is refused meanwhile.
struct Witness {
    ws: Ws,
    id: String,
    bytes: Vec<u8>,
    sent: usize,
    expected: Vec<String>,
    /// Messages read before `complete`.
    seen: Vec<String>,
}

impl Witness {
    async fn begin(server: &TestServer, seconds: f64, start_extra: Value) -> Witness {
        let samples = speech(seconds, 31);
        let wav = tempfile::NamedTempFile::with_suffix(".wav").unwrap();
        gestus_core::audio::wav::write_mono_i16(wav.path(), 16_000, &samples).unwrap();
        let expected = common::synth_frames(wav.path(), 250);
        let mut ws = server.connect(&stream_path()).await;
        let mut s = start_s16(16_000, "asap", 250);
        for (k, v) in start_extra.as_object().unwrap() {
            s[k] = v.clone();
        }
        let session = start(&mut ws, s).await;
        let mut w = Witness {
            ws,
            id: session["id"].as_str().unwrap().to_string(),
            bytes: s16le(&samples),
            sent: 0,
            expected,
            seen: Vec::new(),
        };
        w.send_to(w.bytes.len() / 2).await;
        w
    }

    async fn send_to(&mut self, end: usize) {
        let bytes = self.bytes[self.sent..end].to_vec();
        send_all(&mut self.ws, &bytes).await;
        self.sent = end;
    }

    /// Reads until frame `seq` has come (the engine has run its audio).
    async fn wait_for_frame(&mut self, seq: u64) {
        loop {
            let t = next_text(&mut self.ws).await.expect("the session ended");
            let done = t.starts_with(r#"{"type":"frame""#)
                && serde_json::from_str::<Value>(&t).unwrap()["seq"] == seq;
            self.seen.push(t);
            if done {
                return;
            }
        }
    }

    /// The rest, `stop`, and every message; asserts every frame came.
    async fn complete(mut self) -> Vec<String> {
        self.send_to(self.bytes.len()).await;
        send_json(&mut self.ws, json!({"type":"stop"})).await;
        let (rest, close) = drain(&mut self.ws).await;
        assert_eq!(close, 1000);
        let mut texts = self.seen;
        texts.extend(rest);
        assert_eq!(frames_of(&texts), self.expected, "the session lost nothing");
        texts
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_record_request_without_the_token_is_refused_and_the_session_streams_on() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(params(dir.path(), 1 << 30, 10)).await;
    let witness = Witness::begin(&server, 3.0, json!({})).await;
    let path = format!("/v1/sessions/{}/record", witness.id);
    for (headers, problem) in [
        (String::new(), "missing"),
        ("Authorization: Bearer rec-t0keN\r\n".to_string(), "wrong"),
    ] {
        let (status, body) = server.request("POST", &path, &headers).await;
        assert_eq!(status, 401, "{body}");
        let e = validated(&body);
        assert_eq!(e["code"], "unauthorized");
        assert!(e["message"].as_str().unwrap().contains(problem), "{e}");
    }
    let (status, e) = record(&server, "s999-nothing").await;
    assert_eq!((status, &e["code"]), (404, &json!("unknown_session")));
    let texts = witness.complete().await;
    assert!(record_messages(&texts).is_empty());
    assert!(files(dir.path(), "json").is_empty(), "nothing was recorded");
    assert!(recordings(&server).await.is_empty());
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_max_recordings_a_record_request_is_refused_and_the_session_streams_on() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(params(dir.path(), 1 << 30, 1)).await;
    let recorded = Witness::begin(&server, 2.0, json!({"record": true})).await;
    let witness = Witness::begin(&server, 3.0, json!({})).await;
    let (status, e) = record(&server, &witness.id).await;
    assert_eq!((status, &e["code"]), (507, &json!("record_limit")), "{e}");
    assert!(
        e["message"].as_str().unwrap().contains("maximum of 1"),
        "{e}"
    );
    // `start` asking to be recorded is refused before any audio.
    let mut refused = server.connect(&stream_path()).await;
    let mut s = start_s16(16_000, "asap", 250);
    s["record"] = json!(true);
    send_json(&mut refused, s).await;
    assert_eq!(
        error_and_close(&mut refused).await,
        ("record_limit".to_string(), 1013)
    );
    let texts = witness.complete().await;
    assert!(record_messages(&texts).is_empty());
    recorded.complete().await;
    assert_eq!(files(dir.path(), "json").len(), 1);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recording_without_a_dir_is_refused_with_recording_off() {
    let server = TestServer::start(ServerParams {
        token: Some(TOKEN.into()),
        ..ServerParams::default()
    })
    .await;
    let witness = Witness::begin(&server, 2.0, json!({})).await;
    let (status, e) = record(&server, &witness.id).await;
    assert_eq!((status, &e["code"]), (501, &json!("recording_off")), "{e}");
    let mut refused = server.connect(&stream_path()).await;
    let mut s = start_s16(16_000, "asap", 250);
    s["record"] = json!(true);
    send_json(&mut refused, s).await;
    assert_eq!(
        error_and_close(&mut refused).await,
        ("recording_off".to_string(), 1003)
    );
    witness.complete().await;
    assert!(recordings(&server).await.is_empty());
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_reaching_max_bytes_stops_with_valid_files_and_the_session_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let max_bytes = 100_000;
    let server = TestServer::start(params(dir.path(), max_bytes, 10)).await;
    // 6 s of 16-bit audio alone is 192 kB.
    let witness = Witness::begin(&server, 6.0, json!({"record": true})).await;
    let texts = witness.complete().await;
    let frames = frames_of(&texts);
    let notices = record_messages(&texts);
    assert_eq!(notices.len(), 2, "{notices:?}");
    assert_eq!(
        (&notices[1]["state"], &notices[1]["reason"]),
        (&json!("stopped"), &json!("max_bytes"))
    );
    let [bvh] = files(dir.path(), "bvh").try_into().unwrap();
    let [jsonl] = files(dir.path(), "jsonl").try_into().unwrap();
    let [wav] = files(dir.path(), "wav").try_into().unwrap();
    let recorded = Bvh::from_file(&bvh).unwrap();
    let n = recorded.frames();
    assert!(n > 0 && n < frames.len(), "{n} of {} frames", frames.len());
    assert_eq!(bvh_counts(&bvh), (n, n));
    assert_eq!(common::lines_of(&jsonl), frames[..n], "the first frames");
    assert_eq!(notices[1]["frames"], n);
    let (_, audio) = wav_i16(&wav);
    assert!(!audio.is_empty());
    let total: u64 = [&bvh, &jsonl, &wav]
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    assert!(total <= max_bytes, "{total} bytes");
    assert!(
        total > max_bytes - 20_000,
        "stopped near the limit: {total}"
    );
    let [info] = recordings(&server).await.try_into().unwrap();
    assert_eq!(
        (&info["stopped"], &info["live"], &info["frames"]),
        (&json!("max_bytes"), &json!(false), &json!(n))
    );
    assert_eq!(info["bytes"], total);
    server.shutdown().await;
}

/// A recording started mid-session by POST begins at a frame boundary of
/// the audio: its WAV is the session's audio from `audio_start_s`, its
/// frames the session's from `first_seq`, the one whose window starts
/// there. A second request is 409. The listing shows it live, then done.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mid_session_recording_is_aligned_and_listed() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(params(dir.path(), 1 << 30, 10)).await;
    let earlier = Witness::begin(&server, 2.0, json!({"record": true})).await;
    earlier.complete().await;
    let mut witness = Witness::begin(&server, 4.0, json!({})).await;
    // Half the audio (2 s) is in, and run up to frame 20 at least.
    witness.wait_for_frame(20).await;
    let (status, started) = record(&server, &witness.id).await;
    assert_eq!(status, 201, "{started}");
    let name = started["recording"]["name"].as_str().unwrap().to_string();
    assert_eq!(started["recording"]["session"], witness.id.as_str());
    assert_eq!(started["recording"]["live"], true);
    let (status, e) = record(&server, &witness.id).await;
    assert_eq!((status, &e["code"]), (409, &json!("already_recording")));
    witness.send_to(witness.bytes.len() * 3 / 4).await;
    let listed = recordings(&server).await;
    assert_eq!(listed.len(), 2);
    assert_eq!(
        (&listed[0]["stopped"], &listed[0]["live"]),
        (&json!("end"), &json!(false))
    );
    assert_eq!(
        (&listed[1]["name"], &listed[1]["live"]),
        (&json!(name), &json!(true))
    );
    let bytes = witness.bytes.clone();
    let texts = witness.complete().await;
    let frames = frames_of(&texts);

    let [info] = recordings(&server)
        .await
        .into_iter()
        .filter(|r| r["name"] == name.as_str())
        .collect::<Vec<_>>()
        .try_into()
        .unwrap();
    assert_eq!(info["stopped"], "end");
    let first = info["first_seq"].as_u64().unwrap() as usize;
    let start_s = info["audio_start_s"].as_f64().unwrap();
    // Past the frames already made; at most the 2 s of audio sent.
    assert!((21..=80).contains(&first), "first_seq {first}");
    assert!((start_s - first as f64 * 0.025).abs() < 1e-9, "{start_s}");
    let dir_of = |key: &str| PathBuf::from(info["files"][key].as_str().unwrap());
    assert_eq!(common::lines_of(&dir_of("jsonl")), frames[first..]);
    assert_eq!(info["frames"], frames.len() - first);
    let (_, audio) = wav_i16(&dir_of("wav"));
    let from = (start_s * 16_000.0).round() as usize;
    assert_eq!(
        audio,
        i16_of(&bytes[2 * from..]),
        "the audio from its start"
    );
    let recorded = Bvh::from_file(dir_of("bvh")).unwrap();
    assert_eq!(recorded.frames(), frames.len() - first);
    server.shutdown().await;
}

/// A `mixamo` session's recording: Mixamo joints in the BVH, and synth
/// `--skeleton mixamo` on its WAV gives the same motion and frames.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mixamo_session_records_mixamo_joints() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(params(dir.path(), 1 << 30, 10)).await;
    let samples = speech(3.0, 41);
    let mut ws = server.connect(&stream_path()).await;
    let mut s = start_s16(16_000, "asap", 250);
    s["record"] = json!(true);
    s["skeleton"] = json!("mixamo");
    start(&mut ws, s).await;
    send_all(&mut ws, &s16le(&samples)).await;
    send_json(&mut ws, json!({"type":"stop"})).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    let frames = frames_of(&texts);
    assert_eq!(frames.len() as u64, frames_in(3.0));
    let [bvh] = files(dir.path(), "bvh").try_into().unwrap();
    let [wav] = files(dir.path(), "wav").try_into().unwrap();
    let recorded = Bvh::from_file(&bvh).unwrap();
    let names: Vec<&str> = recorded
        .skeleton()
        .joints()
        .iter()
        .map(|j| j.name.as_str())
        .collect();
    for joint in [
        "mixamorig:Hips",
        "mixamorig:LeftArm",
        "mixamorig:RightForeArm",
    ] {
        assert!(names.contains(&joint), "{joint} in {names:?}");
    }
    let [info] = recordings(&server).await.try_into().unwrap();
    assert_eq!(info["profile"], "mixamo");
    let (synth_bvh, synth_frames) = synth(&wav, &["--lag-ms", "250", "--skeleton", "mixamo"]);
    assert_eq!(synth_frames, frames);
    assert_same_motion(&recorded, &synth_bvh);
    server.shutdown().await;
}

/// The in-process (microphone) session records too: a record request
/// mid-session, `f32` audio kept as 32-bit float from the next frame
/// boundary, the session's frames from `first_seq` to its end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_local_session_is_recorded_as_float_from_a_record_request() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(params(dir.path(), 1 << 30, 10)).await;
    let samples = speech(3.0, 61);
    let mut local = server.sessions.open_local("mic", 16_000, 1).unwrap();
    let (first, rest) = samples.split_at(16_000);
    for block in first.chunks(160) {
        local.push_f32(block).unwrap();
    }
    let (status, started) = record(&server, "mic").await;
    assert_eq!(status, 201, "{started}");
    for block in rest.chunks(160) {
        local.push_f32(block).unwrap();
    }
    local.finish().unwrap();
    let [info] = recordings(&server).await.try_into().unwrap();
    assert_eq!(
        (&info["session"], &info["format"], &info["stopped"]),
        (&json!("mic"), &json!("f32le"), &json!("end"))
    );
    let first_seq = info["first_seq"].as_u64().unwrap();
    assert!(first_seq > 0);
    assert_eq!(info["frames"], frames_in(3.0) - first_seq);
    let mut wav = hound::WavReader::open(info["files"]["wav"].as_str().unwrap()).unwrap();
    let spec = wav.spec();
    assert_eq!(
        (spec.sample_format, spec.bits_per_sample),
        (hound::SampleFormat::Float, 32)
    );
    let audio: Vec<f32> = wav.samples::<f32>().map(Result::unwrap).collect();
    let from = (first_seq * 400) as usize;
    assert_eq!(
        audio,
        samples[from..],
        "the audio from frame first_seq's window"
    );
    let bvh = Bvh::from_file(info["files"]["bvh"].as_str().unwrap()).unwrap();
    assert_eq!(bvh.frames() as u64, frames_in(3.0) - first_seq);
    server.shutdown().await;
}
