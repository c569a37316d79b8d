//! Bad input to the server, each case its own test: the documented error
//! code and close code (or HTTP status before any WebSocket), and a
//! session streaming at the same time on the same server is unharmed.
//! (The timeouts are in `server_timeouts`.)

use crate::server_common::*;
use futures_util::SinkExt;
use gestus::server::settings::ServerParams;
use gestus_core::clock::frames_in;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::{Error as WsError, Message};

const TOKEN: &str = "s3cret-token";

fn params() -> ServerParams {
    ServerParams {
        max_message_bytes: 64 * 1024,
        ..ServerParams::default()
    }
}

/// A session that streams half its audio before the bad case and the rest
/// after, and must get every frame.
struct Witness {
    ws: Ws,
    rest: Vec<u8>,
    seconds: f64,
}

impl Witness {
    async fn begin(server: &TestServer, path: &str) -> Witness {
        let seconds = 3.0;
        let bytes = s16le(&speech(seconds, 21));
        let mut ws = server.connect(path).await;
        start(&mut ws, start_s16(16_000, "asap", 250)).await;
        let (first, rest) = bytes.split_at(bytes.len() / 2);
        for chunk in first.chunks(8000) {
            send_pcm(&mut ws, chunk.to_vec()).await;
        }
        Witness {
            ws,
            rest: rest.to_vec(),
            seconds,
        }
    }

