//! Live model reload (`src/server/live.rs`): `gestus serve --model FILE`
//! with the file replaced and SIGHUP swaps the model under a live session,
//! which finishes on its own model while a new one runs on the new model,
//! each equal to `gestus synth --model` of its model; a garbage file and a
//! model the configuration cannot serve are refused with one log line each
//! and the model stays; `POST /v1/admin/reload` needs the admin token
//! (none configured: 403), reloads, and refuses a file that vanished while
//! running sessions go on and new ones still work; the built-in model has
//! nothing to reload; the old model is freed with its last session; with
//! the server-wide VMC sender on, a model on another skeleton is refused.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Weak;
use std::time::{Duration, Instant};

use crate::common;
use crate::server_common::*;
use gestus::server::settings::ServerParams;
use gestus::server::vmc::VmcParams;
use gestus_core::model::{Model, PoolSegment};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

const ADMIN: &str = "adm1n-t0ken";
const LAG_MS: u64 = 500;

/// Two models whose frames differ, and one the default `[server]
/// structure` (`p|ahat`) cannot be served from, saved in a temporary
/// directory with `live.gmodel`, the file the server is started on (A's
/// bytes).
struct Models {
    dir: tempfile::TempDir,
    a: PathBuf,
    b: PathBuf,
    incompatible: PathBuf,
}

impl Models {
    fn new() -> Models {
        let dir = tempfile::tempdir().unwrap();
        let mut a = Model::default_model().unwrap();
        a.description = "model A (reload test)".into();
        let mut b = a.clone();
        b.description = "model B (reload test)".into();
        // Every pool rotation turned a further 0.3 rad about x: other
        // frames, the same skeleton and classes.
        let (s, c) = (0.15f32.sin(), 0.15f32.cos());
        for PoolSegment { rotations, .. } in &mut b.pool {
            for q in rotations.iter_mut().flatten() {
                // Quaternions are (x, y, z, w); this is (s, 0, 0, c) · q.
                let [x, y, z, w] = *q;
                *q = [c * x + s * w, c * y - s * z, c * z + s * y, c * w - s * x];
            }
        }
        // Without the joint mixtures no `p|…` structure derives.
        let mut incompatible = a.clone();
        incompatible.description = "prosody and affect only".into();
        incompatible
            .emissions
            .retain(|e| ["p", "a"].contains(&e.structure.to_string().as_str()));
        let kept: Vec<_> = incompatible.emissions.iter().map(|e| e.structure).collect();
        incompatible
            .emission_weights
            .retain(|w| kept.contains(&w.structure));
        let models = Models {
            a: dir.path().join("a.gmodel"),
            b: dir.path().join("b.gmodel"),
            incompatible: dir.path().join("incompatible.gmodel"),
            dir,
        };
        a.save(&models.a).unwrap();
        b.save(&models.b).unwrap();
        incompatible.save(&models.incompatible).unwrap();
        std::fs::copy(&models.a, models.live()).unwrap();
        models
    }

    fn live(&self) -> PathBuf {
        self.dir.path().join("live.gmodel")
    }

    /// Replaces the live file with `bytes` at once (a rename, as a deploy
    /// would), so that a reload never reads half a file.
    fn replace_live(&self, bytes: &[u8]) {
        let next = self.dir.path().join("next.gmodel");
        std::fs::write(&next, bytes).unwrap();
        std::fs::rename(&next, self.live()).unwrap();
    }
}

