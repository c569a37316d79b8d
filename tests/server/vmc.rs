//! The VMC sender over real sockets: the server (port 0) sends to a
//! loopback UDP socket while a client streams speech over `/v1/stream`;
//! every datagram, decoded by rosc, is one whole bundle for one of the
//! WebSocket frames, its rotations the frame's through the `unity` profile.
//! A receiver bound late gets the stream from its next frame; with a session
//! chosen, only it sends (here the in-process session the microphone uses);
//! a bad `--vmc` address stops `serve` at start-up.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::common;
use crate::server_common::*;
use gestus::server::settings::ServerParams;
use gestus::server::vmc::VmcParams;
use gestus_core::animation::Frame;
use gestus_core::clock::frames_in;
use gestus_core::retarget::{Profile, Retargeter};
use rosc::{OscMessage, OscPacket, OscType};
use serde_json::{json, Value};

const ARM_BONES: [&str; 6] = [
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
];

fn params(target: SocketAddr, session: Option<&str>) -> ServerParams {
    ServerParams {
        vmc: Some(VmcParams {
            target,
            session: session.map(String::from),
        }),
        ..ServerParams::default()
    }
}

/// A loopback UDP receiver read by a thread of its own (so that its buffer
/// never fills while the test waits on the WebSocket) until stopped.
struct Receiver {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Vec<Vec<u8>>>,
}

