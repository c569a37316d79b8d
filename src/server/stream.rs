//! `WS /v1/stream`: one client streams PCM in and gets its session's
//! messages back (`proto/stream-v1.md`). Not a stage: it adds no delay of
//! its own beyond `realtime` pacing.
//!
//! One task per connection moves bytes: it reads the client's messages and
//! hands PCM to the session's thread (bounded channel), and writes what the
//! thread produces to the socket and to the subscribers. `realtime`: message
//! of frame `k` leaves at `T0 + t_k + latency`, `T0` being the arrival of
//! the first PCM; `asap`: at once. Backpressure instead of buffering: the
//! connection stops reading the client while the session's input queue is
//! full, and stops taking output while [`MAX_HELD`] messages wait for their
//! time, so a fast client is slowed by TCP, not by server memory.

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use tokio::sync::{mpsc, watch};
use tokio::time::{sleep_until, timeout, Instant};

use super::protocol::{ClientMessage, ErrorCode, Failure, Pace, StreamSettings};
use super::session::{Engine, Outgoing, Registration, Sessions};
use crate::clock::frame_centre_s;
use crate::pipeline::ClientAffect;

/// PCM messages queued for a session's thread.
const INPUT_QUEUE: usize = 16;
/// Messages queued from a session's thread to its connection.
const OUTPUT_QUEUE: usize = 256;
/// `realtime` messages held for their time before output is paused.
pub const MAX_HELD: usize = 2048;
/// Audio a `realtime` client may send ahead of the rate limit, seconds.
const RATE_BURST_S: f64 = 1.0;

/// To the session's thread.
enum Input {
    Pcm(Bytes),
    Affect(Option<ClientAffect>),
    Stop,
}

/// From the session's thread.
enum Output {
    Message(Outgoing, std::time::Instant),
    Failed(Failure),
}

/// How long a closing connection waits for the client's close frame.
const CLOSE_WAIT: Duration = Duration::from_secs(2);

/// Sends `error`, then closes with the code's close code.
pub(crate) async fn fail(socket: &mut WebSocket, sessions: &Sessions, f: &Failure) {
    sessions.metrics().error(f.code);
    tracing::debug!(code = f.code.as_str(), "closing: {}", f.message);
    let _ = socket.send(Message::Text(f.to_json().into())).await;
    close(socket, f.code.close_code()).await;
}

/// The closing handshake: our close frame, then the client's messages are
/// read (and dropped) until its close frame, so that nothing unread makes
/// the kernel reset the connection before the client has read ours.
pub(crate) async fn close(socket: &mut WebSocket, code: u16) {
    let frame = CloseFrame {
        code,
        reason: Utf8Bytes::from_static(""),
    };
    if socket.send(Message::Close(Some(frame))).await.is_err() {
        return;
    }
    let _ = timeout(CLOSE_WAIT, async {
        while let Some(Ok(m)) = socket.recv().await {
            if matches!(m, Message::Close(_)) {
                break;
            }
        }
    })
    .await;
}

/// Whether an axum WebSocket error is tungstenite's "message too long".
pub(crate) fn is_too_big(e: &axum::Error) -> bool {
    use std::error::Error as _;
    use tokio_tungstenite::tungstenite::error::{CapacityError, Error};
    matches!(
        e.source().and_then(|s| s.downcast_ref::<Error>()),
        Some(Error::Capacity(CapacityError::MessageTooLong { .. }))
    )
}

/// Serves one `/v1/stream` connection to the end.
pub(crate) async fn serve(
    mut socket: WebSocket,
    sessions: Arc<Sessions>,
    shutdown: watch::Receiver<bool>,
) {
    match open(&mut socket, &sessions).await {
        Ok((registration, engine, settings)) => {
            if let Err(Some(f)) = run(
                &mut socket,
                &sessions,
                registration,
                engine,
                settings,
                shutdown,
            )
            .await
            {
                fail(&mut socket, &sessions, &f).await;
            }
        }
        Err(f) => fail(&mut socket, &sessions, &f).await,
    }
}

