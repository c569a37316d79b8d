//! The server over real sockets on port 0: a WAV streamed in random chunk
//! sizes gives the same frames as `gestus synth`; subscribers get the same
//! messages; a stalled subscriber loses messages and is told, slowing
//! nothing; `realtime` pacing (no frame before its time, one frame per
//! 25 ms); the
//! in-process local session; the HTTP routes; shutdown draining.

use crate::common;

use crate::common::SeededRng;
use crate::server_common::*;
use gestus::server::settings::ServerParams;
use gestus::server::Server;
use gestus_core::clock::frames_in;
use gestus_train::eval::stats::percentile;
use serde_json::{json, Value};

fn params() -> ServerParams {
    ServerParams {
        subscriber_queue: 8192,
        ..ServerParams::default()
    }
}

/// The frames `gestus synth --frames` writes for `samples` (a 16 kHz WAV).
fn synth_frames(samples: &[f32], lag_ms: u64) -> Vec<String> {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("in.wav");
    gestus_core::audio::wav::write_mono_i16(&wav, 16_000, samples).unwrap();
    common::synth_frames(&wav, lag_ms)
}

/// Sends `bytes` in random chunk sizes (whole samples), then `stop`.
async fn send_in_random_chunks(ws: &mut Ws, bytes: &[u8], seed: u64) {
    let mut rng = SeededRng::new(seed);
    let mut rest = bytes;
    while !rest.is_empty() {
        let n = (2 * (1 + (rng.uniform() * 3000.0) as usize)).min(rest.len());
        send_pcm(ws, rest[..n].to_vec()).await;
        rest = &rest[n..];
    }
    send_json(ws, json!({"type":"stop"})).await;
}