impl Receiver {
    fn bind(addr: &str) -> Receiver {
        let socket = UdpSocket::bind(addr).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let addr = socket.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut datagrams = Vec::new();
            let mut buf = vec![0u8; 65_536];
            loop {
                match socket.recv(&mut buf) {
                    Ok(n) => datagrams.push(buf[..n].to_vec()),
                    // Stop only once nothing is left to read.
                    Err(_) if stopped.load(Ordering::Relaxed) => return datagrams,
                    Err(_) => {}
                }
            }
        });
        Receiver { addr, stop, thread }
    }

    fn finish(self) -> Vec<Vec<u8>> {
        // Datagrams still in flight on loopback have landed by now.
        std::thread::sleep(Duration::from_millis(200));
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

/// Streams `samples` as a `realtime` session (20 ms chunks at twice real
/// time), calling `on_frame` with each WebSocket frame as it arrives; the
/// session id and the frames.
async fn stream_realtime(
    server: &TestServer,
    samples: &[f32],
    on_frame: impl FnMut(&Value),
) -> (String, Vec<Value>) {
    let start_message = start_s16(16_000, "realtime", 250);
    stream_realtime_from(server, start_message, samples, on_frame).await
}

/// [`stream_realtime`] with this `start` message.
async fn stream_realtime_from(
    server: &TestServer,
    start_message: Value,
    samples: &[f32],
    mut on_frame: impl FnMut(&Value),
) -> (String, Vec<Value>) {
    let mut ws = server.connect("/v1/stream").await;
    let session = start(&mut ws, start_message).await;
    let id = session["id"].as_str().unwrap().to_string();
    let (mut sink, mut stream) = futures_util::StreamExt::split(ws);
    let bytes = s16le(samples);
    let sender = tokio::spawn(async move {
        use futures_util::SinkExt;
        use tokio_tungstenite::tungstenite::Message;
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        for chunk in bytes.chunks(640) {
            tick.tick().await;
            sink.send(Message::Binary(chunk.to_vec().into()))
                .await
                .unwrap();
        }
        sink.send(Message::Text(json!({"type":"stop"}).to_string().into()))
            .await
            .unwrap();
        sink
    });
    let mut frames = Vec::new();
    while let Some(Ok(m)) = futures_util::StreamExt::next(&mut stream).await {
        if let tokio_tungstenite::tungstenite::Message::Text(t) = m {
            let v = validated(&t);
            if v["type"] == "frame" {
                on_frame(&v);
                frames.push(v);
            }
        }
    }
    drop(sender.await.unwrap());
    (id, frames)
}

fn float(a: &OscType) -> f32 {
    match a {
        OscType::Float(f) => *f,
        other => panic!("expected a float, got {other:?}"),
    }
}

fn messages(datagram: &[u8]) -> Vec<OscMessage> {
    let (rest, packet) = rosc::decoder::decode_udp(datagram).unwrap();
    assert!(rest.is_empty(), "one packet per datagram");
    let OscPacket::Bundle(bundle) = packet else {
        panic!("expected a bundle, got {packet:?}")
    };
    bundle
        .content
        .into_iter()
        .map(|p| match p {
            OscPacket::Message(m) => m,
            OscPacket::Bundle(b) => panic!("nested bundle {b:?}"),
        })
        .collect()
}

/// The WebSocket frame `v` (model skeleton) through the `unity` profile.
fn unity_frame(r: &Retargeter, v: &Value) -> Frame {
    let model = model();
    let mut frame = Frame::new(&model.skeleton).unwrap();
    frame.seq = v["seq"].as_u64().unwrap();
    frame.t_s = v["t"].as_f64().unwrap();
    frame.class = v["class"].as_u64().unwrap() as usize;
    for b in &mut frame.bones {
        let q = v["bones"][b.vrm_name].as_array().unwrap();
        for (slot, x) in b.rotation_xyzw.iter_mut().zip(q) {
            *slot = x.as_f64().unwrap() as f32;
        }
    }
    let mut out = r.frame().unwrap();
    r.retarget_frame(&frame, &mut out);
    out
}

/// Checks `datagram` against the WebSocket frame `v`: addresses, names,
/// counts, rest offsets, time, OK once a second, rotations.
fn check_bundle(r: &Retargeter, datagram: &[u8], v: &Value) {
    let seq = v["seq"].as_u64().unwrap();
    let ms = messages(datagram);
    let with_ok = seq.is_multiple_of(40);
    assert_eq!(ms.len(), 1 + 6 + 1 + usize::from(with_ok), "frame {seq}");
    assert_eq!(ms[0].addr, "/VMC/Ext/Root/Pos");
    assert_eq!(ms[0].args[0], OscType::String("root".into()));
    let root: Vec<f32> = ms[0].args[1..].iter().map(float).collect();
    assert_eq!(root, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let expected = unity_frame(r, v);
    let target = r.target();
    for (k, m) in ms[1..7].iter().enumerate() {
        assert_eq!(m.addr, "/VMC/Ext/Bone/Pos");
        assert_eq!(m.args.len(), 8);
        let OscType::String(name) = &m.args[0] else {
            panic!("bone name {:?}", m.args[0])
        };
        assert_eq!(name, ARM_BONES[k], "frame {seq}");
        let bone = &expected.bones[k];
        assert_eq!(&bone.joint, name);
        let rest = target.joints[target.arm_bones[k].1].offset;
        for (got, want) in m.args[1..4].iter().map(float).zip(rest) {
            assert_eq!(got, want as f32, "{name} rest offset");
        }
        for (got, want) in m.args[4..8].iter().map(float).zip(bone.rotation_xyzw) {
            assert!(
                (got - want).abs() <= 1e-5,
                "frame {seq} {name}: {got} vs {want}"
            );
        }
    }
    assert_eq!(ms[7].addr, "/VMC/Ext/T");
    assert_eq!(
        ms[7].args,
        [OscType::Float(v["t"].as_f64().unwrap() as f32)]
    );
    if with_ok {
        assert_eq!(ms[8].addr, "/VMC/Ext/OK");
        assert_eq!(ms[8].args, [OscType::Int(1)]);
    }
}

/// The bundle's `/VMC/Ext/T`.
fn time_of(datagram: &[u8]) -> f32 {
    float(&messages(datagram)[7].args[0])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_frame_goes_out_as_one_bundle_with_the_websocket_frames_rotations() {
    let receiver = Receiver::bind("127.0.0.1:0");
    let server = TestServer::start(params(receiver.addr, None)).await;
    let (_, frames) = stream_realtime(&server, &speech(3.0, 11), |_| {}).await;
    let sender = server.sessions.vmc().unwrap().clone();
    let (_, metrics) = server.get("/metrics", "").await;
    server.shutdown().await;
    let datagrams = receiver.finish();
    assert_eq!(frames.len() as u64, frames_in(3.0));
    assert_eq!(datagrams.len(), frames.len(), "one bundle per frame");
    assert_eq!(sender.sent(), frames.len() as u64);
    assert_eq!(sender.dropped(), 0);
    for line in [
        format!("gestus_vmc_datagrams_sent_total {}", frames.len()),
        "gestus_vmc_datagrams_dropped_total 0".into(),
    ] {
        assert!(metrics.contains(&line), "{line} in\n{metrics}");
    }
    let r = Retargeter::new(&model().skeleton, Profile::Unity).unwrap();
    for (d, v) in datagrams.iter().zip(&frames) {
        check_bundle(&r, d, v);
    }
    let oks = datagrams
        .iter()
        .filter(|d| messages(d).iter().any(|m| m.addr == "/VMC/Ext/OK"))
        .count();
    assert_eq!(oks, 3, "once a second over 3 s");
    let moving = frames.windows(2).any(|w| w[0]["bones"] != w[1]["bones"]);
    assert!(moving, "the arms move, so the rotations are checked");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_receiver_that_starts_late_gets_the_stream_from_its_next_frame() {
    // A free port, with nothing bound to it until 40 frames have gone out.
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let target: SocketAddr = ([127, 0, 0, 1], port).into();
    let server = TestServer::start(params(target, None)).await;
    let mut late: Option<Receiver> = None;
    let (_, frames) = stream_realtime(&server, &speech(3.0, 12), |v| {
        if v["seq"] == 40 {
            late = Some(Receiver::bind(&target.to_string()));
        }
    })
    .await;
    server.shutdown().await;
    let datagrams = late.expect("bound at frame 40").finish();
    assert!(
        !datagrams.is_empty() && datagrams.len() < frames.len() - 40,
        "{} datagrams after frame 40 of {}",
        datagrams.len(),
        frames.len()
    );
    // The first bundle received is whole, and from there on none is lost.
    let first = frames.len() - datagrams.len();
    let r = Retargeter::new(&model().skeleton, Profile::Unity).unwrap();
    for (d, v) in datagrams.iter().zip(&frames[first..]) {
        assert_eq!(time_of(d), v["t"].as_f64().unwrap() as f32);
        check_bundle(&r, d, v);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_chosen_session_is_sent() {
    let receiver = Receiver::bind("127.0.0.1:0");
    let server = TestServer::start(params(receiver.addr, Some("mic"))).await;
    let (id, frames) = stream_realtime(&server, &speech(1.0, 13), |_| {}).await;
    assert_ne!(id, "mic");
    assert_eq!(frames.len() as u64, frames_in(1.0));
    let sender = server.sessions.vmc().unwrap().clone();
    assert_eq!(sender.sent(), 0, "session {id} was not chosen");
    // The chosen one, an in-process session as the microphone's: its
    // frames go out as it publishes them.
    let mut local = server.sessions.open_local("mic", 16_000, 1).unwrap();
    local.push_f32(&speech(1.0, 14)).unwrap();
    local.finish().unwrap();
    server.shutdown().await;
    let datagrams = receiver.finish();
    assert_eq!(datagrams.len() as u64, frames_in(1.0), "the mic session's");
    let times: Vec<f32> = datagrams.iter().map(|d| time_of(d)).collect();
    let expected: Vec<f32> = (0..frames_in(1.0))
        .map(|k| gestus_core::clock::frame_centre_s(k) as f32)
        .collect();
    assert_eq!(times, expected);
}

/// A stream may name its own receiver in `start` (`"vmc": "HOST:PORT"`)
/// when the host is on `[vmc] allow`: its frames go there, and another
/// session's (with no `vmc`) do not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_with_an_allowed_vmc_receiver_sends_that_session_there() {
    let receiver = Receiver::bind("127.0.0.1:0");
    let server = TestServer::start(ServerParams {
        vmc_allow: vec![[127, 0, 0, 1].into()],
        ..ServerParams::default()
    })
    .await;
    assert!(server.sessions.vmc().is_none(), "no server-wide VMC");
    let (_, other) = stream_realtime(&server, &speech(1.0, 15), |_| {}).await;
    assert_eq!(other.len() as u64, frames_in(1.0));
    let mut start_message = start_s16(16_000, "realtime", 250);
    start_message["vmc"] = json!(receiver.addr.to_string());
    let (_, frames) = stream_realtime_from(&server, start_message, &speech(2.0, 16), |_| {}).await;
    server.shutdown().await;
    let datagrams = receiver.finish();
    assert_eq!(frames.len() as u64, frames_in(2.0));
    assert_eq!(datagrams.len(), frames.len(), "that session's frames only");
    let r = Retargeter::new(&model().skeleton, Profile::Unity).unwrap();
    for (d, v) in datagrams.iter().zip(&frames) {
        check_bundle(&r, d, v);
    }
}

#[test]
fn an_unparsable_vmc_address_stops_serve_at_start_up() {
    for args in [
        &["serve", "--listen", "127.0.0.1:0", "--vmc", "nowhere"][..],
        &["serve", "--listen", "127.0.0.1:0", "--vmc", "127.0.0.1"],
        &["serve", "--listen", "127.0.0.1:0", "--vmc-session", "mic"],
    ] {
        let (code, _, stderr) = common::gestus(args);
        assert_eq!(code, 1, "{args:?}");
        assert!(
            stderr.contains("vmc setting") && stderr.lines().count() == 1,
            "{args:?}: {stderr}"
        );
    }
}

/// A session whose frames are on another profile (`"skeleton": "mixamo"`)
/// still sends VMC from the model's own frames (regression: the sender was
/// handed the session's retargeted frame): the bundles are those of `gestus
/// synth`'s model-skeleton frames for the same audio.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_on_another_skeleton_sends_vmc_from_the_models_frames() {
    let samples = speech(2.0, 4);
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("in.wav");
    gestus_core::audio::wav::write_mono_i16(&wav, 16_000, &samples).unwrap();
    let expected: Vec<Value> = common::synth_frames(&wav, 250)
        .iter()
        .map(|t| serde_json::from_str(t).unwrap())
        .collect();
    let receiver = Receiver::bind("127.0.0.1:0");
    let server = TestServer::start(params(receiver.addr, None)).await;
    let mut ws = server.connect("/v1/stream").await;
    let mut start_message = start_s16(16_000, "asap", 250);
    start_message["skeleton"] = json!("mixamo");
    let session = start(&mut ws, start_message).await;
    assert_eq!(session["skeleton"]["profile"], "mixamo");
    send_pcm(&mut ws, s16le(&samples)).await;
    send_json(&mut ws, json!({"type":"stop"})).await;
    let (texts, close) = drain(&mut ws).await;
    assert_eq!(close, 1000);
    assert_eq!(frames_of(&texts).len(), expected.len());
    server.shutdown().await;
    let datagrams = receiver.finish();
    assert_eq!(datagrams.len(), expected.len(), "one bundle per frame");
    let r = Retargeter::new(&model().skeleton, Profile::Unity).unwrap();
    for (d, v) in datagrams.iter().zip(&expected) {
        check_bundle(&r, d, v);
    }
}