/// Waits for `start`, builds the session and sends `session`.
async fn open(
    socket: &mut WebSocket,
    sessions: &Arc<Sessions>,
) -> Result<(Registration, Engine, StreamSettings), Failure> {
    let params = sessions.params();
    let request = timeout(params.handshake_timeout, async {
        loop {
            match socket.recv().await {
                Some(Ok(Message::Text(t))) => match ClientMessage::parse(&t)? {
                    ClientMessage::Start(s) => return Ok(s),
                    _ => {
                        return Err(Failure::new(
                            ErrorCode::BadMessage,
                            "the first message must be `start`",
                        ))
                    }
                },
                Some(Ok(Message::Binary(_))) => {
                    return Err(Failure::new(ErrorCode::NotStarted, "PCM before `start`"))
                }
                Some(Ok(_)) => {}
                Some(Err(e)) if is_too_big(&e) => return Err(too_big(params.max_message_bytes)),
                Some(Err(_)) | None => {
                    return Err(Failure::new(ErrorCode::BadMessage, "closed before `start`"))
                }
            }
        }
    })
    .await
    .map_err(|_| {
        Failure::new(
            ErrorCode::Timeout,
            format!("no `start` within {:?}", params.handshake_timeout),
        )
    })??;
    let settings = request.check(params.lag_ms, params.structure)?;
    if sessions.full() {
        return Err(Failure::new(
            ErrorCode::TooManySessions,
            format!(
                "the server has its maximum of {} sessions",
                params.max_sessions
            ),
        ));
    }
    // Building a pipeline takes a few milliseconds: not on a runtime worker.
    let model = sessions.model().clone();
    let s = settings.clone();
    let engine = tokio::task::spawn_blocking(move || Engine::new(&model, &s))
        .await
        .map_err(|e| Failure::new(ErrorCode::Internal, e.to_string()))??;
    let id = sessions.new_id();
    let message = engine.session_message(&id, &settings, sessions.model());
    let registration = sessions.register(id, "stream", settings.clone(), message)?;
    socket
        .send(Message::Text(registration.entry.session_message.clone()))
        .await
        .map_err(|e| Failure::new(ErrorCode::Internal, e.to_string()))?;
    Ok((registration, engine, settings))
}

fn too_big(limit: usize) -> Failure {
    Failure::new(
        ErrorCode::TooBig,
        format!("message larger than the limit of {limit} bytes"),
    )
}

/// The session's thread: the engine on its input until `stop` or the
/// connection goes.
fn engine_thread(
    mut engine: Engine,
    mut input: mpsc::Receiver<Input>,
    output: mpsc::Sender<Output>,
    sessions: Arc<Sessions>,
) {
    let out = &output;
    let mut emit = |m: Outgoing| {
        let _ = out.blocking_send(Output::Message(m, std::time::Instant::now()));
    };
    while let Some(i) = input.blocking_recv() {
        let result = match i {
            Input::Pcm(bytes) => {
                let started = std::time::Instant::now();
                let r = engine.push_bytes(&bytes, &mut emit);
                sessions
                    .metrics()
                    .pipeline(engine.audio_s(bytes.len()), started.elapsed());
                r
            }
            Input::Affect(a) => {
                engine.set_affect(a);
                Ok(())
            }
            Input::Stop => {
                if let Err(f) = engine.finish(&mut emit) {
                    let _ = out.blocking_send(Output::Failed(f));
                }
                return;
            }
        };
        if let Err(f) = result {
            let _ = out.blocking_send(Output::Failed(f));
            return;
        }
    }
}

/// A message waiting for its time.
struct Held {
    due: Instant,
    is_frame: bool,
    text: Utf8Bytes,
}