    async fn complete(mut self) {
        for chunk in self.rest.chunks(8000) {
            send_pcm(&mut self.ws, chunk.to_vec()).await;
        }
        send_json(&mut self.ws, json!({"type":"stop"})).await;
        let (texts, close) = drain(&mut self.ws).await;
        assert_eq!(close, 1000);
        let frames = texts
            .iter()
            .filter(|t| t.starts_with(r#"{"type":"frame""#))
            .count() as u64;
        assert_eq!(
            frames,
            frames_in(self.seconds),
            "the other session lost nothing"
        );
    }
}

/// Runs `bad` against a fresh server while a witness session streams.
async fn case(params: ServerParams, bad: impl AsyncFnOnce(&TestServer)) {
    let server = TestServer::start(params).await;
    let witness = Witness::begin(&server, "/v1/stream").await;
    bad(&server).await;
    witness.complete().await;
    server.shutdown().await;
}

async fn opened(server: &TestServer) -> Ws {
    server.connect("/v1/stream").await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_json() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        ws.send(Message::Text("{\"type\": \"start\", ".into()))
            .await
            .unwrap();
        assert_eq!(error_and_close(&mut ws).await, ("bad_json".into(), 1007));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pcm_before_start() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        send_pcm(&mut ws, vec![0; 640]).await;
        assert_eq!(error_and_close(&mut ws).await, ("not_started".into(), 1008));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_sample_format() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        send_json(
            &mut ws,
            json!({"type":"start","sample_rate":16000,"format":"mp3"}),
        )
        .await;
        assert_eq!(error_and_close(&mut ws).await, ("unsupported".into(), 1003));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_skeleton_profile() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        send_json(
            &mut ws,
            json!({"type":"start","sample_rate":16000,"format":"s16le","skeleton":"blender"}),
        )
        .await;
        let (code, text, close) = error_message_and_close(&mut ws).await;
        assert_eq!((code.as_str(), close), ("unsupported", 1003));
        assert!(
            text.contains("blender") && text.contains("mixamo"),
            "{text}"
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unsupported_sample_rate() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        send_json(
            &mut ws,
            json!({"type":"start","sample_rate":1000,"format":"s16le"}),
        )
        .await;
        assert_eq!(error_and_close(&mut ws).await, ("unsupported".into(), 1003));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn odd_byte_count_for_s16le() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        start(&mut ws, start_s16(16_000, "asap", 250)).await;
        send_pcm(&mut ws, vec![0; 641]).await;
        assert_eq!(error_and_close(&mut ws).await, ("bad_pcm".into(), 1007));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_message() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        start(&mut ws, start_s16(16_000, "asap", 250)).await;
        let _ = ws
            .send(Message::Binary(vec![0u8; 64 * 1024 + 2].into()))
            .await;
        assert_eq!(error_and_close(&mut ws).await, ("too_big".into(), 1009));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_samples_in_f32le() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        start(
            &mut ws,
            json!({"type":"start","sample_rate":16000,"format":"f32le","pace":"asap"}),
        )
        .await;
        let mut samples = vec![0.1f32; 800];
        samples[400] = f32::NAN;
        let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
        send_pcm(&mut ws, bytes).await;
        assert_eq!(error_and_close(&mut ws).await, ("bad_samples".into(), 1007));
    })
    .await;
}

/// Regression (fuzzing): a sample far beyond full scale at a resampled
/// rate panicked inside the resampler.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f32le_samples_far_beyond_full_scale() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        start(
            &mut ws,
            json!({"type":"start","sample_rate":48000,"format":"f32le","pace":"asap"}),
        )
        .await;
        let mut samples = vec![0.1f32; 4800];
        samples[400] = 2.5e38;
        let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
        send_pcm(&mut ws, bytes).await;
        assert_eq!(error_and_close(&mut ws).await, ("bad_samples".into(), 1007));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_session_id() {
    case(params(), async |s| {
        let mut ws = s.connect("/v1/sessions/no-such-session/frames").await;
        assert_eq!(
            error_and_close(&mut ws).await,
            ("unknown_session".into(), 4404)
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_on_an_unknown_skeleton_profile() {
    case(params(), async |s| {
        let (status, body) = s.get("/v1/sessions", "").await;
        assert_eq!(status, 200);
        let list: Value = serde_json::from_str(&body).unwrap();
        let id = list["sessions"][0]["id"].as_str().unwrap().to_string();
        let mut ws = s
            .connect(&format!("/v1/sessions/{id}/frames?skeleton=blender"))
            .await;
        let (code, text, close) = error_message_and_close(&mut ws).await;
        assert_eq!((code.as_str(), close), ("unsupported", 1003));
        assert!(text.contains("blender") && text.contains("ue5"), "{text}");
    })
    .await;
}

/// A `start` naming a VMC receiver the configuration does not allow, or
/// one that is no address, is refused; the other session streams on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vmc_receiver_not_on_the_allow_list() {
    let allowing_loopback = ServerParams {
        vmc_allow: vec![[127, 0, 0, 1].into()],
        ..params()
    };
    case(allowing_loopback, async |s| {
        for (target, code, close, says) in [
            (
                "10.9.8.7:39539",
                "forbidden",
                1008,
                "10.9.8.7 is not on the server's [vmc] allow list",
            ),
            ("[::1]:39539", "forbidden", 1008, "allow list"),
            ("127.0.0.1", "unsupported", 1003, "not a HOST:PORT"),
        ] {
            let mut ws = opened(s).await;
            let mut start_message = start_s16(16_000, "asap", 250);
            start_message["vmc"] = json!(target);
            send_json(&mut ws, start_message).await;
            let got = error_message_and_close(&mut ws).await;
            assert_eq!((got.0.as_str(), got.2), (code, close), "{target}");
            assert!(got.1.contains(says), "{target}: {}", got.1);
        }
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn start_twice_and_messages_before_start() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        start(&mut ws, start_s16(16_000, "asap", 250)).await;
        send_json(&mut ws, start_s16(16_000, "asap", 250)).await;
        assert_eq!(error_and_close(&mut ws).await, ("bad_message".into(), 1008));
        let mut ws = opened(s).await;
        send_json(&mut ws, json!({"type":"stop"})).await;
        assert_eq!(error_and_close(&mut ws).await, ("bad_message".into(), 1008));
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_realtime_stream_sending_too_fast() {
    case(params(), async |s| {
        let mut ws = opened(s).await;
        start(&mut ws, start_s16(16_000, "realtime", 250)).await;
        // 0.5 s per message, as fast as the socket goes: well past 4x + 1 s.
        for _ in 0..40 {
            if ws
                .send(Message::Binary(vec![0u8; 16_000].into()))
                .await
                .is_err()
            {
                break;
            }
        }
        assert_eq!(
            error_and_close(&mut ws).await,
            ("rate_exceeded".into(), 1008)
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn too_many_sessions() {
    let p = ServerParams {
        max_sessions: 1,
        ..params()
    };
    case(p, async |s| {
        let mut ws = opened(s).await;
        send_json(&mut ws, start_s16(16_000, "asap", 250)).await;
        assert_eq!(
            error_and_close(&mut ws).await,
            ("too_many_sessions".into(), 1013)
        );
    })
    .await;
}

/// The HTTP refusal of a WebSocket handshake: status and `error` code.
async fn refused(
    server: &TestServer,
    path: &str,
    headers: &[(&'static str, &str)],
) -> (u16, String) {
    match tokio_tungstenite::connect_async(request(&server.url(path), headers)).await {
        Err(WsError::Http(response)) => {
            let body = response.body().clone().unwrap_or_default();
            let v: Value = validated(&String::from_utf8(body).unwrap());
            (
                response.status().as_u16(),
                v["code"].as_str().unwrap().to_string(),
            )
        }
        Ok(_) => panic!("{path}: the handshake was accepted"),
        Err(e) => panic!("{path}: {e}"),
    }
}

fn with_token() -> ServerParams {
    ServerParams {
        token: Some(TOKEN.into()),
        ..params()
    }
}

/// Like [`case`], the witness authenticating with the query parameter.
async fn token_case(bad: impl AsyncFnOnce(&TestServer)) {
    let server = TestServer::start(with_token()).await;
    let witness = Witness::begin(&server, &format!("/v1/stream?token={TOKEN}")).await;
    bad(&server).await;
    witness.complete().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_token() {
    token_case(async |s| {
        for path in ["/v1/stream", "/v1/sessions/x/frames", "/v1/sessions"] {
            assert_eq!(
                refused(s, path, &[]).await,
                (401, "unauthorized".into()),
                "{path}"
            );
        }
        let (status, body) = s.get("/v1/sessions", "").await;
        assert_eq!(status, 401);
        assert_eq!(validated(&body)["code"], "unauthorized");
        assert_eq!(s.get("/healthz", "").await.0, 200, "health needs no token");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_token() {
    token_case(async |s| {
        let bearer = [("authorization", "Bearer s3cret-tokeN")];
        assert_eq!(
            refused(s, "/v1/stream", &bearer).await,
            (401, "unauthorized".into())
        );
        assert_eq!(
            refused(s, "/v1/stream?token=wrong", &[]).await,
            (401, "unauthorized".into())
        );
        let right = format!("Bearer {TOKEN}");
        let (mut ws, _) = tokio_tungstenite::connect_async(request(
            &s.url("/v1/stream"),
            &[("authorization", &right)],
        ))
        .await
        .unwrap();
        start(&mut ws, start_s16(16_000, "asap", 250)).await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_origin_not_allowed() {
    let p = ServerParams {
        allowed_origins: vec!["https://app.example".into()],
        ..params()
    };
    case(p, async |s| {
        let evil = [("origin", "https://evil.example")];
        assert_eq!(
            refused(s, "/v1/stream", &evil).await,
            (403, "forbidden_origin".into())
        );
        let own = format!("http://{}", s.addr);
        for origin in ["https://app.example", own.as_str()] {
            let (mut ws, _) = tokio_tungstenite::connect_async(request(
                &s.url("/v1/stream"),
                &[("origin", origin)],
            ))
            .await
            .unwrap_or_else(|e| panic!("{origin}: {e}"));
            start(&mut ws, start_s16(16_000, "asap", 250)).await;
        }
    })
    .await;
}
