//! Cluster mode (`src/server/nats.rs`) with a real `nats-server`
//! (Debian's package, which `tests/run` installs; JetStream on) and
//! `gestus serve --nats` children on loopback: a session streamed into
//! node `a` and subscribed on node `b` gets every message, its frames
//! `gestus synth`'s; both nodes list it, and neither once it ends; killing
//! `a` ends `b`'s subscriber with `node_lost` and close 4502 within the
//! node timeout and takes the session out of the directory; stopping and
//! restarting the NATS server leaves a local session's frames untouched,
//! both nodes `degraded` meanwhile, and the cluster whole again after; a
//! NATS server that stalls (SIGSTOP) holds up neither a session nor its
//! local subscriber, and its remote one loses nothing it is not told of;
//! a stalled remote subscriber loses the oldest and is told, as a local
//! one; credentials in the NATS URL are used and never shown; without
//! `[nats]` nothing of it starts.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common;
use crate::server_common::*;
use serde_json::{json, Value};

const LAG_MS: u64 = 500;
/// The nodes' `[nats]` timing: fast, for short tests.
const HEARTBEAT_S: f64 = 0.25;
const NODE_TIMEOUT_S: f64 = 1.5;

/// A `nats-server -js` on a free loopback port, with its store in a
/// temporary directory; killed when dropped.
struct Nats {
    child: Option<Child>,
    port: u16,
    dir: tempfile::TempDir,
    args: Vec<String>,
}

impl Nats {
    fn start() -> Nats {
        Self::with_args(&[])
    }

    /// With further arguments (`--user`, `--pass`).
    fn with_args(args: &[&str]) -> Nats {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let mut nats = Nats {
            child: None,
            port,
            dir: tempfile::tempdir().unwrap(),
            args: args.iter().map(|a| a.to_string()).collect(),
        };
        nats.restart();
        nats
    }

    fn url(&self) -> String {
        format!("nats://127.0.0.1:{}", self.port)
    }