fn sha256(path: &Path) -> String {
    Sha256::digest(std::fs::read(path).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// `gestus serve --model live.gmodel` on a free port with `env`: the
/// child, its address and a thread collecting its log until it exits.
fn serve(
    model: &Path,
    env: &[(&str, &str)],
) -> (Child, SocketAddr, std::thread::JoinHandle<Vec<String>>) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_gestus"));
    command
        .args(["serve", "--listen", "127.0.0.1:0", "--model"])
        .arg(model)
        .env_remove("GESTUS_TOKEN")
        .env_remove("GESTUS_ADMIN_TOKEN")
        .env_remove("RUST_LOG")
        .envs(env.iter().copied())
        .stderr(Stdio::piped());
    let mut child = command.spawn().unwrap();
    let (addr, stderr) = listening(&mut child);
    let log = std::thread::spawn(move || stderr.map_while(Result::ok).collect::<Vec<_>>());
    (child, addr.parse().unwrap(), log)
}

fn signal(child: &Child, name: &str) {
    let kill = Command::new("kill")
        .args([name, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
}

/// Stops the server with SIGTERM: its whole log.
fn stop(mut child: Child, log: std::thread::JoinHandle<Vec<String>>) -> Vec<String> {
    signal(&child, "-TERM");
    assert!(child.wait().unwrap().success());
    log.join().unwrap()
}

/// `GET /v1/model`'s `model`.
async fn live_model(addr: SocketAddr) -> Value {
    let (status, body) = request_to(addr, "GET", "/v1/model", "").await;
    assert_eq!(status, 200, "{body}");
    validated(&body)["model"].clone()
}

/// Waits until `/metrics` counts `n` reloads with `result`.
async fn wait_for_reloads(addr: SocketAddr, result: &str, n: u32) {
    let line = format!("gestus_model_reloads_total{{result=\"{result}\"}} {n}");
    let started = Instant::now();
    loop {
        let (_, metrics) = request_to(addr, "GET", "/metrics", "").await;
        if metrics.lines().any(|l| l == line) {
            return;
        }
        assert!(started.elapsed() < PATIENCE, "no {line:?} in\n{metrics}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A `asap` session of 16 kHz s16le at [`LAG_MS`], and its `session`.
async fn open(addr: SocketAddr) -> (Ws, Value) {
    let mut ws = connect(addr, "/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", LAG_MS)).await;
    (ws, session)
}

/// Sends `pcm` in 8000-byte messages.
async fn send(ws: &mut Ws, pcm: &[u8]) {
    for chunk in pcm.chunks(8000) {
        send_pcm(ws, chunk.to_vec()).await;
    }
}

/// Sends `stop` and reads to the close: the session's frames.
async fn finish(ws: &mut Ws) -> Vec<String> {
    send_json(ws, json!({"type":"stop"})).await;
    let (texts, close) = drain(ws).await;
    assert_eq!(close, 1000);
    frames_of(&texts)
}

/// `examples/speech.wav` as s16le bytes.
fn speech_pcm() -> Vec<u8> {
    let mut reader = hound::WavReader::open(common::SPEECH_WAV).unwrap();
    let spec = reader.spec();
    assert_eq!((spec.sample_rate, spec.channels), (16_000, 1));
    reader
        .samples::<i16>()
        .flat_map(|s| s.unwrap().to_le_bytes())
        .collect()
}

fn synth_with(model: &Path) -> Vec<String> {
    let wav = Path::new(common::SPEECH_WAV);
    let lag = LAG_MS.to_string();
    common::synth_frames_with(wav, &["--lag-ms", &lag, "--model", model.to_str().unwrap()])
}

/// The log lines that contain `what`.
fn lines_with<'a>(log: &'a [String], what: &str) -> Vec<&'a String> {
    log.iter().filter(|l| l.contains(what)).collect()
}

/// The must-show: the model swapped by SIGHUP under a live session. The
/// session opened before finishes on model A, the one opened after runs on
/// B, each giving `gestus synth --model` of its model; `GET /v1/model`
/// names B. Then a garbage file and an incompatible model are refused, each
/// with one log line, B stays and new sessions still get B's frames.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sighup_swaps_the_model_for_new_sessions_and_running_ones_finish_on_theirs() {
    let models = Models::new();
    let (hash_a, hash_b) = (sha256(&models.a), sha256(&models.b));
    let (child, addr, log) = serve(&models.live(), &[]);
    let model = live_model(addr).await;
    assert_eq!(model["hash"], hash_a);
    assert_eq!(model["description"], "model A (reload test)");
    assert_eq!(model["file"], models.live().to_str().unwrap());

    let pcm = speech_pcm();
    let (half, rest) = pcm.split_at(pcm.len() / 4 * 2);
    let (mut on_a, _) = open(addr).await;
    send(&mut on_a, half).await;
    models.replace_live(&std::fs::read(&models.b).unwrap());
    signal(&child, "-HUP");
    wait_for_reloads(addr, "reloaded", 1).await;
    let model = live_model(addr).await;
    assert_eq!(model["hash"], hash_b);
    assert_eq!(model["description"], "model B (reload test)");

    let (mut on_b, _) = open(addr).await;
    send(&mut on_b, &pcm).await;
    send(&mut on_a, rest).await;
    let (frames_a, frames_b) = (finish(&mut on_a).await, finish(&mut on_b).await);
    let (synth_a, synth_b) = (synth_with(&models.a), synth_with(&models.b));
    assert_ne!(synth_a, synth_b, "the two models move differently");
    assert_eq!(frames_a, synth_a, "the running session finished on model A");
    assert_eq!(frames_b, synth_b, "the new session ran on model B");

    models.replace_live(b"not a model at all");
    signal(&child, "-HUP");
    wait_for_reloads(addr, "refused", 1).await;
    models.replace_live(&std::fs::read(&models.incompatible).unwrap());
    signal(&child, "-HUP");
    wait_for_reloads(addr, "refused", 2).await;
    assert_eq!(live_model(addr).await["hash"], hash_b, "B stays");
    let (mut after, _) = open(addr).await;
    send(&mut after, &pcm).await;
    assert_eq!(
        finish(&mut after).await,
        synth_b,
        "new sessions still get B"
    );

    let log = stop(child, log);
    let reloaded = lines_with(&log, "model reloaded: ");
    assert_eq!(reloaded.len(), 1, "{log:#?}");
    assert!(
        reloaded[0].contains(&format!("({}, model B (reload test))", &hash_b[..12])),
        "{}",
        reloaded[0]
    );
    let refused = lines_with(&log, "model reload refused: ");
    assert_eq!(refused.len(), 2, "{log:#?}");
    let still = format!("; still serving {}", &hash_b[..12]);
    assert!(
        refused[0].contains("not gzip") && refused[0].ends_with(&still),
        "{}",
        refused[0]
    );
    assert!(
        refused[1].contains("incompatible")
            && refused[1].contains("p|ahat")
            && refused[1].ends_with(&still),
        "{}",
        refused[1]
    );
}

/// `POST /v1/admin/reload` takes the admin token only (not `?token=`, not
/// a wrong one), answers with the new model, and — the model file
/// vanishing — refuses with `reload_refused` (422) while the session
/// running meanwhile goes on and a new one still works, on the model live;
/// a realtime session beside it all, on the first model, notices nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_admin_reload_needs_its_token_and_a_vanished_file_changes_nothing() {
    let models = Models::new();
    let hash_b = sha256(&models.b);
    let (child, addr, log) = serve(&models.live(), &[("GESTUS_ADMIN_TOKEN", ADMIN)]);
    // On model A (the built-in one's frames) through the reload and the
    // file's vanishing: it must notice neither.
    let neighbour = Neighbour::start(addr, speech(3.0, 7)).await;
    let reload = |headers: String| async move {
        let (status, body) = request_to(addr, "POST", "/v1/admin/reload", &headers).await;
        (status, validated(&body))
    };
    for (headers, problem) in [
        (String::new(), "missing admin token"),
        (
            "Authorization: Bearer nope\r\n".to_string(),
            "wrong admin token",
        ),
    ] {
        let (status, body) = reload(headers).await;
        assert_eq!(status, 401);
        assert_eq!(body["code"], "unauthorized");
        assert_eq!(body["message"], problem);
    }
    let admin = format!("Authorization: Bearer {ADMIN}\r\n");
    models.replace_live(&std::fs::read(&models.b).unwrap());
    let (status, body) = reload(admin.clone()).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["model"]["hash"], hash_b);
    assert_eq!(body["model"], live_model(addr).await);

    let pcm = speech_pcm();
    let (half, rest) = pcm.split_at(pcm.len() / 4 * 2);
    let (mut running, _) = open(addr).await;
    send(&mut running, half).await;
    std::fs::remove_file(models.live()).unwrap();
    let (status, body) = reload(admin).await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["code"], "reload_refused");
    let message = body["message"].as_str().unwrap();
    assert!(
        message.contains("cannot read")
            && message.ends_with(&format!("still serving {}", &hash_b[..12])),
        "{message}"
    );
    assert_eq!(live_model(addr).await["hash"], hash_b);
    let (mut new, _) = open(addr).await;
    send(&mut new, &pcm).await;
    send(&mut running, rest).await;
    let synth_b = synth_with(&models.b);
    assert_eq!(
        finish(&mut running).await,
        synth_b,
        "the running session went on"
    );
    assert_eq!(finish(&mut new).await, synth_b, "a new session still works");
    neighbour.finish().await;

    let log = stop(child, log);
    let refused = lines_with(&log, "model reload refused: ");
    assert_eq!(refused.len(), 1, "{log:#?}");
    assert!(
        refused[0].contains(&format!("{}: cannot read", models.live().display())),
        "{}",
        refused[0]
    );
}

