//! Hostile clients and client-side faults (issue 22), one test each, each
//! while a [`Neighbour`] session streams in real time next to it: the
//! server answers the attack as documented (an `error` code and close
//! code, an HTTP status, or a cut connection), frees what the attacker
//! held (`GET /v1/sessions`, the `/metrics` gauges), and the neighbour
//! gets every frame, byte for byte `gestus synth`'s, with its lateness p99
//! printed (`--nocapture`) and held under a bound generous enough for a
//! loaded CI machine.

use std::time::Duration;

use crate::server_common::*;
use futures_util::{SinkExt, StreamExt};
use gestus::server::settings::ServerParams;
use gestus_core::clock::frames_in;
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::MaybeTlsStream;

/// The bearer token of the tests that set one; the neighbour presents it.
const TOKEN: &str = "t0k";

/// The neighbour's audio: 4 s of speech, cycled.
fn neighbour_audio() -> Vec<f32> {
    speech(4.0, 22)
}

/// Runs `attack` against a server with `params` while a [`Neighbour`]
/// streams; then the neighbour must have noticed nothing and the server
/// must hold nothing of the attacker's.
async fn case(params: ServerParams, attack: impl AsyncFnOnce(&TestServer, &Neighbour)) {
    let server = TestServer::start(params).await;
    let path = format!("/v1/stream?token={TOKEN}");
    let neighbour = Neighbour::start_at(server.addr, &path, neighbour_audio()).await;
    attack(&server, &neighbour).await;
    neighbour.finish().await;
    assert_freed(&server).await;
    server.shutdown().await;
}

