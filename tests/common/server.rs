//! A gestus server on a free port and WebSocket clients for it, shared by
//! the server tests. Every message the server sends is validated against
//! its schema in `proto/stream-v1/server/`.
#![allow(dead_code)]

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use futures_util::{SinkExt, Stream, StreamExt};
use gestus::config::ServerParams;
use gestus::corpus::speech::{synthesise, Voice};
use gestus::model::Model;
use gestus::server::{Server, Sessions};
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