/// Without an admin token the admin routes are off (403 `forbidden`); a
/// server of the built-in model has no file to read again (409). In-process.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn admin_routes_are_off_without_a_token_and_the_built_in_model_has_nothing_to_reload() {
    let server = TestServer::start(ServerParams::default()).await;
    let bearer = format!("Authorization: Bearer {ADMIN}\r\n");
    let (status, body) = server.request("POST", "/v1/admin/reload", &bearer).await;
    assert_eq!(status, 403);
    assert_eq!(validated(&body)["code"], "forbidden");
    server.shutdown().await;

    let server = TestServer::start(ServerParams {
        admin_token: Some(ADMIN.into()),
        ..ServerParams::default()
    })
    .await;
    let before = server.get("/v1/model", "").await;
    let (status, body) = server.request("POST", "/v1/admin/reload", &bearer).await;
    assert_eq!(status, 409, "{body}");
    let body = validated(&body);
    assert_eq!(body["code"], "reload_refused");
    assert!(
        body["message"].as_str().unwrap().contains("built-in"),
        "{body}"
    );
    assert_eq!(server.get("/v1/model", "").await, before);
    server.shutdown().await;
}

/// After a reload, the old `LiveModel` (and with it the server's hold on
/// its tables) is dropped once its last session ends: a session keeps its
/// model alive, the registry does not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_old_model_is_freed_with_its_last_session() {
    let models = Models::new();
    let server = TestServer::start(ServerParams {
        model: Some(models.live()),
        ..ServerParams::default()
    })
    .await;
    let old: Weak<_> = std::sync::Arc::downgrade(&server.sessions.model());
    let (mut running, _) = open(server.addr).await;
    let sessions = server.sessions.clone();
    let new = tokio::task::spawn_blocking(move || sessions.reload())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(new.hash(), sha256(&models.a));
    assert!(old.upgrade().is_some(), "the running session holds it");
    send(&mut running, &speech_pcm()[..32_000]).await;
    finish(&mut running).await;
    let started = Instant::now();
    while old.upgrade().is_some() {
        assert!(started.elapsed() < PATIENCE, "the old model was not freed");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    server.shutdown().await;
}

