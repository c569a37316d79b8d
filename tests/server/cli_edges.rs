//! The rough edges a newcomer met, each held to its fix:
//! errors name the file and the cause once; `--lag-ms` states its range;
//! `serve --help` shows the defaults; the server logs sessions and its
//! shutdown, and exits 0 on SIGTERM; the README's outputs are ignored.

use std::process::{Child, Command, Stdio};

use crate::common::gestus;
use crate::server_common::listening;

#[test]
fn a_missing_input_names_the_file_and_the_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.wav");
    let missing = missing.to_str().unwrap();
    let out = dir.path().join("out.bvh");
    for args in [
        vec!["prosody", missing],
        vec!["affect", missing],
        vec!["synth", missing, "--out", out.to_str().unwrap()],
        vec!["motion-stats", missing],
    ] {
        let (code, _, stderr) = gestus(&args);
        assert_eq!(code, 1, "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(missing), "names the file: {stderr}");
        assert_eq!(
            stderr.matches("No such file or directory").count(),
            1,
            "the cause once: {stderr}"
        );
    }
}

#[test]
fn a_lag_out_of_range_is_refused_with_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.bvh");
    for lag in ["-5", "10001", "half"] {
        let (code, _, stderr) = gestus(&[
            "synth",
            "examples/speech.wav",
            "--out",
            out.to_str().unwrap(),
            "--lag-ms",
            lag,
        ]);
        assert_eq!(code, 2, "a usage error: {stderr}");
        assert!(!stderr.contains("unexpected argument"), "{stderr}");
        assert!(
            stderr.contains("from 0 to 10000"),
            "states the range: {stderr}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn serve_help_shows_the_defaults() {
    let (code, stdout, stderr) = gestus(&["serve", "--help"]);
    assert_eq!(code, 0, "{stderr}");
    let defaults = gestus::server::settings::ServerConfig::default();
    for shown in [
        defaults.listen,
        format!("lag_ms {}", defaults.lag_ms),
        format!("structure {}", defaults.structure),
        "built-in model".to_string(),
    ] {
        assert!(stdout.contains(&shown), "shows {shown:?}:\n{stdout}");
    }
}

#[test]
fn the_readme_outputs_at_the_root_are_ignored() {
    let ignore =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/.gitignore")).unwrap();
    for output in ["/arms.bvh", "/frames.jsonl", "/labels.csv"] {
        assert!(ignore.lines().any(|l| l == output), "{output}");
    }
}

/// `gestus serve` on a free port; its stderr lines come through a channel
/// (read on a thread, so that the server never blocks on a full pipe).
struct Served {
    child: Child,
    addr: String,
    lines: std::sync::mpsc::Receiver<String>,
}

impl Served {
    fn start() -> Served {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gestus"))
            .args(["serve", "--listen", "127.0.0.1:0"])
            .env_remove("RUST_LOG")
            .env_remove("GESTUS_TOKEN")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (addr, stderr) = listening(&mut child);
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in stderr.map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Served { child, addr, lines }
    }

    /// SIGTERM, then the exit status and everything logged.
    fn terminate(mut self) -> (std::process::ExitStatus, String) {
        let kill = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let status = self.child.wait().unwrap();
        // The reader thread ends at the pipe's end.
        let log: Vec<String> = self.lines.iter().collect();
        (status, log.join("\n"))
    }
}

#[test]
fn an_idle_server_exits_zero_on_sigterm_and_logs_its_shutdown() {
    let served = Served::start();
    let (status, log) = served.terminate();
    assert!(status.success(), "{status:?}: {log}");
    assert!(log.contains("shutting down"), "{log}");
    assert!(log.contains("shut down"), "the drain's end: {log}");
}

#[tokio::test]
async fn the_server_logs_a_session_opening_and_its_end() {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;

    let served = Served::start();
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{}/v1/stream", served.addr))
        .await
        .unwrap();
    let start = r#"{"type":"start","sample_rate":16000,"format":"s16le","channels":1,"pace":"asap","lag_ms":500}"#;
    ws.send(Message::Text(start.into())).await.unwrap();
    let session: serde_json::Value = loop {
        match ws.next().await.unwrap().unwrap() {
            Message::Text(t) => break serde_json::from_str(&t).unwrap(),
            _ => continue,
        }
    };
    let id = session["id"].as_str().unwrap().to_string();
    // One second of silence.
    ws.send(Message::Binary(vec![0u8; 32_000].into()))
        .await
        .unwrap();
    ws.send(Message::Text(r#"{"type":"stop"}"#.into()))
        .await
        .unwrap();
    let mut frames = 0;
    while let Some(Ok(m)) = ws.next().await {
        match m {
            Message::Text(t) if t.starts_with(r#"{"type":"frame""#) => frames += 1,
            Message::Close(_) => break,
            _ => {}
        }
    }
    drop(ws);
    // The end is logged before the close frame goes out.
    let (status, log) = served.terminate();
    assert!(status.success(), "{status:?}: {log}");
    let opened = log
        .lines()
        .find(|l| l.contains("session opened"))
        .unwrap_or_else(|| panic!("{log}"));
    for field in [
        format!("id={id}"),
        "peer=127.0.0.1:".to_string(),
        "structure=p|ahat".to_string(),
        "lag_ms=500".to_string(),
    ] {
        assert!(opened.contains(&field), "{field} in {opened}");
    }
    let ended = log
        .lines()
        .find(|l| l.contains("session ended"))
        .unwrap_or_else(|| panic!("{log}"));
    for field in [
        format!("id={id}"),
        format!("frames={frames}"),
        "duration_s=".to_string(),
        "reason=\"stopped\"".to_string(),
    ] {
        assert!(ended.contains(&field), "{field} in {ended}");
    }
}

/// `gestus bench soak`, briefly: its churn runs (sessions finish whole,
/// clients vanish, subscribers come, go and stall), it reports and draws.
#[test]
fn a_short_soak_reports_every_session_whole_and_the_descriptors_back() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("soak.svg");
    let (_, out, err) = gestus(&[
        "bench",
        "soak",
        "--minutes",
        "0.4",
        "--sessions",
        "4",
        "--sample-s",
        "2",
        "--svg",
        svg.to_str().unwrap(),
    ]);
    let line = |prefix: &str| {
        out.lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix:?} line in:\n{out}\n{err}"))
            .to_string()
    };
    let sessions = line("sessions:");
    assert!(
        sessions.contains(" 0 finished with frames missing") && sessions.ends_with(" 0 failed"),
        "{sessions}"
    );
    let complete: u64 = sessions
        .split(" started, ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(complete >= 2, "{sessions}");
    let fds = line("descriptors:");
    let counts: Vec<&str> = fds
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .collect();
    assert_eq!(counts[0], counts[1], "{fds}");
    assert!(line("memory:").contains("MiB at the end"));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
}
