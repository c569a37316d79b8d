//! The browser demo at `GET /` in a real headless Chromium (Debian's
//! `chromium`, driven by playwright-core from `tests/browser/demo.mjs`;
//! WebGL 2 through SwiftShader), its microphone being Chromium's fake
//! capture device playing examples/speech.wav: clicking "Start microphone"
//! streams to `/v1/stream`, frames arrive and the 3-D mannequin's arms turn
//! and the canvas changes, and `examples/threejs/` watches that session
//! from another origin; a VRM 1.0 avatar that `tests/browser/make-vrm.mjs`
//! builds loads, and its upper-arm bones turn while the WAV-file input
//! streams the whole file (one frame per 25 ms) to its `end`; without
//! WebGL the page draws in 2-D. Every request goes to gestus (or the
//! example's own server), and every asset the page names is one gestus
//! serves.
//!
//! Needs `chromium` (apt) and `tests/browser/node_modules` (`npm ci`); `tests/run`
//! installs both. Set `GESTUS_DEMO_SHOTS=DIR` to keep the screenshots.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::SPEECH_WAV;
use crate::server_common::TestServer;
use gestus::server::settings::ServerParams;
use gestus::server::web::{ASSETS, VENDOR};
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

/// Runs demo.mjs against `url`, serving examples/threejs on
/// 127.0.0.1:`example_port`: its measurements.
fn drive(url: &str, wav: &Path, shots: &Path, example_port: u16) -> Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let browser_dir = root.join("tests/browser");
    check_tools(&browser_dir);
    let out = Command::new("node")
        .current_dir(&browser_dir)
        .arg("demo.mjs")
        .arg(url)
        .arg(wav)
        .arg(shots)
        .arg(root.join("examples/threejs"))
        .arg(example_port.to_string())
        .env("CHROMIUM", chromium())
        .output()
        .expect("run node");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "demo.mjs failed: {stderr}{stdout}");
    serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

/// A port free now, for the example's static server (the gestus server
/// must allow its origin before it starts).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The vendored routes.
fn vendor_routes() -> BTreeSet<String> {
    ASSETS
        .iter()
        .map(|&(path, _, _)| path.to_string())
        .filter(|p| p.starts_with(VENDOR))
        .collect()
}

