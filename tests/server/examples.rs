//! The usage examples run as a user would run them: the WebSocket clients
//! (Rust and Python) and the Rust subscriber against a server, and training
//! on a corpus from the library.

use std::path::PathBuf;
use std::process::Command;

use gestus::server::settings::ServerParams;

use crate::common::{gestus, lines_of, synth_frames, synth_frames_with, SPEECH_WAV};
use crate::server_common::*;
use serde_json::{json, Value};

/// The example binary `name`, built as `cargo test` builds the examples
/// (a no-op after a whole-suite build; needed after `--test server`, which
/// builds none), beside the test binaries in `target/<profile>/examples/`.
fn example(name: &str) -> PathBuf {
    let mut build = Command::new(env!("CARGO"));
    build
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["build", "--locked", "--example", name]);
    build.args(if cfg!(debug_assertions) {
        &["--profile", "test"][..]
    } else {
        &["--release"][..]
    });
    if cfg!(feature = "mic") {
        build.args(["--features", "mic"]);
    }
    let built = build.output().unwrap();
    assert!(
        built.status.success(),
        "building the example {name}: {}",
        String::from_utf8_lossy(&built.stderr)
    );
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).unwrap();
    let path = profile_dir.join("examples").join(name);
    assert!(path.is_file(), "{} was not built", path.display());
    path
}

/// Runs a client to its end off the runtime (the server under test is on
/// it); fails the test with its stderr if it fails.
async fn run_to_success(mut command: Command) {
    let run = tokio::task::spawn_blocking(move || command.output().unwrap())
        .await
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_wav_writes_the_frames_synth_writes() {
    let server = TestServer::start(ServerParams::default()).await;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames.jsonl");
    let url = server.url("/v1/stream");
    let client = example("stream_wav");
    let mut command = Command::new(client);
    command.args([SPEECH_WAV, out.to_str().unwrap(), "--url", &url]);
    run_to_success(command).await;
    let got = lines_of(&out);
    // The server's default lag is synth's default, 1 s.
    let expected = synth_frames(std::path::Path::new(SPEECH_WAV), 1000);
    assert_eq!(got.len(), 240, "one frame per 25 ms of the 6 s sample");
    assert_eq!(got, expected);
    server.shutdown().await;
}

/// `examples/python/stream_wav.py`, with the `websockets` package of its
/// `requirements.txt` (which `tests/run` installs), writes the frames
/// `gestus synth` writes, on the profile it asks for.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_python_client_writes_the_frames_synth_writes() {
    let check = Command::new("python3")
        .args(["-c", "import websockets"])
        .output()
        .expect("python3 must be installed for the Python client's test");
    assert!(
        check.status.success(),
        "the Python client needs its packages: pip install -r examples/python/requirements.txt \
         (tests/run does)\n{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let server = TestServer::start(ServerParams::default()).await;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames.jsonl");
    let url = server.url("/v1/stream");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/python/stream_wav.py");
    let mut command = Command::new("python3");
    command.args([
        script,
        SPEECH_WAV,
        out.to_str().unwrap(),
        "--url",
        &url,
        "--skeleton",
        "vrm",
    ]);
    run_to_success(command).await;
    let got = lines_of(&out);
    let expected = synth_frames_with(std::path::Path::new(SPEECH_WAV), &["--skeleton", "vrm"]);
    assert_eq!(got.len(), 240, "one frame per 25 ms of the 6 s sample");
    assert_eq!(got, expected);
    server.shutdown().await;
}

/// `examples/subscribe.rs` follows a live session on a profile of its own
/// (`--skeleton mixamo`): the profile, then one line per frame with the
/// frame's bones (`gestus synth --skeleton mixamo`'s), to the end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_subscriber_prints_every_frame_of_a_live_session() {
    // Built before the session starts: a build that takes longer than the
    // server's idle timeout (30 s, as when cargo rebuilds dependencies for
    // the example's feature set) would otherwise close the silent session
    // before the subscriber could join.
    let subscriber = example("subscribe");
    let server = TestServer::start(ServerParams::default()).await;
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", 500)).await;
    let id = session["id"].as_str().unwrap().to_string();
    let base = server.url("");
    let sub_id = id.clone();
    let run = tokio::task::spawn_blocking(move || {
        Command::new(subscriber)
            .args([sub_id.as_str(), "--url", base.trim_end_matches('/')])
            .args(["--skeleton", "mixamo"])
            .output()
            .unwrap()
    });
    // The audio goes in once the subscriber is listening.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        let (_, body) = server.get("/v1/sessions", "").await;
        let list: Value = serde_json::from_str(&body).unwrap();
        if list["sessions"][0]["subscribers"] == json!(1) {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the subscriber never joined"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    let samples = speech(3.0, 2);
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("in.wav");
    gestus_core::audio::wav::write_mono_i16(&wav, 16_000, &samples).unwrap();
    let mixamo = synth_frames_with(&wav, &["--lag-ms", "500", "--skeleton", "mixamo"]);
    send_pcm(&mut ws, s16le(&samples)).await;
    send_json(&mut ws, json!({"type":"stop"})).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    let frames = frames_of(&texts);
    let run = run.await.unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8(run.stdout).unwrap();
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(
        lines[0].starts_with(&format!("session {id} profile mixamo bones ")),
        "{}",
        lines[0]
    );
    assert!(
        lines[0].contains("leftUpperArm=mixamorig:LeftArm"),
        "{}",
        lines[0]
    );
    assert_eq!(frames.len(), mixamo.len());
    assert_eq!(lines.len(), 1 + mixamo.len(), "a line per frame");
    for (line, frame) in lines[1..].iter().zip(&mixamo) {
        let f: Value = serde_json::from_str(frame).unwrap();
        let q = &f["bones"]["leftUpperArm"];
        let want = format!(
            "leftUpperArm=[{}]",
            (0..4)
                .map(|i| format!("{:.4}", q[i].as_f64().unwrap()))
                .collect::<Vec<_>>()
                .join(",")
        );
        assert!(
            line.starts_with(&format!("frame {} ", f["seq"])) && line.contains(&want),
            "{line} against {frame}"
        );
    }
    server.shutdown().await;
}

#[test]
fn train_corpus_trains_saves_and_runs_a_model() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = dir.path().join("corpus");
    let (code, _, err) = gestus(&[
        "corpus",
        "synth",
        "--out",
        corpus.to_str().unwrap(),
        "--sessions",
        "2",
        "--minutes",
        "1",
        "--groups",
        "2",
        "--classes",
        "3",
    ]);
    assert_eq!(code, 0, "{err}");
    let model = dir.path().join("my.gestus");
    let run = Command::new(example("train_corpus"))
        .args([corpus.to_str().unwrap(), model.to_str().unwrap(), "3"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("2 sessions in 2 groups"), "{stdout}");
    let loaded = gestus_core::model::Model::load(&model).unwrap();
    assert_eq!(loaded.classes(), 3);
    // The trained model drove the streaming pipeline over a recording.
    assert!(
        stdout.contains(" frames; frames per gesture class"),
        "{stdout}"
    );
}
