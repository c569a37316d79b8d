//! The server's timeouts, each its own test with small limits: no `start`
//! within `handshake_timeout`, no message within `idle_timeout`, no pong
//! within two `ping_interval`s (a stream client and a subscriber that stop
//! reading, so that their WebSocket library answers no ping), and a
//! stream client or subscriber whose socket takes nothing more. Each gets the documented
//! `error` (`timeout`, close 1008), or is dropped, while another session
//! that streams all along, and answers pings, loses nothing. Nothing here
//! asserts how long anything took.

use std::time::Duration;

use crate::server_common::*;
use futures_util::StreamExt;
use gestus::server::settings::ServerParams;
use gestus_core::clock::frames_in;
use serde_json::json;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::Message;

/// 20 ms of 16 kHz s16le.
const CHUNK_BYTES: usize = 640;

/// A session that streams speech in 20 ms chunks at real time, reading
/// (and so answering pings) all along, from [`Streamer::begin`] to
/// [`Streamer::finish`].
struct Streamer {
    id: String,
    done: watch::Sender<bool>,
    task: JoinHandle<(Vec<String>, u16, usize)>,
}

impl Streamer {
    async fn begin(server: &TestServer) -> Streamer {
        let mut ws = server.connect("/v1/stream").await;
        let session = start(&mut ws, start_s16(16_000, "asap", 250)).await;
        let audio = s16le(&speech(4.0, 21));
        let (done, mut finish) = watch::channel(false);
        let task = tokio::spawn(async move {
            let mut texts = Vec::new();
            let mut sent_bytes = 0;
            let mut chunks = audio.chunks(CHUNK_BYTES).cycle();
            let mut tick = tokio::time::interval(Duration::from_millis(20));
            let mut stopped = false;
            loop {
                tokio::select! {
                    m = ws.next() => match m {
                        Some(Ok(Message::Text(t))) => {
                            validated(&t);
                            texts.push(t.to_string());
                        }
                        Some(Ok(Message::Close(c))) => {
                            return (texts, c.map_or(1005, |c| c.code.into()), sent_bytes)
                        }
                        Some(Ok(_)) => {}
                        Some(Err(_)) | None => return (texts, 1006, sent_bytes),
                    },
                    _ = tick.tick(), if !stopped => {
                        let chunk = chunks.next().unwrap();
                        send_pcm(&mut ws, chunk.to_vec()).await;
                        sent_bytes += chunk.len();
                    }
                    _ = finish.changed(), if !stopped => {
                        send_json(&mut ws, json!({"type":"stop"})).await;
                        stopped = true;
                    }
                }
            }
        });
        Streamer {
            id: session["id"].as_str().unwrap().to_string(),
            done,
            task,
        }
    }

    /// Stops streaming: every frame of the audio sent arrived, then `end`
    /// and close 1000.
    async fn finish(self) {
        self.done.send(true).unwrap();
        let (texts, close, sent_bytes) = self.task.await.unwrap();
        assert_eq!(close, 1000, "the streaming session ended normally");
        let seconds = (sent_bytes / 2) as f64 / 16_000.0;
        assert_eq!(
            frames_of(&texts).len() as u64,
            frames_in(seconds),
            "the streaming session lost nothing ({seconds} s sent)"
        );
    }
}

/// Runs `bad` against a server with `params` while a [`Streamer`] streams.
async fn case(params: ServerParams, bad: impl AsyncFnOnce(&TestServer, &Streamer)) {
    let server = TestServer::start(params).await;
    let streamer = Streamer::begin(&server).await;
    bad(&server, &streamer).await;
    streamer.finish().await;
    server.shutdown().await;
}

/// The message of the first `error` (skipping other messages), which must be
/// a `timeout` followed by close 1008.
async fn timeout_message(ws: &mut Ws) -> String {
    loop {
        match next(ws).await {
            Seen::Json(v) if v["type"] == "error" => {
                let close = match next(ws).await {
                    Seen::Close(c) => c,
                    other => panic!("expected a close after the error, got {other:?}"),
                };
                assert_eq!((v["code"].as_str(), close), (Some("timeout"), 1008));
                return v["message"].as_str().unwrap().to_string();
            }
            Seen::Json(_) => {}
            other => panic!("expected an error, got {other:?}"),
        }
    }
}