fn assert_contiguous(frames: &[String]) {
    for (k, f) in frames.iter().enumerate() {
        let v: Value = serde_json::from_str(f).unwrap();
        assert_eq!(v["seq"].as_u64(), Some(k as u64), "frame {k}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wav_streamed_in_random_chunks_gives_the_synth_frames_to_client_and_subscriber() {
    let samples = speech(8.0, 3);
    let expected = synth_frames(&samples, 500);
    assert_eq!(expected.len() as u64, frames_in(8.0));
    let server = TestServer::start(params()).await;
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", 500)).await;
    assert_eq!(session["fps"], 40);
    assert_eq!(session["lag_ms"], 500);
    let id = session["id"].as_str().unwrap().to_string();
    let mut sub = server.connect(&format!("/v1/sessions/{id}/frames")).await;
    assert_eq!(next(&mut sub).await, Seen::Json(session.clone()));

    send_in_random_chunks(&mut ws, &s16le(&samples), 7).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    let end: Value = serde_json::from_str(texts.last().unwrap()).unwrap();
    assert_eq!(end, json!({"type":"end","frames": expected.len()}));
    let frames = frames_of(&texts);
    assert_contiguous(&frames);
    assert_eq!(frames, expected, "the server's frames are synth's");
    for kind in ["segment", "affect"] {
        assert!(
            texts
                .iter()
                .any(|t| t.contains(&format!(r#""type":"{kind}""#))),
            "{kind}"
        );
    }
    let (sub_texts, sub_close) = drain(&mut sub).await;
    assert_eq!(sub_close, 1000);
    assert_eq!(
        sub_texts, texts,
        "the subscriber gets every message the client got"
    );
    server.shutdown().await;
}

/// A session started with `"skeleton": "mixamo"` sends the frames `gestus
/// synth --skeleton mixamo` writes, and its `session` message (the
/// subscriber's too) declares the profile and the Mixamo skeleton.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_on_a_retargeting_profile_gives_synths_frames_on_that_skeleton() {
    let samples = speech(4.0, 11);
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("in.wav");
    gestus_core::audio::wav::write_mono_i16(&wav, 16_000, &samples).unwrap();
    let expected = common::synth_frames_with(&wav, &["--lag-ms", "500", "--skeleton", "mixamo"]);

    let server = TestServer::start(params()).await;
    let mut ws = server.connect("/v1/stream").await;
    let mut start_message = start_s16(16_000, "asap", 500);
    start_message["skeleton"] = json!("Mixamo");
    let session = start(&mut ws, start_message).await;
    let skeleton = &session["skeleton"];
    assert_eq!(skeleton["profile"], "mixamo");
    assert_eq!(skeleton["units"], "cm");
    assert_eq!(
        skeleton["bones"]["leftUpperArm"]["joint"],
        "mixamorig:LeftArm"
    );
    let id = session["id"].as_str().unwrap().to_string();
    let mut sub = server.connect(&format!("/v1/sessions/{id}/frames")).await;
    assert_eq!(next(&mut sub).await, Seen::Json(session.clone()));

    send_in_random_chunks(&mut ws, &s16le(&samples), 5).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    let frames = frames_of(&texts);
    assert_eq!(frames.len() as u64, frames_in(4.0));
    assert!(
        frames[0].contains(r#""mixamorig:LeftArm""#),
        "{}",
        frames[0]
    );
    assert_eq!(
        frames, expected,
        "the server's frames are synth --skeleton's"
    );
    let (sub_texts, _) = drain(&mut sub).await;
    assert_eq!(sub_texts, texts);
    server.shutdown().await;
}

/// Subscribers choose their own profile (`?skeleton=`): on a `model`
/// session, one on `mixamo` and one on `vrm` get `gestus synth --skeleton`'s
/// frames on theirs, every other message as the client got it, and a
/// `session` message declaring their profile; one on the session's own
/// profile gets exactly the client's messages.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_subscriber_gets_the_frames_on_the_skeleton_profile_it_asks_for() {
    let samples = speech(4.0, 13);
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("in.wav");
    gestus_core::audio::wav::write_mono_i16(&wav, 16_000, &samples).unwrap();
    let lag = ["--lag-ms", "500"];
    let on = |p: &str| common::synth_frames_with(&wav, &[lag[0], lag[1], "--skeleton", p]);
    let (mixamo, vrm) = (on("mixamo"), on("vrm"));

    let server = TestServer::start(params()).await;
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", 500)).await;
    assert_eq!(session["skeleton"]["profile"], "model");
    let id = session["id"].as_str().unwrap().to_string();
    let path = format!("/v1/sessions/{id}/frames");
    let mut own = server.connect(&format!("{path}?skeleton=model")).await;
    assert_eq!(next(&mut own).await, Seen::Json(session.clone()));
    let mut subs = Vec::new();
    for (profile, joint) in [("mixamo", "mixamorig:LeftArm"), ("VRM", "leftUpperArm")] {
        let mut sub = server.connect(&format!("{path}?skeleton={profile}")).await;
        let Seen::Json(declared) = next(&mut sub).await else {
            panic!("no session message on {profile}")
        };
        let skeleton = &declared["skeleton"];
        assert_eq!(skeleton["profile"], profile.to_lowercase());
        assert_eq!(skeleton["bones"]["leftUpperArm"]["joint"], joint);
        let mut rest = declared.clone();
        rest["skeleton"] = session["skeleton"].clone();
        assert_eq!(rest, session, "only the skeleton differs");
        subs.push(sub);
    }

    send_in_random_chunks(&mut ws, &s16le(&samples), 9).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    let (own_texts, _) = drain(&mut own).await;
    assert_eq!(own_texts, texts);
    let others = |t: &[String]| -> Vec<String> {
        t.iter()
            .filter(|m| !m.starts_with(r#"{"type":"frame""#))
            .cloned()
            .collect()
    };
    for (sub, expected) in subs.iter_mut().zip([mixamo, vrm]) {
        let (sub_texts, sub_close) = drain(sub).await;
        assert_eq!(sub_close, 1000);
        let frames = frames_of(&sub_texts);
        assert_eq!(frames.len() as u64, frames_in(4.0));
        assert_eq!(frames, expected, "synth --skeleton's frames");
        assert_eq!(others(&sub_texts), others(&texts), "the other messages");
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_subscriber_loses_messages_and_is_told_and_slows_nothing() {
    let samples = speech(120.0, 5);
    let server = TestServer::start(ServerParams {
        subscriber_queue: 1024,
        ..params()
    })
    .await;
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", 250)).await;
    let path = format!("/v1/sessions/{}/frames", session["id"].as_str().unwrap());
    let mut stalled = connect_stalled(server.addr, &path).await;
    let mut healthy = server.connect(&path).await;
    assert_eq!(next(&mut healthy).await, Seen::Json(session.clone()));
    let reader = tokio::spawn(async move { drain(&mut healthy).await });

    let bytes = s16le(&samples);
    for chunk in bytes.chunks(3200) {
        send_pcm(&mut ws, chunk.to_vec()).await;
    }
    send_json(&mut ws, json!({"type":"stop"})).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    let frames = frames_of(&texts);
    assert_eq!(frames.len() as u64, frames_in(120.0));
    assert_contiguous(&frames);
    let (healthy_texts, _) = reader.await.unwrap();
    assert_eq!(healthy_texts, texts, "the reading subscriber lost nothing");

    let (stalled_texts, stalled_close) = drain(&mut stalled).await;
    assert_eq!(stalled_close, 1000);
    let (received, dropped) = received_and_dropped(&stalled_texts);
    println!(
        "stalled subscriber: {received} messages received, {dropped} dropped, of {}",
        texts.len()
    );
    assert!(
        dropped > 0,
        "the stalled subscriber was told it lost messages"
    );
    assert_eq!(received + dropped, texts.len() as u64);
    server.shutdown().await;
}

/// Streams `samples` as a `realtime` session in 20 ms chunks, one chunk
/// every `chunk_interval`, then `stop`; the session's `latency_ms` in
/// seconds and each frame's `seq` and arrival, seconds after the first
/// chunk was sent.
async fn paced_arrivals(
    samples: &[f32],
    chunk_interval: std::time::Duration,
) -> (f64, Vec<(u64, f64)>) {
    let server = TestServer::start(params()).await;
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "realtime", 250)).await;
    let latency_s = session["latency_ms"].as_f64().unwrap() / 1000.0;
    let (mut sink, mut stream) = futures_util::StreamExt::split(ws);
    let t0 = tokio::time::Instant::now();
    let bytes = s16le(samples);
    let sender = tokio::spawn(async move {
        use futures_util::SinkExt;
        let mut tick = tokio::time::interval(chunk_interval);
        for chunk in bytes.chunks(640) {
            tick.tick().await;
            sink.send(tokio_tungstenite::tungstenite::Message::Binary(
                chunk.to_vec().into(),
            ))
            .await
            .unwrap();
        }
        sink.send(tokio_tungstenite::tungstenite::Message::Text(
            json!({"type":"stop"}).to_string().into(),
        ))
        .await
        .unwrap();
        sink
    });
    let mut arrivals = Vec::new();
    while let Some(Ok(m)) = futures_util::StreamExt::next(&mut stream).await {
        if let tokio_tungstenite::tungstenite::Message::Text(t) = m {
            let v = validated(&t);
            if v["type"] == "frame" {
                arrivals.push((v["seq"].as_u64().unwrap(), t0.elapsed().as_secs_f64()));
            }
        }
    }
    drop(sender.await.unwrap());
    server.shutdown().await;
    (latency_s, arrivals)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_pacing_is_measured() {
    let seconds = 4.0;
    let (latency_s, arrivals) =
        paced_arrivals(&speech(seconds, 9), std::time::Duration::from_millis(20)).await;
    assert_eq!(arrivals.len() as u64, frames_in(seconds));
    let mut intervals: Vec<f64> = arrivals.windows(2).map(|w| w[1].1 - w[0].1).collect();
    intervals.sort_by(f64::total_cmp);
    // Lateness against the due time T0 + t_k + latency: `arrivals` count
    // from just before the first chunk was sent, and the server's T0 (the
    // first chunk's arrival) can only be later, so no frame is early; 1 ms
    // allows for the clocks' granularity.
    let mut lateness: Vec<f64> = arrivals
        .iter()
        .map(|&(k, at)| at - (gestus_core::clock::frame_centre_s(k) + latency_s))
        .collect();
    lateness.sort_by(f64::total_cmp);
    let (median_interval, p99_interval) =
        (percentile(&intervals, 50.0), percentile(&intervals, 99.0));
    let (median_lateness, p99_lateness) =
        (percentile(&lateness, 50.0), percentile(&lateness, 99.0));
    println!(
        "realtime pacing over {} frames: median interval {:.2} ms, p99 interval {:.2} ms, \
         lateness median {:.2} ms, p99 {:.2} ms (latency_ms {})",
        arrivals.len(),
        1e3 * median_interval,
        1e3 * p99_interval,
        1e3 * median_lateness,
        1e3 * p99_lateness,
        (latency_s * 1e3).round()
    );
    let earliest = lateness[0];
    assert!(
        earliest >= -0.001,
        "a frame arrived {:.2} ms before T0 + t + latency",
        -1e3 * earliest
    );
    // The median, not the worst case: a loaded machine delays some frames,
    // but the due times do not drift, so most intervals stay one frame.
    assert!(
        (median_interval - gestus_core::clock::HOP_S).abs() <= 0.001,
        "median interval {:.2} ms, not 25 ± 1 ms",
        1e3 * median_interval
    );
    assert!(
        median_lateness < gestus_core::clock::HOP_S,
        "median lateness {:.2} ms, over a frame",
        1e3 * median_lateness
    );
}

/// Audio sent at 3× real time (a browser's fake capture, or a client
/// streaming a file) still gets its frames at the session's pace: none
/// before `T0 + t_k + latency`, `T0` being when the client sent its first
/// PCM (the server's `T0`, its arrival, can only be later).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_frames_never_leave_early_when_audio_arrives_early() {
    let seconds = 3.0;
    let (latency_s, arrivals) = paced_arrivals(
        &speech(seconds, 10),
        std::time::Duration::from_micros(20_000 / 3),
    )
    .await;
    assert_eq!(arrivals.len() as u64, frames_in(seconds));
    for &(k, at) in &arrivals {
        let due = gestus_core::clock::frame_centre_s(k) + latency_s;
        assert!(
            at >= due,
            "frame {k} arrived at {at:.4} s, before its time {due:.4} s"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_local_session_fed_from_a_thread_reaches_subscribers() {
    let samples = speech(5.0, 11);
    // The local session's frames are the pipeline's with the server's
    // default lag: compare with synth at that lag, on the same 16-bit audio.
    let quantised: Vec<f32> = samples
        .iter()
        .map(|&s| ((s.clamp(-1.0, 1.0) * 32767.0).round() as i16) as f32 / 32768.0)
        .collect();
    let expected = synth_frames(&samples, ServerParams::default().lag_ms);
    let server = Server::new(params(), model()).unwrap();
    let mut mic = server.sessions().open_local("mic", 16_000, 1).unwrap();
    assert!(
        server.sessions().open_local("mic", 16_000, 1).is_err(),
        "names are unique"
    );
    let server = TestServer::start_with(server).await;
    let (status, body) = server.get("/v1/sessions", "").await;
    assert_eq!(status, 200);
    let list = validated(&body);
    assert_eq!(list["sessions"][0]["id"], "mic");
    assert_eq!(list["sessions"][0]["source"], "local");

    let mut sub = server.connect("/v1/sessions/mic/frames").await;
    let Seen::Json(session) = next(&mut sub).await else {
        panic!("no session message")
    };
    assert_eq!(session["id"], "mic");
    let feeder = std::thread::spawn(move || {
        for chunk in quantised.chunks(441) {
            mic.push_f32(chunk).unwrap();
        }
        mic.finish().unwrap();
    });
    let (texts, close) = drain(&mut sub).await;
    feeder.join().unwrap();
    assert_eq!(close, 1000);
    assert_eq!(frames_of(&texts), expected);
    assert!(server.sessions.is_empty());
    server.shutdown().await;
}

/// A local session fed at 3× real time (as a file played into it would
/// be) still sends each frame no earlier than `T0 + t_k + latency`, `T0`
/// the first push; only the tail `finish` flushes leaves at once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_local_session_is_paced_like_a_realtime_stream() {
    let seconds = 3.0;
    let samples = speech(seconds, 12);
    let server = Server::new(params(), model()).unwrap();
    let mut mic = server.sessions().open_local("mic", 16_000, 1).unwrap();
    let latency_s = mic.latency_ms() as f64 / 1000.0;
    let server = TestServer::start_with(server).await;
    let mut sub = server.connect("/v1/sessions/mic/frames").await;
    assert!(matches!(next(&mut sub).await, Seen::Json(_)));
    let t0 = std::time::Instant::now();
    let feeder = std::thread::spawn(move || {
        for chunk in samples.chunks(320) {
            mic.push_f32(chunk).unwrap();
            mic.publish_due();
            std::thread::sleep(std::time::Duration::from_micros(20_000 / 3));
        }
        // Paced output keeps leaving while nothing is pushed.
        let until = t0 + std::time::Duration::from_secs_f64(seconds + latency_s);
        while std::time::Instant::now() < until {
            mic.publish_due();
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let finished = t0.elapsed().as_secs_f64();
        mic.finish().unwrap();
        finished
    });
    let mut arrivals = Vec::new();
    while let Seen::Json(v) = next(&mut sub).await {
        if v["type"] == "frame" {
            arrivals.push((v["seq"].as_u64().unwrap(), t0.elapsed().as_secs_f64()));
        }
    }
    let finished = feeder.join().unwrap();
    assert_eq!(arrivals.len() as u64, frames_in(seconds));
    let paced: Vec<_> = arrivals.iter().filter(|(_, at)| *at < finished).collect();
    assert!(paced.len() > 40, "{} frames before the finish", paced.len());
    for &&(k, at) in &paced {
        let due = gestus_core::clock::frame_centre_s(k) + latency_s;
        assert!(
            at >= due,
            "frame {k} arrived at {at:.4} s, before its time {due:.4} s"
        );
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_metrics_and_the_session_list() {
    let server = TestServer::start(params()).await;
    assert_eq!(server.get("/healthz", "").await, (200, "ok\n".to_string()));
    let (status, page) = server.get("/", "").await;
    assert_eq!(status, 200);
    assert!(page.contains("/v1/stream"));
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, "asap", 250)).await;
    let (_, body) = server.get("/v1/sessions", "").await;
    let list = validated(&body);
    assert_eq!(list["sessions"][0]["id"], session["id"]);
    assert_eq!(list["sessions"][0]["source"], "stream");
    send_pcm(&mut ws, s16le(&speech(2.0, 1))).await;
    send_json(&mut ws, json!({"type":"stop"})).await;
    drain(&mut ws).await;
    let (status, metrics) = server.get("/metrics", "").await;
    assert_eq!(status, 200);
    for name in [
        "gestus_sessions ",
        "gestus_sessions_opened_total 1",
        "gestus_frames_out_total 80",
        "gestus_messages_dropped_total 0",
        "gestus_pipeline_chunk_seconds_bucket",
        "gestus_frame_queue_seconds_bucket",
        "gestus_frame_send_seconds_bucket",
        "gestus_frame_lateness_seconds_bucket",
        "gestus_realtime_factor",
    ] {
        assert!(metrics.contains(name), "{name} in\n{metrics}");
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_drains_every_session_with_end() {
    let server = TestServer::start(params()).await;
    let mut clients = Vec::new();
    for _ in 0..3 {
        let mut ws = server.connect("/v1/stream").await;
        start(&mut ws, start_s16(16_000, "realtime", 250)).await;
        // One message of 1 s (the burst a realtime stream may send at once):
        // once its first frame is out, the server has it all.
        send_pcm(&mut ws, s16le(&speech(1.0, 2))).await;
        let first = next_text(&mut ws).await.unwrap();
        assert!(first.starts_with(r#"{"type":"segment""#), "{first}");
        clients.push(ws);
    }
    let started = std::time::Instant::now();
    server.shutdown().await;
    let waited = started.elapsed();
    for mut ws in clients {
        let (texts, close) = drain(&mut ws).await;
        assert_eq!(close, 1001, "going away after {texts:?}");
        let end: Value = serde_json::from_str(texts.last().unwrap()).unwrap();
        assert_eq!(end, json!({"type":"end","frames": 40}));
        assert_eq!(frames_of(&texts).len(), 40);
    }
    println!("shutdown with 3 live sessions took {waited:?}");
    assert!(
        waited < params().shutdown_deadline,
        "the sessions drained, not cut at the deadline: {waited:?}"
    );
}

/// `/v1/stream` client: `start` (asap, lag 250 ms) and a subscriber's
/// connection, which has read the `session` message.
async fn stream_and_subscriber(addr: std::net::SocketAddr, pace: &str) -> (Ws, Ws, String) {
    let mut ws = connect(addr, "/v1/stream").await;
    let session = start(&mut ws, start_s16(16_000, pace, 250)).await;
    let path = format!("/v1/sessions/{}/frames", session["id"].as_str().unwrap());
    let mut sub = connect(addr, &path).await;
    assert_eq!(next(&mut sub).await, Seen::Json(session));
    (ws, sub, path)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_mid_stream_ends_client_and_subscriber_with_1001_before_run_returns() {
    // The server's runtime goes when `run` returns: a subscriber that `run`
    // did not wait for would lose its tail and close frame (1006).
    let deadline = std::time::Duration::from_secs(30);
    let server = ServeThread::start(ServerParams {
        shutdown_deadline: deadline,
        ..params()
    });
    let (mut ws, mut sub, _) = stream_and_subscriber(server.addr, "realtime").await;
    // 1 s of audio, the burst a realtime stream may send at once: most of
    // its frames are still held for their time when the shutdown comes.
    send_pcm(&mut ws, s16le(&speech(1.0, 2))).await;
    let first = next_text(&mut ws).await.unwrap();
    assert_eq!(next_text(&mut sub).await.as_ref(), Some(&first));
    let client = tokio::spawn(async move { drain(&mut ws).await });
    let subscriber = tokio::spawn(async move { drain(&mut sub).await });

    let took = server.shutdown().await;
    let (texts, close) = client.await.unwrap();
    assert_eq!(close, 1001, "the client: going away after {texts:?}");
    let end: Value = serde_json::from_str(texts.last().unwrap()).unwrap();
    assert_eq!(end, json!({"type":"end","frames": 40}));
    assert_eq!(frames_of(&texts).len(), 40);
    let (sub_texts, sub_close) = subscriber.await.unwrap();
    assert_eq!(sub_close, 1001, "the subscriber: going away");
    assert_eq!(
        sub_texts, texts,
        "the subscriber got the tail and `end` too"
    );
    println!("shutdown with a stream and a subscriber took {took:?}");
    assert!(took < deadline, "drained before the deadline: {took:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_never_reads_holds_shutdown_no_longer_than_the_deadline() {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;

    let seconds = 30.0;
    let deadline = std::time::Duration::from_secs(3);
    let server = ServeThread::start(ServerParams {
        shutdown_deadline: deadline,
        ..params()
    });
    let (ws, mut sub, path) = stream_and_subscriber(server.addr, "asap").await;
    let mut stalled = connect_stalled(server.addr, &path).await;
    let (mut pcm, mut messages) = ws.split();
    let subscriber = tokio::spawn(async move { drain(&mut sub).await });
    let sender = tokio::spawn(async move {
        for chunk in s16le(&speech(seconds, 4)).chunks(3200) {
            if pcm
                .send(Message::Binary(chunk.to_vec().into()))
                .await
                .is_err()
            {
                break;
            }
        }
    });
    // Mid-stream, once the stalled subscriber has had far more sent to it
    // than its socket can hold.
    let mut texts = Vec::new();
    while frames_of(&texts).len() < 800 {
        texts.push(next_text(&mut messages).await.unwrap());
    }
    let client = tokio::spawn(async move { drain(&mut messages).await });

    let took = server.shutdown().await;
    let (rest, close) = client.await.unwrap();
    texts.extend(rest);
    assert_eq!(close, 1001);
    let frames = frames_of(&texts).len();
    let end: Value = serde_json::from_str(texts.last().unwrap()).unwrap();
    assert_eq!(end, json!({"type":"end","frames": frames}));
    sender.await.unwrap();
    let (sub_texts, sub_close) = subscriber.await.unwrap();
    assert_eq!(
        (sub_close, &sub_texts),
        (1001, &texts),
        "the reading subscriber"
    );
    let (stalled_texts, stalled_close) = drain(&mut stalled).await;
    assert_eq!(
        stalled_close, 1006,
        "the stalled subscriber was dropped at the deadline, without a close frame"
    );
    assert!(!stalled_texts
        .iter()
        .any(|t| t.starts_with(r#"{"type":"end""#)));
    println!(
        "shutdown with a stalled subscriber took {took:?} (deadline {deadline:?}); it had received {} messages of {}",
        stalled_texts.len(),
        texts.len()
    );
    // Slack for the server thread's exit on a loaded machine.
    assert!(
        took < deadline + std::time::Duration::from_secs(5),
        "shutdown took {took:?}, deadline {deadline:?}"
    );
}

#[test]
fn print_config_merges_file_environment_and_flags() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("gestus.toml");
    std::fs::write(&file, "[server]\nlag_ms = 750\nmax_sessions = 9\n").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(["serve", "--config", file.to_str().unwrap()])
        .args(["--listen", "0.0.0.0:9999", "--print-config"])
        .env("GESTUS_MAX_SESSIONS", "12")
        .env("GESTUS_TOKEN", "abc")
        .output()
        .unwrap();
    assert!(out.status.success());
    let printed = gestus::config::Config::parse(&String::from_utf8(out.stdout).unwrap()).unwrap();
    assert_eq!(printed.server.lag_ms, 750, "from the file");
    assert_eq!(
        printed.server.max_sessions, 12,
        "the environment over the file"
    );
    assert_eq!(printed.server.token, "abc");
    assert_eq!(printed.server.listen, "0.0.0.0:9999", "the flag over all");
    let (code, _, err) = common::gestus(&["serve", "--listen", "nowhere", "--print-config"]);
    assert_eq!(code, 0, "printing does not check: {err}");
    let (code, _, err) = common::gestus(&["serve", "--listen", "nowhere"]);
    assert_eq!(code, 1);
    assert!(err.contains("listen") && err.lines().count() == 1, "{err}");
}

#[test]
fn gestus_serve_on_port_0_logs_its_address_and_stops_on_sigterm() {
    use std::io::{Read, Write};
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(["serve", "--listen", "127.0.0.1:0"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Held open to the end: a closed pipe would fail the server's log writes.
    let (addr, _stderr) = listening(&mut child);
    let mut s = std::net::TcpStream::connect(&addr).unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    assert!(
        reply.starts_with("HTTP/1.1 200") && reply.ends_with("ok\n"),
        "{reply}"
    );
    let pid = child.id().to_string();
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
}