/// With the server-wide VMC sender on, a model on another skeleton is
/// refused (the receiver's avatar is bound to the bones it was sent); one on
/// the same skeleton reloads. In-process.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_vmc_on_a_model_on_another_skeleton_is_refused() {
    let models = Models::new();
    let mut other = Model::load(&models.a).unwrap();
    other.skeleton.joints[1].offset[0] += 1.0;
    let server = TestServer::start(ServerParams {
        model: Some(models.live()),
        vmc: Some(VmcParams {
            // The discard port: nothing need listen.
            target: "127.0.0.1:9".parse().unwrap(),
            session: None,
        }),
        ..ServerParams::default()
    })
    .await;
    let reload = |sessions: std::sync::Arc<gestus::server::session::Sessions>| async move {
        tokio::task::spawn_blocking(move || sessions.reload().map(|m| m.hash().to_string()))
            .await
            .unwrap()
    };
    other.save(models.live()).unwrap();
    let e = reload(server.sessions.clone()).await.unwrap_err();
    assert!(e.to_string().contains("[vmc]"), "{e}");
    std::fs::copy(&models.b, models.live()).unwrap();
    assert_eq!(
        reload(server.sessions.clone()).await.unwrap(),
        sha256(&models.b)
    );
    server.shutdown().await;
}