/// Waits (polling) until `done` holds; panics after [`PATIENCE`].
async fn until(what: &str, done: impl Fn() -> bool) {
    let deadline = tokio::time::Instant::now() + PATIENCE;
    while !done() {
        assert!(tokio::time::Instant::now() < deadline, "never: {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn subscribers(server: &TestServer, id: &str) -> usize {
    let list = server.sessions.list();
    list.iter().find(|s| s.id == id).unwrap().subscribers
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_start_within_the_handshake_timeout() {
    let p = ServerParams {
        handshake_timeout: Duration::from_millis(500),
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let mut ws = s.connect("/v1/stream").await;
        let message = timeout_message(&mut ws).await;
        assert!(message.starts_with("no `start` within"), "{message}");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_message_within_the_idle_timeout() {
    let p = ServerParams {
        idle_timeout: Duration::from_millis(500),
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let mut ws = s.connect("/v1/stream").await;
        start(&mut ws, start_s16(16_000, "asap", 250)).await;
        send_pcm(&mut ws, s16le(&speech(0.5, 3))).await;
        // Reading all along (so pings are answered), sending nothing more.
        let message = timeout_message(&mut ws).await;
        assert!(message.starts_with("no message for"), "{message}");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_client_that_answers_no_ping() {
    let p = ServerParams {
        ping_interval: Duration::from_millis(250),
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let mut ws = s.connect("/v1/stream").await;
        let session = start(&mut ws, start_s16(16_000, "asap", 250)).await;
        let id = session["id"].as_str().unwrap();
        // Not reading: the client's WebSocket library answers no ping.
        until("the silent session timed out", || {
            s.sessions.list().iter().all(|i| i.id != id)
        })
        .await;
        let message = timeout_message(&mut ws).await;
        assert_eq!(message, "no pong within two ping intervals");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_answers_no_ping() {
    let p = ServerParams {
        ping_interval: Duration::from_millis(250),
        ..ServerParams::default()
    };
    case(p, async |s, streamer| {
        let path = format!("/v1/sessions/{}/frames", streamer.id);
        let mut sub = s.connect(&path).await;
        assert!(matches!(next(&mut sub).await, Seen::Json(v) if v["type"] == "session"));
        // Not reading from here on: frames pile up in its socket (tens of
        // kilobytes a second, less than it holds) and no ping is answered.
        until("the subscriber timed out", || {
            subscribers(s, &streamer.id) == 0
        })
        .await;
        let message = timeout_message(&mut sub).await;
        assert_eq!(message, "no pong within two ping intervals");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_whose_socket_takes_nothing_more_is_dropped() {
    use futures_util::SinkExt;

    let p = ServerParams {
        ping_interval: Duration::from_millis(250),
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        // A fast (asap) session, so that the stalled subscriber's socket is
        // full long before its first ping is due.
        let mut ws = s.connect("/v1/stream").await;
        let session = start(&mut ws, start_s16(16_000, "asap", 250)).await;
        let id = session["id"].as_str().unwrap();
        let mut stalled = connect_stalled(s.addr, &format!("/v1/sessions/{id}/frames")).await;
        until("the stalled subscriber is live", || subscribers(s, id) == 1).await;
        let (mut pcm, mut messages) = ws.split();
        let client = tokio::spawn(async move { drain(&mut messages).await });
        let seconds = 20.0;
        for chunk in s16le(&speech(seconds, 8)).chunks(3200) {
            pcm.send(Message::Binary(chunk.to_vec().into()))
                .await
                .unwrap();
        }
        // The server's writes to it cannot finish: no ping can be sent, no
        // error told; it is dropped.
        until("the stalled subscriber was dropped", || {
            subscribers(s, id) == 0
        })
        .await;
        pcm.send(Message::Text(json!({"type":"stop"}).to_string().into()))
            .await
            .unwrap();
        let (texts, close) = client.await.unwrap();
        assert_eq!(close, 1000);
        assert_eq!(frames_of(&texts).len() as u64, frames_in(seconds));
        let (stalled_texts, stalled_close) = drain(&mut stalled).await;
        assert_eq!(stalled_close, 1006, "dropped without a close frame");
        assert!(!stalled_texts
            .iter()
            .any(|t| t.starts_with(r#"{"type":"end""#)));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_client_whose_socket_takes_nothing_more_is_dropped() {
    use futures_util::SinkExt;

    let p = ServerParams {
        ping_interval: Duration::from_millis(250),
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let live = |id: &str| s.sessions.list().iter().any(|x| x.id == id);
        let mut stalled = connect_stalled(s.addr, "/v1/stream").await;
        let session = start(&mut stalled, start_s16(16_000, "asap", 250)).await;
        let id = session["id"].as_str().unwrap().to_string();
        // asap output fills its socket at once; the client reads none of it.
        for chunk in s16le(&speech(20.0, 8)).chunks(3200) {
            let sent = stalled.send(Message::Binary(chunk.to_vec().into())).await;
            if sent.is_err() || !live(&id) {
                break;
            }
        }
        until("the stalled client's session was dropped", || !live(&id)).await;
    })
    .await;
}