    /// Starts the server (again, on the same port) and waits until it
    /// accepts connections.
    fn restart(&mut self) {
        let child = Command::new("nats-server")
            .args([
                "-a",
                "127.0.0.1",
                "-p",
                &self.port.to_string(),
                "-js",
                "-sd",
            ])
            .arg(self.dir.path())
            .args(&self.args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("nats-server (Debian's package nats-server; tests/run installs it)");
        self.child = Some(child);
        let started = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(started.elapsed() < PATIENCE, "nats-server never listened");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sends the server `signal` (`-STOP`, `-CONT`).
    fn signal(&self, signal: &str) {
        let pid = self.child.as_ref().expect("running").id().to_string();
        assert!(Command::new("kill")
            .args([signal, &pid])
            .status()
            .unwrap()
            .success());
    }

    fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Nats {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A `gestus serve --nats … --node NAME` child; killed when dropped.
struct Node {
    child: Child,
    addr: SocketAddr,
    _config: tempfile::TempDir,
}

impl Node {
    fn start(name: &str, nats: &Nats) -> Node {
        Self::at(name, &nats.url())
    }

    /// A node of the NATS server at `url`.
    fn at(name: &str, url: &str) -> Node {
        let config = tempfile::tempdir().unwrap();
        let file: PathBuf = config.path().join("gestus.toml");
        std::fs::write(
            &file,
            format!("[nats]\nheartbeat_s = {HEARTBEAT_S}\nnode_timeout_s = {NODE_TIMEOUT_S}\n"),
        )
        .unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_gestus"))
            .args(["serve", "--listen", "127.0.0.1:0", "--config"])
            .arg(&file)
            .args(["--nats", url, "--node", name])
            .env_remove("GESTUS_TOKEN")
            .env_remove("GESTUS_NATS")
            .env_remove("GESTUS_NODE")
            .env_remove("RUST_LOG")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (addr, stderr) = listening(&mut child);
        std::thread::spawn(move || stderr.map_while(Result::ok).for_each(drop));
        Node {
            child,
            addr: addr.parse().unwrap(),
            _config: config,
        }
    }

    async fn health(&self) -> String {
        let (status, body) = request_to(self.addr, "GET", "/healthz", "").await;
        assert_eq!(status, 200, "{body}");
        body
    }

    /// Waits until `/healthz` starts with `word` (`ok`, `degraded`).
    async fn wait_health(&self, word: &str) -> Duration {
        let started = Instant::now();
        loop {
            let body = self.health().await;
            if body.starts_with(word) {
                return started.elapsed();
            }
            assert!(started.elapsed() < PATIENCE, "healthz stays {body:?}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// `GET /v1/sessions` (validated).
    async fn sessions(&self) -> Value {
        let (status, body) = request_to(self.addr, "GET", "/v1/sessions", "").await;
        assert_eq!(status, 200, "{body}");
        validated(&body)
    }

    /// Session `id`'s listing, if listed.
    async fn listing(&self, id: &str) -> Option<Value> {
        self.sessions().await["sessions"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["id"] == id)
            .cloned()
    }

    /// Waits until session `id` is listed (`true`) or not: how long it took.
    async fn wait_listed(&self, id: &str, listed: bool) -> Duration {
        let started = Instant::now();
        while self.listing(id).await.is_some() != listed {
            assert!(
                started.elapsed() < PATIENCE,
                "{id} listed: {listed} never seen"
            );
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
        started.elapsed()
    }

    /// Waits until metric `name` reads `value` (the server counts a
    /// subscriber out once its connection's task ends, just after the close).
    async fn wait_metric(&self, name: &str, value: f64) {
        let started = Instant::now();
        while self.metric(name).await != value {
            assert!(started.elapsed() < PATIENCE, "{name} never {value}");
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }

    async fn metric(&self, name: &str) -> f64 {
        let (_, metrics) = request_to(self.addr, "GET", "/metrics", "").await;
        metrics
            .lines()
            .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in\n{metrics}"))
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// NATS and two nodes `a` and `b`, both in the directory.
async fn cluster() -> (Nats, Node, Node) {
    let nats = Nats::start();
    let a = Node::start("a", &nats);
    let b = Node::start("b", &nats);
    a.wait_health("ok").await;
    b.wait_health("ok").await;
    (nats, a, b)
}

/// `examples/speech.wav` as s16le bytes.
fn speech_pcm() -> Vec<u8> {
    let mut reader = hound::WavReader::open(common::SPEECH_WAV).unwrap();
    reader
        .samples::<i16>()
        .flat_map(|s| s.unwrap().to_le_bytes())
        .collect()
}

/// A realtime session on `node`: its stream and its `session` message.
async fn open(node: &Node) -> (Ws, Value) {
    let mut ws = connect(node.addr, "/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "realtime", LAG_MS)).await;
    (ws, session)
}

/// A subscriber to session `id` on `node`, past its `session` message
/// (returned).
async fn subscribe(node: &Node, id: &str) -> (Ws, Value) {
    let mut ws = connect(node.addr, &format!("/v1/sessions/{id}/frames")).await;
    match next(&mut ws).await {
        Seen::Json(v) if v["type"] == "session" => (ws, v),
        other => panic!("expected session, got {other:?}"),
    }
}

/// Sends `pcm` at twice real time in 100 ms messages, then `stop`.
async fn send_speech(ws: &mut Ws, pcm: &[u8]) {
    for chunk in pcm.chunks(3200) {
        send_pcm(ws, chunk.to_vec()).await;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    send_json(ws, json!({"type":"stop"})).await;
}

/// The must-show: a session streamed into `a`, subscribed on `b`: `b`'s
/// subscriber gets the same messages in the same order as `a`'s own, its
/// frames `gestus synth`'s for the same audio; both nodes list it (with
/// its node) while it lives and neither after; the NATS metrics count it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_on_one_node_reaches_a_subscriber_on_the_other_as_synth_makes_it() {
    let (_nats, a, b) = cluster().await;
    let (mut stream, session) = open(&a).await;
    let id = session["id"].as_str().unwrap().to_string();
    assert!(
        id.starts_with("a-"),
        "{id}: ids begin with their node's name"
    );
    for node in [&a, &b] {
        let listed = node.listing(&id).await.expect("listed on both nodes");
        assert_eq!(listed["node"], "a", "{listed}");
        assert_eq!(listed["lag_ms"], LAG_MS, "{listed}");
        assert_eq!(listed["structure"], session["structure"], "{listed}");
    }
    let (mut remote, remote_session) = subscribe(&b, &id).await;
    assert_eq!(remote_session, session, "the same session message");
    let (mut local, _) = subscribe(&a, &id).await;
    assert_eq!(b.metric("gestus_remote_subscribers").await, 1.0);

    send_speech(&mut stream, &speech_pcm()).await;
    let (streamed, stream_close) = drain(&mut stream).await;
    let (on_a, a_close) = drain(&mut local).await;
    let (on_b, b_close) = drain(&mut remote).await;
    assert_eq!((stream_close, a_close, b_close), (1000, 1000, 1000));

    let expected = common::synth_frames(std::path::Path::new(common::SPEECH_WAV), LAG_MS);
    assert_eq!(frames_of(&on_b).len(), expected.len(), "every frame");
    assert!(frames_of(&on_b) == expected, "b's frames are synth's");
    assert!(on_b == on_a, "b got what a's own subscriber got, in order");
    assert_eq!(frames_of(&streamed), expected);
    assert!(on_b.last().unwrap().starts_with(r#"{"type":"end""#));

    a.wait_listed(&id, false).await;
    b.wait_listed(&id, false).await;
    let published = a.metric("gestus_nats_published_total").await;
    let received = b.metric("gestus_nats_received_total").await;
    eprintln!(
        "{} frames through NATS; published on a {published}, received on b {received}",
        expected.len()
    );
    assert!(published >= on_b.len() as f64, "{published}");
    assert!(received >= on_b.len() as f64, "{received}");
    b.wait_metric("gestus_remote_subscribers", 0.0).await;
    assert_eq!(b.metric("gestus_nats_connected").await, 1.0);
}

/// The must-show: node `a` killed (SIGKILL, no goodbye) under a session
/// that `b` relays: `b`'s subscriber gets `end` with `node_lost` and close
/// 4502, and the session leaves `b`'s list, both within the node timeout
/// and a few heartbeats.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killing_a_node_ends_its_remote_subscribers_with_node_lost() {
    let (_nats, mut a, b) = cluster().await;
    let (mut stream, session) = open(&a).await;
    let id = session["id"].as_str().unwrap().to_string();
    let (mut remote, _) = subscribe(&b, &id).await;
    let feeding = tokio::spawn(async move {
        let pcm = speech_pcm();
        for chunk in pcm.chunks(640).cycle() {
            if futures_util::SinkExt::send(
                &mut stream,
                tokio_tungstenite::tungstenite::Message::Binary(chunk.to_vec().into()),
            )
            .await
            .is_err()
            {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    });
    let mut frames = 0;
    while frames < 20 {
        match next(&mut remote).await {
            Seen::Json(v) if v["type"] == "frame" => frames += 1,
            Seen::Json(_) => {}
            other => panic!("before the kill: {other:?}"),
        }
    }
    a.child.kill().unwrap();
    a.child.wait().unwrap();
    let killed = Instant::now();
    let end = loop {
        match next(&mut remote).await {
            Seen::Json(v) if v["type"] == "end" => break v,
            Seen::Json(v) if v["type"] == "frame" || v["type"] == "segment" => {}
            other => panic!("after the kill: {other:?}"),
        }
    };
    let told = killed.elapsed();
    assert_eq!(end["reason"], "node_lost", "{end}");
    assert!(end["frames"].as_u64().unwrap() >= 20, "{end}");
    assert_eq!(next(&mut remote).await, Seen::Close(4502));
    let unlisted = b.wait_listed(&id, false).await + told;
    eprintln!(
        "node killed: its remote subscriber told after {:.2} s, its session unlisted after {:.2} s (node timeout {NODE_TIMEOUT_S} s, heartbeat {HEARTBEAT_S} s)",
        told.as_secs_f64(),
        unlisted.as_secs_f64()
    );
    // Within the node timeout, and a second for a loaded machine's scheduling.
    let bound = Duration::from_secs_f64(NODE_TIMEOUT_S + 1.0);
    assert!(told < bound, "told after {told:?}");
    assert!(unlisted < bound, "unlisted after {unlisted:?}");
    assert_eq!(b.health().await, "ok\n");
    feeding.abort();
}

/// The must-show: the NATS server stopped for two seconds and started
/// again (empty: its JetStream state was in memory) while a realtime
/// session streams on `a`: the session gets every frame on time, byte for
/// byte synth's; both nodes say `degraded` meanwhile, `a` lists its own
/// session as `partial`; afterwards both are `ok` again, the directory
/// lists a new session of `a` on `b`, and `b` subscribes to it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nats_going_away_leaves_local_sessions_whole_and_the_cluster_rejoins() {
    let (mut nats, a, b) = cluster().await;
    let neighbour = Neighbour::start(a.addr, speech(4.0, 31)).await;
    tokio::time::sleep(Duration::from_millis(1000)).await;

    nats.stop();
    let a_degraded = a.wait_health("degraded").await;
    b.wait_health("degraded").await;
    let partial = a.sessions().await;
    assert_eq!(partial["partial"], true, "{partial}");
    assert!(
        partial["sessions"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["id"] == neighbour.id.as_str()),
        "a still lists its own session: {partial}"
    );
    tokio::time::sleep(Duration::from_millis(2000)).await;

    nats.restart();
    let a_back = a.wait_health("ok").await;
    let b_back = b.wait_health("ok").await;
    eprintln!(
        "NATS stopped: a degraded after {:.2} s; restarted: a ok after {:.2} s, b after {:.2} s",
        a_degraded.as_secs_f64(),
        a_back.as_secs_f64(),
        b_back.as_secs_f64()
    );
    b.wait_listed(&neighbour.id, true).await;
    let report = neighbour.finish().await;
    assert!(report.frames > 0);

    let (mut stream, session) = open(&a).await;
    let id = session["id"].as_str().unwrap().to_string();
    assert_eq!(b.listing(&id).await.expect("listed on b")["node"], "a");
    let (mut remote, _) = subscribe(&b, &id).await;
    send_speech(&mut stream, &speech_pcm()[..32_000]).await;
    let (on_b, close) = drain(&mut remote).await;
    assert_eq!(close, 1000);
    let (streamed, _) = drain(&mut stream).await;
    assert_eq!(frames_of(&on_b), frames_of(&streamed), "after the rejoin");
    assert!(!frames_of(&on_b).is_empty());
}

/// A NATS server that stops reading (SIGSTOP, three seconds) under a
/// realtime session of `a` with a subscriber on `b`: the session gets
/// every frame on time, synth's; `b`'s subscriber gets its frames in order
/// once NATS goes on, any gap announced by a `dropped`, then `end` and
/// 1000, and no `node_lost` (the directory did not answer, which says
/// nothing of the node).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_nats_server_holds_up_no_session() {
    let (nats, a, b) = cluster().await;
    let neighbour = Neighbour::start(a.addr, speech(4.0, 32)).await;
    let (mut remote, _) = subscribe(&b, &neighbour.id).await;
    let reading = tokio::spawn(async move { drain(&mut remote).await });
    tokio::time::sleep(Duration::from_millis(1000)).await;
    nats.signal("-STOP");
    tokio::time::sleep(Duration::from_millis(3000)).await;
    nats.signal("-CONT");
    let report = neighbour.finish().await;
    let (on_b, close) = tokio::time::timeout(PATIENCE, reading)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(close, 1000, "{:?}", on_b.last());
    let end: Value = serde_json::from_str(on_b.last().unwrap()).unwrap();
    assert_eq!(end["type"], "end", "{end}");
    assert!(end.get("reason").is_none(), "{end}");
    let mut expected_seq = None;
    let mut announced = 0;
    for t in &on_b {
        let m: Value = serde_json::from_str(t).unwrap();
        match m["type"].as_str() {
            Some("dropped") => announced += 1,
            Some("frame") => {
                let seq = m["seq"].as_u64().unwrap();
                if let Some(e) = expected_seq {
                    assert!(
                        seq == e || (seq > e && announced > 0),
                        "frame {seq} after {e}"
                    );
                }
                expected_seq = Some(seq + 1);
            }
            _ => {}
        }
    }
    let frames = frames_of(&on_b).len();
    eprintln!(
        "NATS stalled 3 s: the session got all {} frames (lateness p99 {:.1} ms); b's subscriber {frames}, {announced} dropped notices",
        report.frames, report.lateness_p99_ms
    );
    assert!(frames > 0);
    a.wait_health("ok").await;
    b.wait_health("ok").await;
}

/// A NATS server that wants a user and password: a node given them in the
/// URL joins, one without stays `degraded`, and neither shows the password
/// (`/healthz`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn credentials_in_the_nats_url_are_used_and_never_shown() {
    let nats = Nats::with_args(&["--user", "gestus", "--pass", "s3cret"]);
    let port = nats.port;
    let with = Node::at("a", &format!("nats://gestus:s3cret@127.0.0.1:{port}"));
    let without = Node::at("b", &nats.url());
    with.wait_health("ok").await;
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let refused = without.health().await;
    assert_eq!(
        refused,
        format!("degraded: NATS unreachable at nats://127.0.0.1:{port}\n")
    );
    let (mut stream, session) = open(&with).await;
    assert!(with
        .listing(session["id"].as_str().unwrap())
        .await
        .is_some());
    send_json(&mut stream, json!({"type":"stop"})).await;
    drain(&mut stream).await;
}

/// Without `[nats]`: no NATS metric, no `node` in the list, ids as a
/// single server makes them, `/healthz` plain `ok`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_nats_nothing_of_the_cluster_starts() {
    let server = TestServer::start(gestus::server::settings::ServerParams::default()).await;
    let (_, metrics) = server.get("/metrics", "").await;
    assert!(!metrics.contains("gestus_nats"), "{metrics}");
    assert!(!metrics.contains("gestus_remote_subscribers"), "{metrics}");
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", LAG_MS)).await;
    let id = session["id"].as_str().unwrap();
    assert!(id.starts_with('s'), "{id}");
    let (_, list) = server.get("/v1/sessions", "").await;
    let list = validated(&list);
    assert!(list.get("partial").is_none(), "{list}");
    let listed = &list["sessions"][0];
    assert_eq!(listed["id"], id);
    assert!(listed.get("node").is_none(), "{listed}");
    assert_eq!(server.get("/healthz", "").await, (200, "ok\n".to_string()));
    send_json(&mut ws, json!({"type":"stop"})).await;
    drain(&mut ws).await;
    server.shutdown().await;
}

/// Two subscribers on `b` to a session of `a`, one reading and one stalled
/// (tiny socket buffers, reading nothing until the end): the reading one
/// gets every message the stream gets, in order; the stalled one loses the
/// oldest and is told how many (`dropped`), the two adding up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_remote_subscriber_loses_messages_and_is_told_and_slows_nothing() {
    let (_nats, a, b) = cluster().await;
    let (mut stream, session) = open(&a).await;
    let path = format!("/v1/sessions/{}/frames", session["id"].as_str().unwrap());
    let mut stalled = connect_stalled(b.addr, &path).await;
    let (mut reading, _) = subscribe(&b, session["id"].as_str().unwrap()).await;
    let reader = tokio::spawn(async move { drain(&mut reading).await });
    send_speech(&mut stream, &s16le(&speech(10.0, 33))).await;
    let (texts, close) = drain(&mut stream).await;
    assert_eq!(close, 1000);
    let (reading_texts, _) = reader.await.unwrap();
    assert!(
        reading_texts == texts,
        "the reading subscriber lost nothing"
    );
    let (stalled_texts, stalled_close) = drain(&mut stalled).await;
    assert_eq!(stalled_close, 1000);
    let (received, dropped) = received_and_dropped(&stalled_texts);
    eprintln!(
        "stalled remote subscriber: {received} messages received, {dropped} dropped, of {}",
        texts.len()
    );
    assert!(
        dropped > 0,
        "the stalled subscriber was told it lost messages"
    );
    assert_eq!(received + dropped, texts.len() as u64);
}
