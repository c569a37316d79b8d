//! The browser demo at `GET /` in a real headless Chromium (Debian's
//! `chromium`, driven by playwright-core from `tests/browser/demo.mjs`), its
//! microphone being Chromium's fake capture device playing
//! examples/speech.wav: clicking "Start microphone" streams to
//! `/v1/stream`, frames arrive and the drawing moves; the WAV-file input
//! streams the whole file (one frame per 25 ms) to its `end`.
//!
//! Needs `chromium` (apt) and `tests/browser/node_modules` (`npm ci`); `tests/run`
//! installs both. Set `GESTUS_DEMO_SHOTS=DIR` to keep the screenshots.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::SPEECH_WAV;
use crate::server_common::TestServer;
use gestus::config::ServerParams;
use serde_json::Value;

const INSTALL: &str =
    "tests/run installs them (as root), or: apt-get install -y chromium nodejs npm && (cd tests/browser && npm ci)";

fn chromium() -> PathBuf {
    std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"))
}

/// Panics with how to install what is missing.
fn check_tools(browser_dir: &Path) {
    let node = Command::new("node").arg("--version").output();
    assert!(
        node.is_ok_and(|o| o.status.success()),
        "the browser test needs node (>= 20); {INSTALL}"
    );
    assert!(
        chromium().exists(),
        "the browser test needs Chromium at {}; {INSTALL}",
        chromium().display()
    );
    assert!(
        browser_dir.join("node_modules/playwright-core").exists(),
        "the browser test needs playwright-core in {}; {INSTALL}",
        browser_dir.display()
    );
}

/// Runs demo.mjs against `url`: its measurements.
fn drive(url: &str, wav: &Path, shots: &Path) -> Value {
    let browser_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser");
    check_tools(&browser_dir);
    let out = Command::new("node")
        .current_dir(&browser_dir)
        .arg("demo.mjs")
        .arg(url)
        .arg(wav)
        .arg(shots)
        .env("CHROMIUM", chromium())
        .output()
        .expect("run node");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "demo.mjs failed: {stderr}{stdout}");
    serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_streams_the_microphone_and_a_wav_file_and_draws_the_arms_moving() {
    let server = TestServer::start(ServerParams::default()).await;
    let url = format!("http://{}/", server.addr);
    let wav = PathBuf::from(SPEECH_WAV);
    let tmp = tempfile::tempdir().unwrap();
    let shots = std::env::var_os("GESTUS_DEMO_SHOTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().to_path_buf());
    std::fs::create_dir_all(&shots).unwrap();
    let m = {
        let (url, wav, shots) = (url.clone(), wav.clone(), shots.clone());
        tokio::task::spawn_blocking(move || drive(&url, &wav, &shots))
            .await
            .unwrap()
    };
    println!("browser: {m}");
    let n = |k: &str| m[k].as_u64().unwrap_or_else(|| panic!("{k} in {m}"));

    // The microphone: frames arrived, the skeleton is drawn, and it moves.
    assert!(n("framesA") >= 40, "{m}");
    assert!(n("framesB") > n("framesA"), "frames kept coming: {m}");
    assert!(n("micFrames") >= n("framesB"), "{m}");
    assert!(n("idleVsLive") > 2_000, "the skeleton was drawn: {m}");
    assert!(n("liveChange") > 200, "the arms moved on the canvas: {m}");
    assert!(
        m["class"]
            .as_str()
            .is_some_and(|c| c.parse::<usize>().is_ok()),
        "{m}"
    );
    let gauges = m["gauges"].as_array().unwrap();
    assert_eq!(gauges.len(), 3);
    assert!(gauges
        .iter()
        .all(|g| g.as_f64().is_some_and(|g| (-1.0..=1.0).contains(&g))));

    // The WAV file: every frame of its 6 s, then `end`.
    let reader = hound::WavReader::open(&wav).unwrap();
    let seconds = f64::from(reader.duration()) / f64::from(reader.spec().sample_rate);
    let expected = gestus::clock::frames_in(seconds);
    assert_eq!(n("fileFrames"), expected, "{m}");
    assert_eq!(m["fileStatus"], format!("ended after {expected} frames"));
    for shot in ["demo-mic.png", "demo-file.png"] {
        assert!(shots.join(shot).exists(), "{shot}");
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_asset_is_served_by_gestus_and_nothing_comes_from_elsewhere() {
    let server = TestServer::start(ServerParams::default()).await;
    let mut loaded = String::new();
    for page in [
        "/",
        "/assets/demo.js",
        "/assets/capture-worklet.js",
        "/assets/style.css",
    ] {
        let (status, body) = server.get(page, "").await;
        assert_eq!(status, 200, "{page}");
        assert!(
            !body.contains("http://") && !body.contains("https://"),
            "{page} loads from elsewhere"
        );
        loaded.push_str(&body);
    }
    for asset in [
        "/assets/style.css",
        "/assets/demo.js",
        "/assets/capture-worklet.js",
    ] {
        assert!(loaded.contains(asset), "{asset} is used by the page");
    }
    server.shutdown().await;
}
