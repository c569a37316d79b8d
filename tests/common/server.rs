//! A gestus server on a free port and WebSocket clients for it, shared by
//! the server tests. Every message the server sends is validated against
//! its schema in `proto/stream-v1/server/`.
#![allow(dead_code)]

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use futures_util::{SinkExt, Stream, StreamExt};
use gestus::server::session::Sessions;
use gestus::server::settings::ServerParams;
use gestus::server::Server;
use gestus_core::model::Model;
use gestus_train::corpus::speech::{synthesise, Voice};
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

pub type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Longest wait for any one message in a test.
pub const PATIENCE: Duration = Duration::from_secs(60);

pub fn model() -> Arc<Model> {
    static MODEL: OnceLock<Arc<Model>> = OnceLock::new();
    MODEL
        .get_or_init(|| Arc::new(Model::default_model().unwrap()))
        .clone()
}

/// The server schemas by message type.
pub fn schemas() -> &'static HashMap<String, jsonschema::Validator> {
    static SCHEMAS: OnceLock<HashMap<String, jsonschema::Validator>> = OnceLock::new();
    SCHEMAS.get_or_init(|| {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/proto/stream-v1/server");
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let path = e.unwrap().path();
                let name = path.file_name().unwrap().to_str().unwrap();
                let kind = name.strip_suffix(".schema.json").unwrap().to_string();
                let schema: Value =
                    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
                (kind, jsonschema::validator_for(&schema).unwrap())
            })
            .collect()
    })
}

/// Parses a server message and checks it against the schema its `type` names.
pub fn validated(text: &str) -> Value {
    let v: Value = serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"));
    let kind = v["type"]
        .as_str()
        .unwrap_or_else(|| panic!("no type: {text}"));
    let schema = schemas()
        .get(kind)
        .unwrap_or_else(|| panic!("no schema for {kind}"));
    if let Err(e) = schema.validate(&v) {
        panic!("{kind} does not match its schema: {e}\n{text}");
    }
    v
}

pub struct TestServer {
    pub addr: SocketAddr,
    pub sessions: Arc<Sessions>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl TestServer {
    /// A server with `params` on 127.0.0.1, port 0.
    pub async fn start(params: ServerParams) -> TestServer {
        Self::start_with(Server::new(params, model()).unwrap()).await
    }

    pub async fn start_with(server: Server) -> TestServer {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let sessions = server.sessions().clone();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            server
                .run(listener, async {
                    let _ = stopped.await;
                })
                .await
                .unwrap()
        });
        TestServer {
            addr,
            sessions,
            stop: Some(stop),
            task,
        }
    }

    /// Signals shutdown and waits for `run` to return.
    pub async fn shutdown(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        (&mut self.task).await.unwrap();
    }

    pub fn url(&self, path: &str) -> String {
        url(self.addr, path)
    }

    pub async fn connect(&self, path: &str) -> Ws {
        connect(self.addr, path).await
    }

    /// A plain HTTP GET: (status, body).
    pub async fn get(&self, path: &str, headers: &str) -> (u16, String) {
        self.request("GET", path, headers).await
    }

    /// A plain HTTP request with no body and `headers` (each ending in
    /// `\r\n`): (status, body).
    pub async fn request(&self, method: &str, path: &str, headers: &str) -> (u16, String) {
        request_to(self.addr, method, path, headers).await
    }
}

/// A plain HTTP request to the server at `addr` (e.g. a `gestus serve`
/// child's) with no body and `headers` (each ending in `\r\n`): (status,
/// body).
pub async fn request_to(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &str,
) -> (u16, String) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\n{headers}Content-Length: 0\r\nConnection: close\r\n\r\n"
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).await.unwrap();
    let status = out[9..12].parse().unwrap();
    let body = out.split_once("\r\n\r\n").map(|(_, b)| b).unwrap_or("");
    (status, body.to_string())
}

