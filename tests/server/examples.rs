//! The usage examples run as a user would run them: the WebSocket client
//! against a server, and training on a corpus from the library.

use std::path::PathBuf;
use std::process::Command;

use gestus::config::ServerParams;

use crate::common::{gestus, synth_frames, SPEECH_WAV};
use crate::server_common::TestServer;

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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_wav_writes_the_frames_synth_writes() {
    let server = TestServer::start(ServerParams::default()).await;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames.jsonl");
    let url = server.url("/v1/stream");
    let client = example("stream_wav");
    let out_arg = out.clone();
    let run = tokio::task::spawn_blocking(move || {
        Command::new(client)
            .args([SPEECH_WAV, out_arg.to_str().unwrap(), "--url", &url])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let got: Vec<String> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    // The server's default lag is synth's default, 1 s.
    let expected = synth_frames(std::path::Path::new(SPEECH_WAV), 1000);
    assert_eq!(got.len(), 240, "one frame per 25 ms of the 6 s sample");
    assert_eq!(got, expected);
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
    let loaded = gestus::model::Model::load(&model).unwrap();
    assert_eq!(loaded.classes(), 3);
    // The trained model drove the streaming pipeline over a recording.
    assert!(
        stdout.contains(" frames; frames per gesture class"),
        "{stdout}"
    );
}