fn strings(m: &Value, k: &str) -> BTreeSet<String> {
    m[k].as_array()
        .unwrap_or_else(|| panic!("{k} in {m}"))
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_streams_the_microphone_and_a_wav_file_and_moves_the_mannequin_and_an_avatar() {
    let example_port = free_port();
    let server = TestServer::start(ServerParams {
        allowed_origins: vec![format!("http://127.0.0.1:{example_port}")],
        ..ServerParams::default()
    })
    .await;
    let url = format!("http://{}/", server.addr);
    let wav = PathBuf::from(SPEECH_WAV);
    let tmp = tempfile::tempdir().unwrap();
    let shots = std::env::var_os("GESTUS_DEMO_SHOTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().to_path_buf());
    std::fs::create_dir_all(&shots).unwrap();
    let m = {
        let (url, wav, shots) = (url.clone(), wav.clone(), shots.clone());
        tokio::task::spawn_blocking(move || drive(&url, &wav, &shots, example_port))
            .await
            .unwrap()
    };
    println!("browser: {m}");
    let n = |k: &str| m[k].as_u64().unwrap_or_else(|| panic!("{k} in {m}"));
    let turn = |k: &str, side: &str| {
        m[k][side]
            .as_f64()
            .unwrap_or_else(|| panic!("{k}.{side} in {m}"))
    };

    // The microphone, on the 3-D mannequin: frames arrived, the figure is
    // drawn, its upper arms turn and the canvas changes with them.
    assert_eq!(m["viewKind"], "3d", "WebGL works here: {m}");
    assert!(n("framesA") >= 40, "{m}");
    assert!(n("framesB") > n("framesA"), "frames kept coming: {m}");
    assert!(n("micFrames") >= n("framesB"), "{m}");
    assert!(n("idleVsLive") > 5_000, "the mannequin was drawn: {m}");
    assert!(n("liveChange") > 200, "the arms moved on the canvas: {m}");
    for side in ["left", "right"] {
        assert!(turn("mannequinTurn", side) > 10.0, "{side} arm: {m}");
    }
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

    // The avatar: it loaded (by its meta name), replaced the mannequin on
    // the canvas, and its own upper-arm bones turned with the WAV's frames.
    assert!(
        m["avatarStatus"]
            .as_str()
            .is_some_and(|s| s.starts_with("avatar gestus test figure (VRM 1.0)")),
        "{m}"
    );
    assert!(
        n("avatarVsMannequin") > 1_000,
        "the avatar replaced the mannequin: {m}"
    );
    assert!(
        n("avatarChange") > 200,
        "the avatar moved on the canvas: {m}"
    );
    for side in ["left", "right"] {
        assert!(turn("avatarTurn", side) > 10.0, "{side} arm: {m}");
        // The same frame puts the avatar's arm where the mannequin's is.
        assert!(turn("avatarVsMannequinDeg", side) < 0.5, "{side} arm: {m}");
    }

    // The WAV file: every frame of its 6 s, then `end`.
    let reader = hound::WavReader::open(&wav).unwrap();
    let seconds = f64::from(reader.duration()) / f64::from(reader.spec().sample_rate);
    let expected = gestus_core::clock::frames_in(seconds);
    assert_eq!(n("fileFrames"), expected, "{m}");
    assert_eq!(m["fileStatus"], format!("ended after {expected} frames"));

    // examples/threejs, on another origin, watched the microphone session.
    assert!(n("exampleFramesA") >= 20, "{m}");
    assert!(n("exampleFramesB") > n("exampleFramesA"), "{m}");
    assert!(
        n("exampleChange") > 200,
        "the example's mannequin moved: {m}"
    );

    // Without WebGL: the 2-D drawing, no avatar control, no three.js.
    assert_eq!(m["fallbackKind"], "2d", "{m}");
    assert_eq!(m["fallbackAvatarHidden"], true, "{m}");
    assert!(n("fallbackChange") > 200, "the 2-D arms moved: {m}");
    assert!(strings(&m, "fallbackVendor").is_empty(), "{m}");

    // Nothing came from elsewhere; the page loaded every vendored file,
    // the example three.js and its controls from gestus.
    assert!(n("requests") > 10, "{m}");
    assert!(strings(&m, "foreignRequests").is_empty(), "{m}");
    assert_eq!(strings(&m, "demoVendor"), vendor_routes(), "{m}");
    let example = strings(&m, "exampleVendor");
    for file in [
        "three/build/three.module.js",
        "three/build/three.core.js",
        "three/examples/jsm/controls/OrbitControls.js",
    ] {
        assert!(example.contains(&format!("{VENDOR}{file}")), "{file}: {m}");
    }
    for shot in [
        "demo-3d.png",
        "demo-avatar.png",
        "example-threejs.png",
        "demo-2d.png",
    ] {
        assert!(shots.join(shot).exists(), "{shot}");
    }
    server.shutdown().await;
}

/// `js` without its comments (`/* … */`, and `//` to the end of the line
/// where it starts a line or follows a space: not the `//` of a URL in a
/// string). The vendored files' comments name URLs and example imports.
fn without_comments(js: &str) -> String {
    let mut out = String::with_capacity(js.len());
    let mut rest = js;
    while !rest.is_empty() {
        if let Some(tail) = rest.strip_prefix("/*") {
            rest = tail.find("*/").map_or("", |end| &tail[end + 2..]);
        } else if rest.starts_with("//") && out.chars().next_back().is_none_or(char::is_whitespace)
        {
            rest = rest.find('\n').map_or("", |end| &rest[end..]);
        } else {
            let c = rest.chars().next().unwrap();
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out
}

/// The quoted string at the start of `text`, if it starts with one.
fn quoted(text: &str) -> Option<&str> {
    let quote = text.chars().next().filter(|c| *c == '"' || *c == '\'')?;
    let end = text[1..].find(quote)?;
    Some(&text[1..1 + end])
}

/// Whether `keyword` at `at` in `js` is a word of its own.
fn word_at(js: &str, at: usize, keyword: &str) -> bool {
    let before = js[..at].chars().next_back();
    let after = js[at + keyword.len()..].chars().next();
    let part = |c: char| c.is_alphanumeric() || c == '_' || c == '$';
    !before.is_some_and(|c| part(c) || c == '.') && !after.is_some_and(part)
}

/// The module specifiers and script/worklet paths a JavaScript file names
/// in its statements: `import … from "x"`, `export … from "x"`,
/// `import "x"`, `import("x")`, `addModule("x")` (not a "from" in prose).
fn js_specifiers(js: &str) -> Vec<String> {
    let js = &without_comments(js);
    let mut found = Vec::new();
    for keyword in ["import", "export", "addModule"] {
        for (at, _) in js.match_indices(keyword) {
            // `audioWorklet.addModule(…)` is a method; the others keywords.
            if keyword != "addModule" && !word_at(js, at, keyword) {
                continue;
            }
            let rest = js[at + keyword.len()..].trim_start();
            let spec = if let Some(call) = rest.strip_prefix('(') {
                quoted(call.trim_start())
            } else if keyword == "import" && quoted(rest).is_some() {
                quoted(rest)
            } else if keyword == "addModule"
                || (keyword == "export" && !rest.starts_with(['{', '*']))
            {
                None
            } else {
                // `import x from "y"`, `import { … } from "y"`, `export * from "y"`:
                // the statement's last `from`.
                let statement = &rest[..rest.find(';').unwrap_or(rest.len())];
                statement
                    .match_indices("from")
                    .filter(|(i, _)| word_at(statement, *i, "from"))
                    .filter_map(|(i, _)| quoted(statement[i + 4..].trim_start()))
                    .last()
            };
            if let Some(spec) = spec.filter(|s| !s.is_empty()) {
                found.push(spec.to_string());
            }
        }
    }
    found
}

/// The `src`/`href` attributes of an HTML page.
fn html_links(html: &str) -> Vec<String> {
    let mut found = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for (at, _) in html.match_indices(attr) {
            let rest = &html[at + attr.len()..];
            found.push(rest[..rest.find('"').unwrap()].to_string());
        }
    }
    found
}

/// The page's import map: bare name (or prefix ending in `/`) → path.
fn import_map(html: &str) -> Vec<(String, String)> {
    let open = "<script type=\"importmap\">";
    let start = html.find(open).expect("an import map") + open.len();
    let end = start + html[start..].find("</script>").unwrap();
    let map: Value = serde_json::from_str(&html[start..end]).expect("the import map is JSON");
    map["imports"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_str().unwrap().to_string()))
        .collect()
}

/// Where `spec`, named by the asset at `from`, is fetched from: a path on
/// this server, or the text itself if it goes elsewhere.
fn resolve(spec: &str, from: &str, map: &[(String, String)]) -> String {
    if spec.starts_with('/') && !spec.starts_with("//") {
        return spec.to_string();
    }
    if spec.starts_with("./") || spec.starts_with("../") {
        let mut parts: Vec<&str> = from.split('/').collect();
        parts.pop();
        for part in spec.split('/') {
            match part {
                "." => {}
                ".." => {
                    parts.pop();
                }
                p => parts.push(p),
            }
        }
        return parts.join("/");
    }
    for (name, path) in map {
        if spec == name {
            return path.clone();
        }
        if let Some(tail) = name
            .ends_with('/')
            .then(|| spec.strip_prefix(name.as_str()))
            .flatten()
        {
            return format!("{path}{tail}");
        }
    }
    spec.to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_asset_is_served_by_gestus_and_nothing_comes_from_elsewhere() {
    let server = TestServer::start(ServerParams::default()).await;
    let routes: BTreeSet<&str> = ASSETS.iter().map(|&(path, _, _)| path).collect();
    let index = ASSETS.iter().find(|a| a.0 == "/").unwrap().2;
    let map = import_map(index);
    for (name, path) in &map {
        assert!(
            routes.contains(path.as_str()) || path.ends_with('/'),
            "{name} → {path}"
        );
        assert!(path.starts_with(VENDOR), "{name} → {path}");
    }
    // From the page, follow every link, import and worklet: each is a route
    // of this server (API links aside), and together they reach every asset.
    let mut reached = BTreeSet::from(["/".to_string()]);
    let mut todo = vec!["/".to_string()];
    while let Some(page) = todo.pop() {
        let (status, body) = server.get(&page, "").await;
        assert_eq!(status, 200, "{page}");
        let (_, _, compiled) = ASSETS.iter().find(|a| a.0 == page).unwrap();
        assert!(body == *compiled, "{page} is served as compiled");
        if !page.starts_with(VENDOR) {
            // The page's own text names no other host (the vendored files
            // do, in comments and licence headers: their imports are
            // followed instead).
            assert!(
                !body.contains("http://") && !body.contains("https://"),
                "{page} names another host"
            );
        }
        let names = if page == "/" {
            html_links(&body)
        } else {
            js_specifiers(&body)
        };
        for spec in names {
            if spec.starts_with("data:") {
                continue;
            }
            let path = resolve(&spec, &page, &map);
            assert!(path.starts_with('/'), "{page} loads {spec} from elsewhere");
            if !path.starts_with("/assets/") {
                // The footer's links to the API.
                continue;
            }
            assert!(
                routes.contains(path.as_str()),
                "{page} names {spec} ({path}), not served"
            );
            if reached.insert(path.clone()) {
                todo.push(path);
            }
        }
    }
    let unreached: Vec<&&str> = routes.iter().filter(|r| !reached.contains(**r)).collect();
    assert!(
        unreached.is_empty(),
        "served but not used by the page: {unreached:?}"
    );
    server.shutdown().await;
}