/// The address a `gestus serve` child (stderr piped) says it listens on in
/// its first line, and the rest of its stderr.
pub fn listening(
    child: &mut std::process::Child,
) -> (
    String,
    std::io::Lines<std::io::BufReader<std::process::ChildStderr>>,
) {
    use std::io::BufRead;
    let stderr = child.stderr.take().expect("the child's stderr is piped");
    let mut lines = std::io::BufReader::new(stderr).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = first
        .strip_prefix("gestus: listening on ")
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("{first}"))
        .to_string();
    (addr, lines)
}

pub fn url(addr: SocketAddr, path: &str) -> String {
    format!("ws://{addr}{path}")
}

pub async fn connect(addr: SocketAddr, path: &str) -> Ws {
    tokio_tungstenite::connect_async(url(addr, path))
        .await
        .unwrap_or_else(|e| panic!("connect {path}: {e}"))
        .0
}

/// A client of `path` that will never read, with a tiny receive buffer and
/// segment size so that the server's writes to it back up at once (on
/// loopback, a full-size segment would let the server's send buffer grow
/// to megabytes).
pub async fn connect_stalled(addr: SocketAddr, path: &str) -> Ws {
    use std::os::fd::AsRawFd;
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(1024).unwrap();
    let mss: libc::c_int = 536;
    // SAFETY: a valid socket and a c_int option of its size.
    let set = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::IPPROTO_TCP,
            libc::TCP_MAXSEG,
            (&mss as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(set, 0, "TCP_MAXSEG: {}", std::io::Error::last_os_error());
    let stream = socket.connect(addr).await.unwrap();
    tokio_tungstenite::client_async(url(addr, path), MaybeTlsStream::Plain(stream))
        .await
        .unwrap_or_else(|e| panic!("connect {path}: {e}"))
        .0
}

/// A server on a runtime of its own, dropped as soon as `run` returns (as
/// in `gestus serve`): a connection that `run` did not wait for is cut off
/// then, without its close frame.
pub struct ServeThread {
    pub addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    gone: tokio::sync::oneshot::Receiver<()>,
}

impl ServeThread {
    pub fn start(params: ServerParams) -> ServeThread {
        let server = Server::new(params, model()).unwrap();
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let addr = listener.local_addr().unwrap();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let (gone_tx, gone) = tokio::sync::oneshot::channel();
        std::thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            runtime.block_on(async {
                let listener = tokio::net::TcpListener::from_std(listener).unwrap();
                let shutdown = async {
                    let _ = stopped.await;
                };
                server.run(listener, shutdown).await.unwrap();
            });
            // Cancels every task still running.
            drop(runtime);
            let _ = gone_tx.send(());
        });
        ServeThread {
            addr,
            stop: Some(stop),
            gone,
        }
    }

    /// Signals shutdown and waits until `run` has returned and its runtime
    /// is gone (panics if that takes longer than [`PATIENCE`]); the time it
    /// took.
    pub async fn shutdown(mut self) -> Duration {
        let started = std::time::Instant::now();
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        tokio::time::timeout(PATIENCE, self.gone)
            .await
            .expect("run did not return")
            .expect("the server thread panicked");
        started.elapsed()
    }
}

/// What a client saw next.
#[derive(Debug, PartialEq)]
pub enum Seen {
    Json(Value),
    Close(u16),
    Gone,
}

/// The next text message (validated) or close; pings are skipped.
pub async fn next(ws: &mut Ws) -> Seen {
    loop {
        let m = tokio::time::timeout(PATIENCE, ws.next())
            .await
            .expect("the server went quiet");
        match m {
            Some(Ok(Message::Text(t))) => return Seen::Json(validated(&t)),
            Some(Ok(Message::Close(c))) => return Seen::Close(c.map_or(1005, |c| c.code.into())),
            Some(Ok(Message::Binary(b))) => {
                panic!("unexpected binary message of {} bytes", b.len())
            }
            Some(Ok(_)) => {}
            Some(Err(_)) | None => return Seen::Gone,
        }
    }
}