async fn run(
    socket: &mut WebSocket,
    sessions: &Arc<Sessions>,
    registration: Registration,
    engine: Engine,
    settings: StreamSettings,
    mut shutdown: watch::Receiver<bool>,
) -> Result<(), Option<Failure>> {
    let params = sessions.params().clone();
    let metrics = sessions.metrics().clone();
    let entry = registration.entry.clone();
    let latency = Duration::from_millis(engine.latency_ms);
    let bytes_per_s =
        settings.format.bytes() as f64 * settings.channels as f64 * settings.sample_rate_hz as f64;
    let sample_bytes = settings.format.bytes();
    let (in_tx, in_rx) = mpsc::channel(INPUT_QUEUE);
    let (out_tx, mut out_rx) = mpsc::channel(OUTPUT_QUEUE);
    let thread_sessions = sessions.clone();
    std::thread::Builder::new()
        .name(format!("gestus-{}", entry.id))
        .spawn(move || engine_thread(engine, in_rx, out_tx, thread_sessions))
        .map_err(|e| Failure::new(ErrorCode::Internal, format!("cannot start a thread: {e}")))?;

    let mut pace = settings.pace;
    let mut held: VecDeque<Held> = VecDeque::new();
    let mut t0: Option<Instant> = None;
    let mut audio_bytes: u64 = 0;
    let mut stopped = false;
    let mut draining = *shutdown.borrow();
    let mut idle_deadline = Instant::now() + params.idle_timeout;
    let mut last_heard = Instant::now();
    let mut ping =
        tokio::time::interval_at(Instant::now() + params.ping_interval, params.ping_interval);
    if draining {
        let _ = in_tx.try_send(Input::Stop);
        stopped = true;
    }

    loop {
        let next_due = held.front().map(|h| h.due);
        tokio::select! {
            biased;
            _ = shutdown.changed(), if !draining => {
                draining = true;
                pace = Pace::Asap;
                for h in held.iter_mut() {
                    h.due = Instant::now();
                }
                if !stopped {
                    stopped = true;
                    // The input queue may be full: wait for room, output keeps flowing in the thread.
                    let tx = in_tx.clone();
                    tokio::spawn(async move { let _ = tx.send(Input::Stop).await; });
                }
            }
            out = out_rx.recv(), if held.len() < MAX_HELD => match out {
                Some(Output::Message(m, made)) => {
                    metrics.frame_queue_seconds.observe(made.elapsed().as_secs_f64());
                    let due = match (pace, t0) {
                        (Pace::Realtime, Some(t0)) => t0 + Duration::from_secs_f64(frame_centre_s(m.seq)) + latency,
                        _ => Instant::now(),
                    };
                    let h = Held { due, is_frame: m.is_frame, text: m.text.into() };
                    if held.is_empty() && due <= Instant::now() {
                        send(socket, &entry, &metrics, h, pace).await?;
                    } else {
                        held.push_back(h);
                    }
                }
                Some(Output::Failed(f)) => return Err(Some(f)),
                // The thread is done: after `stop`, everything has been sent.
                None => {
                    while let Some(h) = held.pop_front() {
                        tokio::time::sleep_until(h.due).await;
                        send(socket, &entry, &metrics, h, pace).await?;
                    }
                    close(socket, if draining { 1001 } else { 1000 }).await;
                    return Ok(());
                }
            },
            _ = sleep_until(next_due.unwrap_or_else(Instant::now)), if next_due.is_some() => {
                let now = Instant::now();
                while held.front().is_some_and(|h| h.due <= now) {
                    if let Some(h) = held.pop_front() {
                        send(socket, &entry, &metrics, h, pace).await?;
                    }
                }
            }
            msg = socket.recv(), if !stopped && in_tx.capacity() > 0 => {
                last_heard = Instant::now();
                idle_deadline = last_heard + params.idle_timeout;
                match msg {
                    Some(Ok(Message::Binary(bytes))) => {
                        if bytes.len() % sample_bytes != 0 {
                            return Err(Some(Failure::new(ErrorCode::BadPcm, format!(
                                "{} bytes is not a whole number of {} samples ({sample_bytes} bytes each)",
                                bytes.len(), settings.format.as_str()))));
                        }
                        let now = Instant::now();
                        let start = *t0.get_or_insert(now);
                        audio_bytes += bytes.len() as u64;
                        if settings.pace == Pace::Realtime {
                            let audio_s = audio_bytes as f64 / bytes_per_s;
                            let allowed_s = params.max_rate_factor * (now - start).as_secs_f64() + RATE_BURST_S;
                            if audio_s > allowed_s {
                                return Err(Some(Failure::new(ErrorCode::RateExceeded, format!(
                                    "{audio_s:.2} s of audio in {:.2} s: a realtime stream may send at most {}x real time",
                                    (now - start).as_secs_f64(), params.max_rate_factor))));
                            }
                        }
                        if !bytes.is_empty() {
                            let _ = in_tx.try_send(Input::Pcm(bytes));
                        }
                    }
                    Some(Ok(Message::Text(t))) => match ClientMessage::parse(&t)? {
                        ClientMessage::Affect(a) => { let _ = in_tx.try_send(Input::Affect(a.check()?)); }
                        ClientMessage::Stop => { stopped = true; let _ = in_tx.try_send(Input::Stop); }
                        ClientMessage::Start(_) => return Err(Some(Failure::new(ErrorCode::BadMessage, "`start` twice"))),
                    },
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
                    // The client left: nothing to flush to.
                    Some(Ok(Message::Close(_))) | None => return Ok(()),
                    Some(Err(e)) if is_too_big(&e) => return Err(Some(too_big(params.max_message_bytes))),
                    Some(Err(_)) => return Ok(()),
                }
            }
            _ = ping.tick() => {
                if last_heard.elapsed() > 2 * params.ping_interval && !stopped {
                    return Err(Some(Failure::new(ErrorCode::Timeout, "no pong within two ping intervals")));
                }
                socket.send(Message::Ping(Bytes::new())).await.map_err(|_| None)?;
            }
            _ = sleep_until(idle_deadline), if !stopped => {
                return Err(Some(Failure::new(ErrorCode::Timeout, format!("no message for {:?}", params.idle_timeout))));
            }
        }
    }
}

/// Writes one message to the client and the subscribers.
async fn send(
    socket: &mut WebSocket,
    entry: &super::session::Entry,
    metrics: &super::metrics::Metrics,
    h: Held,
    pace: Pace,
) -> Result<(), Option<Failure>> {
    if pace == Pace::Realtime && h.is_frame {
        metrics.frame_lateness_seconds.observe(
            Instant::now()
                .saturating_duration_since(h.due)
                .as_secs_f64(),
        );
    }
    if h.is_frame {
        entry.frames.fetch_add(1, Ordering::Relaxed);
        metrics.frames_out.inc();
    }
    let _ = entry.broadcast.send(h.text.clone());
    let started = std::time::Instant::now();
    // A failed write means the client is gone: nothing to tell it.
    socket.send(Message::Text(h.text)).await.map_err(|_| None)?;
    metrics
        .frame_send_seconds
        .observe(started.elapsed().as_secs_f64());
    Ok(())
}