/// Waits (polling) until `done` holds; panics after [`PATIENCE`].
async fn until(what: &str, mut done: impl AsyncFnMut() -> bool) {
    let deadline = tokio::time::Instant::now() + PATIENCE;
    while !done().await {
        assert!(tokio::time::Instant::now() < deadline, "never: {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A gauge's value in `/metrics`.
async fn gauge(server: &TestServer, name: &str) -> i64 {
    let (status, body) = server.get("/metrics", "").await;
    assert_eq!(status, 200);
    body.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or_else(|| panic!("no gauge {name} in {body}"))
}

/// No session, no subscriber left once the neighbour has ended.
async fn assert_freed(server: &TestServer) {
    until("every session is gone", async || {
        server.sessions.list().is_empty()
    })
    .await;
    until("every subscriber is gone", async || {
        gauge(server, "gestus_subscribers").await == 0
    })
    .await;
    let auth = format!("Authorization: Bearer {TOKEN}\r\n");
    let (_, body) = server.get("/v1/sessions", &auth).await;
    let v: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["sessions"], json!([]), "GET /v1/sessions is empty again");
}

/// A masked client frame (mask key 0, so the payload reads as sent) with
/// `fin`, `opcode` and `payload`, whose header announces `announced` bytes.
fn raw_frame(fin: bool, opcode: u8, payload: &[u8], announced: u64) -> Vec<u8> {
    let mut f = vec![(u8::from(fin) << 7) | opcode];
    match announced {
        0..=125 => f.push(0x80 | announced as u8),
        126..=0xffff => {
            f.push(0x80 | 126);
            f.extend_from_slice(&(announced as u16).to_be_bytes());
        }
        _ => {
            f.push(0x80 | 127);
            f.extend_from_slice(&announced.to_be_bytes());
        }
    }
    f.extend_from_slice(&[0; 4]);
    f.extend_from_slice(payload);
    f
}

/// Writes raw bytes under the WebSocket, past tungstenite's framing.
async fn write_raw(ws: &mut Ws, bytes: &[u8]) {
    let MaybeTlsStream::Plain(tcp) = ws.get_mut() else {
        panic!("a plain TCP connection")
    };
    tcp.write_all(bytes).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_announcing_a_huge_length_is_too_big() {
    case(ServerParams::default(), async |s, _| {
        for started in [false, true] {
            let mut ws = s.connect("/v1/stream").await;
            if started {
                start(&mut ws, start_s16(16_000, "realtime", 250)).await;
            }
            // 2^62 bytes announced, none sent.
            write_raw(&mut ws, &raw_frame(true, 0x2, &[], 1 << 62)).await;
            assert_eq!(
                error_and_close(&mut ws).await,
                ("too_big".to_string(), 1009),
                "started: {started}"
            );
        }
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fragmented_message_past_the_size_limit_is_too_big() {
    let limit = 64 * 1024;
    let p = ServerParams {
        max_message_bytes: limit,
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let mut ws = s.connect("/v1/stream").await;
        start(&mut ws, start_s16(16_000, "realtime", 250)).await;
        // Fragments of 4 KiB, each under the limit, together just past it.
        let piece = vec![0u8; 4096];
        let pieces = limit / piece.len() + 1;
        let mut bytes = Vec::new();
        for i in 0..pieces {
            let opcode = if i == 0 { 0x2 } else { 0x0 };
            bytes.extend(raw_frame(false, opcode, &piece, piece.len() as u64));
        }
        write_raw(&mut ws, &bytes).await;
        assert_eq!(
            error_and_close(&mut ws).await,
            ("too_big".to_string(), 1009)
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_to_a_session_that_does_not_exist() {
    case(ServerParams::default(), async |s, _| {
        for id in ["nope", "s1-00000000", "%2e%2e", &"x".repeat(4000)] {
            let mut sub = s.connect(&format!("/v1/sessions/{id}/frames")).await;
            assert_eq!(
                error_and_close(&mut sub).await,
                ("unknown_session".to_string(), 4404),
                "{id}"
            );
        }
    })
    .await;
}

/// `start`s with extreme values: each gets its documented code, or is
/// accepted because it is within the documented bounds and then streams
/// to a normal end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn start_messages_with_extreme_values() {
    case(ServerParams::default(), async |s, _| {
        let base = start_s16(16_000, "realtime", 250);
        let with = |key: &str, value: Value| {
            let mut v = base.clone();
            v[key] = value;
            v.to_string()
        };
        let refused = [
            // JSON has no NaN: a number out of f32's range, a string, junk.
            (with("affect", json!([1e300, 0, 0])), "unsupported"),
            (
                r#"{"type":"start","sample_rate":16000,"format":"s16le","affect":[1e400,0,0]}"#
                    .to_string(),
                "bad_json",
            ),
            (with("affect", json!(["NaN", 0, 0])), "bad_message"),
            (with("affect", json!([0, 0])), "bad_message"),
            (with("affect", json!({"a": [[[[]]]]})), "bad_message"),
            (with("lag_ms", json!(10_001)), "unsupported"),
            (with("lag_ms", json!(-1)), "bad_message"),
            (with("lag_ms", json!(u64::MAX)), "unsupported"),
            (with("sample_rate", json!(0)), "unsupported"),
            (with("sample_rate", json!(192_001)), "unsupported"),
            (with("sample_rate", json!(1e12)), "bad_message"),
            (with("channels", json!(0)), "unsupported"),
            (with("channels", json!(65)), "unsupported"),
            (with("channels", json!(70_000)), "bad_message"),
            (with("structure", json!("x".repeat(10_000))), "unsupported"),
            // Past serde_json's recursion limit, in a field it would ignore.
            (
                format!(
                    r#"{{"type":"start","x":{}{}}}"#,
                    "[".repeat(10_000),
                    "]".repeat(10_000)
                ),
                "bad_json",
            ),
        ];
        let mut wrong = Vec::new();
        for (text, code) in refused {
            let mut ws = s.connect("/v1/stream").await;
            ws.send(Message::Text(text.clone().into())).await.unwrap();
            let got = error_and_close(&mut ws).await;
            let close = gestus_close(code);
            if got != (code.to_string(), close) {
                wrong.push(format!(
                    "{}: {got:?}, not ({code}, {close})",
                    &text[..text.len().min(120)]
                ));
            }
        }
        assert!(wrong.is_empty(), "{wrong:#?}");
        // At the bounds: accepted, and a second of audio gives its frames
        // (`asap` with the longest lag, or they would be 10 s in coming).
        for (rate, channels, pace, lag_ms) in [
            (192_000u32, 64u16, "realtime", 250u64),
            (16_000, 1, "asap", 10_000),
        ] {
            let mut ws = s.connect("/v1/stream").await;
            let mut start_message = start_s16(rate, pace, lag_ms);
            start_message["channels"] = json!(channels);
            start(&mut ws, start_message).await;
            let mono = speech(1.0, 5);
            let samples: Vec<f32> = resample_nearest(&mono, rate)
                .into_iter()
                .flat_map(|x| std::iter::repeat_n(x, channels as usize))
                .collect();
            let (mut sink, mut stream) = ws.split();
            let reader = tokio::spawn(async move { drain(&mut stream).await });
            let chunk = (rate as usize / 50) * channels as usize * 2;
            let mut tick = tokio::time::interval(Duration::from_millis(20));
            for c in s16le(&samples).chunks(chunk) {
                tick.tick().await;
                sink.send(Message::Binary(c.to_vec().into())).await.unwrap();
            }
            sink.send(Message::Text(json!({"type":"stop"}).to_string().into()))
                .await
                .unwrap();
            let (texts, close) = reader.await.unwrap();
            assert_eq!(
                close, 1000,
                "{rate} Hz × {channels} channels, lag {lag_ms} ms"
            );
            assert_eq!(frames_of(&texts).len() as u64, frames_in(1.0));
        }
    })
    .await;
}

/// The close code the protocol gives `code` (`proto/stream-v1.md`).
fn gestus_close(code: &str) -> u16 {
    match code {
        "bad_json" => 1007,
        "unsupported" => 1003,
        _ => 1008,
    }
}

/// `x` (16 kHz) at `rate`, by repeating or skipping samples.
fn resample_nearest(x: &[f32], rate: u32) -> Vec<f32> {
    let n = x.len() * rate as usize / 16_000;
    (0..n).map(|i| x[i * 16_000 / rate as usize]).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_tiny_binary_messages() {
    case(ServerParams::default(), async |s, _| {
        // Empty messages carry no audio, so no audio rate limit sees them.
        for size in [0, 2] {
            let mut ws = s.connect("/v1/stream").await;
            start(&mut ws, start_s16(16_000, "realtime", 250)).await;
            let (mut sink, mut stream) = ws.split();
            let reader = tokio::spawn(async move { drain(&mut stream).await });
            let started = std::time::Instant::now();
            let mut sent = 0u64;
            while !reader.is_finished() && started.elapsed() < Duration::from_secs(10) {
                for _ in 0..100 {
                    if sink
                        .feed(Message::Binary(vec![0u8; size].into()))
                        .await
                        .is_err()
                    {
                        break;
                    }
                    sent += 1;
                }
                if sink.flush().await.is_err() {
                    break;
                }
            }
            let (texts, close) = reader.await.unwrap();
            let last: Value = serde_json::from_str(texts.last().unwrap()).unwrap();
            eprintln!("{size}-byte messages: {sent} sent, then {last}");
            assert_eq!(
                (last["code"].as_str(), close),
                (Some("rate_exceeded"), 1008),
                "{size}-byte messages"
            );
        }
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pings_faster_than_any_client_needs() {
    case(ServerParams::default(), async |s, n| {
        let stream = s.connect("/v1/stream").await;
        let sub = s.connect(&format!("/v1/sessions/{}/frames", n.id)).await;
        for (what, mut ws) in [("stream", stream), ("subscriber", sub)] {
            if what == "stream" {
                start(&mut ws, start_s16(16_000, "realtime", 250)).await;
            }
            let (mut sink, mut rx) = ws.split();
            let reader = tokio::spawn(async move { drain(&mut rx).await });
            let started = std::time::Instant::now();
            while !reader.is_finished() && started.elapsed() < Duration::from_secs(10) {
                for _ in 0..100 {
                    if sink
                        .feed(Message::Ping(b"x".to_vec().into()))
                        .await
                        .is_err()
                    {
                        break;
                    }
                }
                if sink.flush().await.is_err() {
                    break;
                }
            }
            let (texts, close) = reader.await.unwrap();
            let last: Value = serde_json::from_str(texts.last().unwrap()).unwrap();
            assert_eq!(
                (last["code"].as_str(), close),
                (Some("rate_exceeded"), 1008),
                "{what}: {last}"
            );
        }
    })
    .await;
}

/// A client that vanishes mid-stream (no close frame; once between
/// messages, once in the middle of one): its session ends, its subscriber
/// gets close 1000.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_vanishes_mid_stream() {
    case(ServerParams::default(), async |s, _| {
        for mid_message in [false, true] {
            let mut ws = s.connect("/v1/stream").await;
            let session = start(&mut ws, start_s16(16_000, "realtime", 250)).await;
            let id = session["id"].as_str().unwrap().to_string();
            let mut sub = s.connect(&format!("/v1/sessions/{id}/frames")).await;
            assert!(matches!(next(&mut sub).await, Seen::Json(v) if v["type"] == "session"));
            for chunk in s16le(&speech(0.5, 9)).chunks(640) {
                send_pcm(&mut ws, chunk.to_vec()).await;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            if mid_message {
                write_raw(&mut ws, &raw_frame(true, 0x2, &[0; 100], 640)).await;
            }
            let MaybeTlsStream::Plain(tcp) = ws.into_inner() else {
                unreachable!()
            };
            drop(tcp);
            until("the vanished client's session ended", async || {
                s.sessions.list().iter().all(|i| i.id != id)
            })
            .await;
            let (_, close) = drain(&mut sub).await;
            assert_eq!(close, 1000, "mid message: {mid_message}");
        }
    })
    .await;
}

/// A subscriber of the neighbour's own session that never reads: it is
/// dropped once a write to it cannot finish within two ping intervals;
/// the neighbour is not slowed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_never_reads() {
    let p = ServerParams {
        ping_interval: Duration::from_millis(500),
        ..ServerParams::default()
    };
    case(p, async |s, n| {
        let path = format!("/v1/sessions/{}/frames", n.id);
        let _stalled = connect_stalled(s.addr, &path).await;
        let live = async || s.sessions.list().iter().any(|i| i.subscribers == 1);
        until("the stalled subscriber is live", live).await;
        until("the stalled subscriber was dropped", async || {
            gauge(s, "gestus_subscribers").await == 0
        })
        .await;
    })
    .await;
}

/// Plain TCP: connects, sends `bytes` a byte every `interval`, then reads
/// what the server says until it closes; the bytes read, or `None` if the
/// server was still holding the connection after `limit`.
async fn trickle(
    addr: std::net::SocketAddr,
    bytes: &[u8],
    interval: Duration,
    limit: Duration,
) -> Option<Vec<u8>> {
    let mut tcp = TcpStream::connect(addr).await.unwrap();
    let work = async {
        for b in bytes {
            if tcp.write_all(&[*b]).await.is_err() {
                break;
            }
            tokio::time::sleep(interval).await;
        }
        let mut out = Vec::new();
        let _ = tcp.read_to_end(&mut out).await;
        out
    };
    tokio::time::timeout(limit, work).await.ok()
}

/// Raises this process's soft limit of open files to at least `needed`
/// (up to the hard limit): an in-process server's connections and the
/// test's own are both this process's.
fn raise_fd_limit(needed: u64) {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: a valid resource and a pointer to an rlimit.
    assert_eq!(
        unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) },
        0
    );
    if limit.rlim_cur < needed {
        limit.rlim_cur = needed.min(limit.rlim_max);
        // SAFETY: as above; a soft limit within the hard one.
        assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &limit) }, 0);
    }
    assert!(
        limit.rlim_cur >= needed,
        "this test needs {needed} open files; the hard limit is {}",
        limit.rlim_max
    );
}

/// 1000 TCP connections that never send a byte: the server closes each
/// once no request head has come within `handshake_timeout`, and the
/// connection gauge is back where it was.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_connections_that_open_and_never_speak() {
    const IDLE: usize = 1000;
    raise_fd_limit(2 * IDLE as u64 + 256);
    let p = ServerParams {
        handshake_timeout: Duration::from_secs(5),
        max_connections_per_ip: None,
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let baseline = gauge(s, "gestus_connections").await;
        let mut idle = Vec::with_capacity(IDLE);
        for _ in 0..IDLE {
            idle.push(TcpStream::connect(s.addr).await.unwrap());
        }
        until("the server counts them all", async || {
            gauge(s, "gestus_connections").await >= baseline + IDLE as i64
        })
        .await;
        let opened = std::time::Instant::now();
        let closed = futures_util::future::join_all(idle.into_iter().map(|mut tcp| async move {
            let mut out = Vec::new();
            tokio::time::timeout(PATIENCE, tcp.read_to_end(&mut out))
                .await
                .map(|_| out.len())
        }))
        .await;
        let held_s = opened.elapsed().as_secs_f64();
        eprintln!("{IDLE} idle connections closed by the server within {held_s:.1} s");
        assert!(
            closed.iter().all(|c| c.is_ok()),
            "every idle connection was closed"
        );
        until("the gauge is back", async || {
            gauge(s, "gestus_connections").await == baseline
        })
        .await;
    })
    .await;
}

/// A client that sends its request head a byte at a time: cut off once
/// the head has not arrived whole within `handshake_timeout`, however
/// steadily it trickles.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_loris_client_is_cut_off() {
    let p = ServerParams {
        handshake_timeout: Duration::from_secs(1),
        ..ServerParams::default()
    };
    case(p, async |s, n| {
        let head = format!(
            "GET /v1/sessions/{}/frames HTTP/1.1\r\nHost: {}\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n\
             Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n",
            n.id, s.addr
        );
        let lorises = (0..20).map(|_| {
            trickle(s.addr, head.as_bytes(), Duration::from_millis(100), Duration::from_secs(8))
        });
        let started = std::time::Instant::now();
        for answer in futures_util::future::join_all(lorises).await {
            let answer = answer.expect("the server still held a slow loris after 8 s");
            let text = String::from_utf8_lossy(&answer);
            assert!(
                !text.starts_with("HTTP/1.1 101"),
                "a slow loris was upgraded: {text}"
            );
        }
        eprintln!("20 slow lorises cut off within {:.1} s", started.elapsed().as_secs_f64());
        assert!(
            started.elapsed() < Duration::from_secs_f64(head.len() as f64 * 0.1),
            "cut off before their heads were whole"
        );
    })
    .await;
}

/// Past `max_connections_per_ip` a connection gets HTTP 429 and
/// `too_many_connections`; once one closes, the next is let in.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_past_the_per_address_limit_get_429() {
    let limit = 8;
    let p = ServerParams {
        max_connections_per_ip: Some(limit),
        ..ServerParams::default()
    };
    case(p, async |s, n| {
        let path = format!("/v1/sessions/{}/frames", n.id);
        // The neighbour holds one.
        let mut subs = Vec::new();
        for _ in 1..limit {
            let mut sub = s.connect(&path).await;
            assert!(matches!(next(&mut sub).await, Seen::Json(v) if v["type"] == "session"));
            subs.push(tokio::spawn(async move { drain(&mut sub).await }));
        }
        for _ in 0..20 {
            match tokio_tungstenite::connect_async(s.url(&path)).await {
                Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
                    assert_eq!(r.status(), 429);
                    let body = r.body().as_deref().unwrap_or_default();
                    let v = validated(std::str::from_utf8(body).unwrap());
                    assert_eq!(v["code"], "too_many_connections");
                }
                other => panic!("expected HTTP 429, got {other:?}"),
            }
        }
        assert_eq!(s.get("/healthz", "").await.0, 429, "plain HTTP too");
        // One subscriber leaves: its slot is free again.
        subs.pop().unwrap().abort();
        until("a slot is free", async || {
            tokio_tungstenite::connect_async(s.url(&path)).await.is_ok()
        })
        .await;
        for sub in subs {
            sub.abort();
        }
    })
    .await;
}

/// Thousands of subscribers to one session: the first `max_subscribers`
/// get its messages, every later one `too_many_subscribers` (close 1013);
/// once they leave, the session takes subscribers again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thousands_of_subscribers_to_one_session() {
    const ATTEMPTS: usize = 2000;
    const MAX: usize = 50;
    raise_fd_limit(2 * 2 * 128 + 2 * MAX as u64 + 256);
    let p = ServerParams {
        max_subscribers: MAX,
        max_connections_per_ip: None,
        ..ServerParams::default()
    };
    case(p, async |s, n| {
        let path = format!("/v1/sessions/{}/frames", n.id);
        let mut admitted = Vec::new();
        let mut refused = 0;
        for batch in 0..ATTEMPTS / 100 {
            let attempts = (0..100).map(|_| async {
                let mut sub = s.connect(&path).await;
                match next(&mut sub).await {
                    Seen::Json(v) if v["type"] == "session" => Ok(sub),
                    Seen::Json(v) if v["type"] == "error" => {
                        let close = next(&mut sub).await;
                        Err((v["code"].as_str().unwrap().to_string(), close))
                    }
                    other => panic!("expected session or error, got {other:?}"),
                }
            });
            for attempt in futures_util::future::join_all(attempts).await {
                match attempt {
                    Ok(mut sub) => {
                        admitted.push(tokio::spawn(async move { drain(&mut sub).await }))
                    }
                    Err(e) => {
                        assert_eq!(
                            e,
                            ("too_many_subscribers".to_string(), Seen::Close(1013)),
                            "batch {batch}"
                        );
                        refused += 1;
                    }
                }
            }
        }
        assert_eq!((admitted.len(), refused), (MAX, ATTEMPTS - MAX));
        for sub in admitted {
            sub.abort();
        }
        let subscribers = async || {
            s.sessions
                .list()
                .iter()
                .map(|i| i.subscribers)
                .sum::<usize>()
        };
        until("they are gone", async || subscribers().await == 0).await;
        let mut again = s.connect(&path).await;
        assert!(matches!(next(&mut again).await, Seen::Json(v) if v["type"] == "session"));
    })
    .await;
}

/// `max_sessions_per_token`: a stream past it with the same token gets
/// `too_many_sessions` (close 1013) while the token's other streams go
/// on; once one ends, the next is let in.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_past_the_per_token_limit() {
    let p = ServerParams {
        token: Some(TOKEN.to_string()),
        max_sessions_per_token: Some(2),
        ..ServerParams::default()
    };
    case(p, async |s, _| {
        let path = format!("/v1/stream?token={TOKEN}");
        // The neighbour holds one.
        let mut second = s.connect(&path).await;
        start(&mut second, start_s16(16_000, "realtime", 250)).await;
        for _ in 0..10 {
            let mut past = s.connect(&path).await;
            assert_eq!(
                error_and_close(&mut past).await,
                ("too_many_sessions".to_string(), 1013)
            );
        }
        send_json(&mut second, json!({"type":"stop"})).await;
        assert_eq!(drain(&mut second).await.1, 1000);
        until("the token has a stream free", async || {
            let mut ws = s.connect(&path).await;
            send_json(&mut ws, start_s16(16_000, "realtime", 250)).await;
            matches!(next(&mut ws).await, Seen::Json(v) if v["type"] == "session")
        })
        .await;
    })
    .await;
}