/// What a subscriber that fell behind got (`texts`, its `session` message
/// first): the session's messages it received, and those it was told it
/// lost (the `dropped` notices' sum).
pub fn received_and_dropped(texts: &[String]) -> (u64, u64) {
    let dropped = texts
        .iter()
        .filter_map(|t| {
            let v: Value = serde_json::from_str(t).unwrap();
            (v["type"] == "dropped").then(|| v["messages"].as_u64().unwrap())
        })
        .sum();
    let received = texts
        .iter()
        .filter(|t| {
            !t.starts_with(r#"{"type":"dropped""#) && !t.starts_with(r#"{"type":"session""#)
        })
        .count() as u64;
    (received, dropped)
}

/// The `frame` messages among `texts`, in order.
pub fn frames_of(texts: &[String]) -> Vec<String> {
    texts
        .iter()
        .filter(|t| t.starts_with(r#"{"type":"frame""#))
        .cloned()
        .collect()
}

/// The next message as raw text (validated too), for byte-exact comparisons.
pub async fn next_text<S>(ws: &mut S) -> Option<String>
where
    S: Stream<Item = Result<Message, WsError>> + Unpin,
{
    loop {
        let m = tokio::time::timeout(PATIENCE, ws.next())
            .await
            .expect("the server went quiet");
        match m {
            Some(Ok(Message::Text(t))) => {
                validated(&t);
                return Some(t.to_string());
            }
            Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
            Some(Ok(_)) => {}
        }
    }
}

/// Reads until the close: the texts received and the close code (1006: the
/// connection ended without a close frame).
pub async fn drain<S>(ws: &mut S) -> (Vec<String>, u16)
where
    S: Stream<Item = Result<Message, WsError>> + Unpin,
{
    let mut texts = Vec::new();
    loop {
        let m = tokio::time::timeout(PATIENCE, ws.next())
            .await
            .expect("the server went quiet");
        match m {
            Some(Ok(Message::Text(t))) => {
                validated(&t);
                texts.push(t.to_string());
            }
            Some(Ok(Message::Close(c))) => return (texts, c.map_or(1005, |c| c.code.into())),
            Some(Ok(_)) => {}
            Some(Err(_)) | None => return (texts, 1006),
        }
    }
}

pub async fn send_json(ws: &mut Ws, v: Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

pub async fn send_pcm(ws: &mut Ws, bytes: Vec<u8>) {
    ws.send(Message::Binary(bytes.into())).await.unwrap();
}

/// Sends `start` and returns the `session` message.
pub async fn start(ws: &mut Ws, start: Value) -> Value {
    send_json(ws, start).await;
    match next(ws).await {
        Seen::Json(v) if v["type"] == "session" => v,
        other => panic!("expected session, got {other:?}"),
    }
}

/// `start` for 16-bit mono at `rate` with `pace`.
pub fn start_s16(rate: u32, pace: &str, lag_ms: u64) -> Value {
    serde_json::json!({"type":"start","sample_rate":rate,"format":"s16le","channels":1,"pace":pace,"lag_ms":lag_ms})
}

/// `f32` samples as the WAV writer stores them, then as s16le bytes.
pub fn s16le(samples: &[f32]) -> Vec<u8> {
    samples
        .iter()
        .flat_map(|&s| ((s.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes())
        .collect()
}

/// The error a client got: (code, close code).
pub async fn error_and_close(ws: &mut Ws) -> (String, u16) {
    let (code, _, close) = error_message_and_close(ws).await;
    (code, close)
}

/// The next message is an `error` and then the close: its code, its
/// message and the close code.
pub async fn error_message_and_close(ws: &mut Ws) -> (String, String, u16) {
    let (code, message) = match next(ws).await {
        Seen::Json(v) if v["type"] == "error" => (
            v["code"].as_str().unwrap().to_string(),
            v["message"].as_str().unwrap().to_string(),
        ),
        other => panic!("expected an error, got {other:?}"),
    };
    match next(ws).await {
        Seen::Close(c) => (code, message, c),
        other => panic!("expected a close after the error, got {other:?}"),
    }
}

/// A client request to `url` with extra headers.
pub fn request(
    url: &str,
    headers: &[(&'static str, &str)],
) -> tokio_tungstenite::tungstenite::handshake::client::Request {
    let mut req = url.into_client_request().unwrap();
    for (k, v) in headers {
        req.headers_mut().insert(*k, v.parse().unwrap());
    }
    req
}

/// `seconds` of the default voice's synthetic speech (16 kHz).
pub fn speech(seconds: f64, seed: u64) -> Vec<f32> {
    synthesise(seconds, &Voice::default(), &[], seed).samples
}

/// 20 ms of 16 kHz s16le: the chunk a [`Neighbour`] sends every 20 ms.
const NEIGHBOUR_CHUNK_BYTES: usize = 640;

/// A well-behaved `realtime` session that streams next to an attack or a
/// fault, from [`Neighbour::start`] to [`Neighbour::finish`], and checks
/// that it did not notice: every frame arrived, the same as `gestus synth`
/// makes of the audio sent, each within a bound of when it was due.
///
/// It sends its audio (16 kHz mono, cycled for as long as it runs) in
/// 20 ms chunks at real time and reads all along, so it answers pings.
pub struct Neighbour {
    /// The session's id (for subscribers, `GET /v1/sessions`).
    pub id: String,
    latency_s: f64,
    started: tokio::time::Instant,
    done: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<NeighbourRun>,
}

/// What the neighbour's task saw.
struct NeighbourRun {
    /// Each frame's text and arrival, seconds after the first chunk was sent.
    frames: Vec<(String, f64)>,
    close: u16,
    sent: Vec<f32>,
}

/// How the neighbour fared.
#[derive(Debug)]
pub struct NeighbourReport {
    pub frames: usize,
    /// How late frames arrived after `T0 + t_k + latency_ms` (T0: the first
    /// chunk sent; the server's T0, its arrival, can only be later), ms.
    pub lateness_p50_ms: f64,
    pub lateness_p99_ms: f64,
    pub lateness_max_ms: f64,
}

/// The p99 lateness a neighbour must stay under: generous, as a loaded
/// 2-core CI machine runs many tests at once; a starved neighbour is
/// seconds late.
pub const NEIGHBOUR_P99_BOUND_MS: f64 = 1000.0;

/// The neighbour streams at least this long, however soon the attack is
/// over: long enough to have frames to be late.
const NEIGHBOUR_MIN: Duration = Duration::from_secs(2);

impl Neighbour {
    /// Opens the session on the server at `addr` and starts streaming
    /// `samples` (16 kHz mono, cycled).
    pub async fn start(addr: SocketAddr, samples: Vec<f32>) -> Neighbour {
        Self::start_at(addr, "/v1/stream", samples).await
    }

    /// As [`Neighbour::start`], connecting to `path` (e.g. with `?token=…`).
    pub async fn start_at(addr: SocketAddr, path: &str, samples: Vec<f32>) -> Neighbour {
        let mut ws = connect(addr, path).await;
        let session = start(&mut ws, start_s16(16_000, "realtime", 250)).await;
        let latency_s = session["latency_ms"].as_f64().unwrap() / 1000.0;
        let (done, mut finish) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(async move {
            let bytes = s16le(&samples);
            let mut chunks = bytes.chunks(NEIGHBOUR_CHUNK_BYTES).cycle();
            let mut frames = Vec::new();
            let mut sent_bytes = Vec::new();
            let period = Duration::from_millis(20);
            let mut tick = tokio::time::interval(period);
            let mut t0: Option<tokio::time::Instant> = None;
            let mut stopped = false;
            loop {
                tokio::select! {
                    biased;
                    m = ws.next() => match m {
                        Some(Ok(Message::Text(t))) => {
                            let arrived = t0.map_or(0.0, |t0| t0.elapsed().as_secs_f64());
                            let v = validated(&t);
                            assert_ne!(v["type"], "error", "the neighbour got {t}");
                            assert_ne!(v["type"], "dropped", "the neighbour got {t}");
                            if v["type"] == "frame" {
                                frames.push((t.to_string(), arrived));
                            }
                        }
                        Some(Ok(Message::Close(c))) => {
                            let close = c.map_or(1005, |c| c.code.into());
                            let sent = sent_bytes
                                .chunks(2)
                                .map(|b: &[u8]| i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0)
                                .collect();
                            return NeighbourRun { frames, close, sent };
                        }
                        Some(Ok(_)) => {}
                        Some(Err(e)) => panic!("the neighbour's connection broke: {e}"),
                        None => panic!("the neighbour's connection ended without a close"),
                    },
                    _ = finish.changed(), if !stopped => {
                        send_json(&mut ws, serde_json::json!({"type":"stop"})).await;
                        stopped = true;
                    }
                    _ = tick.tick(), if !stopped => {
                        let chunk = chunks.next().unwrap();
                        send_pcm(&mut ws, chunk.to_vec()).await;
                        // The clock starts once the first chunk has left.
                        t0.get_or_insert_with(tokio::time::Instant::now);
                        sent_bytes.extend_from_slice(chunk);
                    }
                }
            }
        });
        Neighbour {
            id: session["id"].as_str().unwrap().to_string(),
            latency_s,
            started: tokio::time::Instant::now(),
            done,
            task,
        }
    }

    /// Stops streaming (once it has streamed for at least two seconds) and
    /// reads to the close: asserts the session ended
    /// normally with every frame of the audio sent, byte for byte the frames
    /// `gestus synth` makes of it, and p99 lateness under
    /// [`NEIGHBOUR_P99_BOUND_MS`]; prints the lateness.
    pub async fn finish(self) -> NeighbourReport {
        tokio::time::sleep_until(self.started + NEIGHBOUR_MIN).await;
        self.done.send(true).unwrap();
        let run = tokio::time::timeout(PATIENCE, self.task)
            .await
            .expect("the neighbour never ended")
            .unwrap();
        assert_eq!(run.close, 1000, "the neighbour's session ended normally");
        let sent = run.sent;
        let expected = tokio::task::spawn_blocking(move || {
            let dir = tempfile::tempdir().unwrap();
            let wav = dir.path().join("neighbour.wav");
            gestus_core::audio::wav::write_mono_i16(&wav, 16_000, &sent).unwrap();
            crate::common::synth_frames(&wav, 250)
        })
        .await
        .unwrap();
        let texts: Vec<&String> = run.frames.iter().map(|(t, _)| t).collect();
        assert_eq!(
            texts.len(),
            expected.len(),
            "the neighbour got every frame of its audio"
        );
        assert!(
            texts.iter().zip(&expected).all(|(a, b)| *a == b),
            "the neighbour's frames are gestus synth's"
        );
        let mut lateness_ms: Vec<f64> = run
            .frames
            .iter()
            .map(|(t, arrived)| {
                let v: Value = serde_json::from_str(t).unwrap();
                let due =
                    gestus_core::clock::frame_centre_s(v["seq"].as_u64().unwrap()) + self.latency_s;
                ((arrived - due) * 1e3).max(0.0)
            })
            .collect();
        lateness_ms.sort_by(f64::total_cmp);
        let p = |q| gestus_train::eval::stats::percentile(&lateness_ms, q);
        let report = NeighbourReport {
            frames: lateness_ms.len(),
            lateness_p50_ms: p(50.0),
            lateness_p99_ms: p(99.0),
            lateness_max_ms: lateness_ms.last().copied().unwrap_or(0.0),
        };
        eprintln!(
            "{}: neighbour got all {} frames; lateness p50 = {:.1} ms, p99 = {:.1} ms, max = {:.1} ms",
            std::thread::current().name().unwrap_or("?"),
            report.frames,
            report.lateness_p50_ms,
            report.lateness_p99_ms,
            report.lateness_max_ms
        );
        assert!(
            report.lateness_p99_ms < NEIGHBOUR_P99_BOUND_MS,
            "the neighbour's frames were late: {report:?}"
        );
        report
    }
}
