//! `WS /v1/stream`: one client streams PCM in and gets its session's
//! messages back (`proto/stream-v1.md`). Not a stage: it adds no delay of
//! its own beyond `realtime` pacing.
//!
//! One task per connection moves bytes: it reads the client's messages and
//! hands them to the session's job on the worker pool ([`super::workers`]),
//! and writes what the engine produces to the socket and to the
//! subscribers. `realtime`: message
//! of frame `k` leaves at `T0 + t_k + latency`, `T0` being the arrival of
//! the first PCM; `asap`: at once. Backpressure instead of buffering: the
//! connection stops reading the client while it has no input credit left
//! ([`INPUT_CREDITS`]), and stops taking output while [`MAX_HELD`] messages
//! wait for their time, so a fast client is slowed by TCP, not by server
//! memory. Messages that carry nothing (pings, pongs, empty binary
//! messages) are limited too ([`CHATTER_PER_S`]): no audio rate limit sees
//! them.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use futures_util::SinkExt;
use tokio::sync::{mpsc, OwnedSemaphorePermit, Semaphore};
use tokio::time::{sleep_until, timeout, Instant};

use super::engine::Engine;
use super::nats::Nats;
use super::protocol::{ClientMessage, ErrorCode, Failure, Pace, StreamSettings};
use super::session::{Registration, Sessions};
use super::signal::Signal;
use super::vmc::VmcPacket;
use super::workers::{Input, Output, INPUT_CREDITS};
use gestus_core::clock::frame_centre_s;
use gestus_core::retarget::Profile;

/// `realtime` messages held for their time before output is paused.
pub const MAX_HELD: usize = 2048;
/// Audio a `realtime` client may send ahead of the rate limit, seconds.
const RATE_BURST_S: f64 = 1.0;
/// Messages that carry nothing to process (pings, pongs, empty binary
/// messages) a connection may send per second on average, and in a burst
/// ahead of that: a client needs at most a pong per server ping.
pub(crate) const CHATTER_PER_S: f64 = 10.0;
pub(crate) const CHATTER_BURST: f64 = 50.0;

/// Counts a connection's messages that carry nothing (see [`CHATTER_PER_S`]):
/// no audio rate limit sees them, yet each costs a read and a wakeup, and a
/// ping its pong, so a flood of them is refused like audio sent too fast.
pub(crate) struct Chatter {
    since: Instant,
    messages: u64,
}

impl Chatter {
    pub(crate) fn new() -> Self {
        Chatter {
            since: Instant::now(),
            messages: 0,
        }
    }

    /// Counts one such message: `rate_exceeded` once past the limit.
    pub(crate) fn count(&mut self) -> Result<(), Failure> {
        self.messages += 1;
        let elapsed_s = self.since.elapsed().as_secs_f64();
        if self.messages as f64 > CHATTER_BURST + CHATTER_PER_S * elapsed_s {
            return Err(Failure::new(
                ErrorCode::RateExceeded,
                format!(
                    "{} pings, pongs or empty messages in {elapsed_s:.2} s: at most {CHATTER_PER_S} a second (and {CHATTER_BURST} at once)",
                    self.messages
                ),
            ));
        }
        Ok(())
    }
}

/// How long a closing connection waits for the client's close frame.
const CLOSE_WAIT: Duration = Duration::from_secs(2);
/// How long a connection whose input broke stays open after its close frame.
const LINGER: Duration = Duration::from_millis(250);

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
        loop {
            match socket.recv().await {
                Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
                // The input is unreadable (e.g. past an oversized message):
                // give the client a moment to read ours before the reset.
                Some(Err(_)) | None => break tokio::time::sleep(LINGER).await,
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

/// Serves one `/v1/stream` connection from `peer` to the end; logs the
/// session's opening and its end.
pub(crate) async fn serve(
    mut socket: WebSocket,
    sessions: Arc<Sessions>,
    nats: Option<Arc<Nats>>,
    draining: Arc<Signal>,
    peer: SocketAddr,
) {
    match open(&mut socket, &sessions, nats.as_deref()).await {
        Ok((registration, engine, settings)) => {
            let entry = registration.entry.clone();
            tracing::info!(
                id = %entry.id,
                %peer,
                structure = %settings.structure,
                lag_ms = settings.lag_ms,
                pace = settings.pace.as_str(),
                "session opened"
            );
            let result = run(
                &mut socket,
                &sessions,
                registration,
                engine,
                settings,
                draining,
            )
            .await;
            let reason = match &result {
                Ok(end) => end.as_str(),
                Err(Some(f)) => f.code.as_str(),
                Err(None) => "dropped: a write failed or stalled",
            };
            tracing::info!(
                id = %entry.id,
                frames = entry.frames.load(Ordering::Relaxed),
                duration_s = format_args!("{:.3}", entry.opened.elapsed().as_secs_f64()),
                reason,
                "session ended"
            );
            if let Err(Some(f)) = result {
                fail(&mut socket, &sessions, &f).await;
            }
        }
        Err(f) => fail(&mut socket, &sessions, &f).await,
    }
}

/// How a session that did not fail ended.
#[derive(Clone, Copy)]
enum End {
    /// The client sent `stop` and got everything.
    Stopped,
    /// The server's shutdown ended it.
    Shutdown,
    /// The client closed or its connection broke.
    ClientLeft,
}

impl End {
    fn as_str(self) -> &'static str {
        match self {
            End::Stopped => "stopped",
            End::Shutdown => "shutdown",
            End::ClientLeft => "client left",
        }
    }
}

/// Waits for `start`, builds the session and sends `session`.
async fn open(
    socket: &mut WebSocket,
    sessions: &Arc<Sessions>,
    nats: Option<&Nats>,
) -> Result<(Registration, Engine, StreamSettings), Failure> {
    let params = sessions.params();
    let mut chatter = Chatter::new();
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
                Some(Ok(_)) => chatter.count()?,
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
    let vmc_target = match &request.vmc {
        Some(t) => Some(vmc_target(t, &params.vmc_allow).await?),
        None => None,
    };
    if sessions.full() {
        return Err(Failure::new(
            ErrorCode::TooManySessions,
            format!(
                "the server has its maximum of {} sessions",
                params.max_sessions
            ),
        ));
    }
    // The session runs on the model live now to its end, whatever a reload
    // swaps in meanwhile.
    let live = sessions.model();
    // Built here, on the runtime: with the model's tables shared a pipeline
    // is cheap to build, and on the blocking pool a burst of openings would
    // make tokio start (and later stop) a thread for each.
    let mut engine = Engine::new(&live.model, &live.shared, &settings)?;
    let id = sessions.new_id();
    engine.set_vmc(match vmc_target {
        Some(target) => Some(sessions.vmc_stream_to(target, &live)?),
        None => sessions.vmc_stream(&id),
    });
    let message = engine.session_message(&id, &settings, &live.model);
    let registration = sessions.register(id, "stream", settings.clone(), live, message)?;
    engine.set_views(
        registration.entry.views.clone(),
        registration.entry.model.model.clone(),
        settings.skeleton,
    );
    engine.set_recording(registration.entry.record.clone());
    // In the cluster's directory before the client hears the id, so that a
    // subscriber it tells the id to finds the session from any node.
    if let Some(c) = nats {
        // Boxed, so that a single server's stream tasks do not carry the
        // directory write's state.
        Box::pin(c.announce(sessions.info(&registration.entry))).await?;
    }
    if request.record {
        let entry = &registration.entry;
        super::record::start(
            sessions.recordings(),
            &entry.model.model,
            &entry.record,
            &entry.id,
            &entry.settings,
        )
        .map_err(|e| e.failure())?;
    }
    socket
        .send(Message::Text(registration.entry.session_message.clone()))
        .await
        .map_err(|e| Failure::new(ErrorCode::Internal, e.to_string()))?;
    Ok((registration, engine, settings))
}

/// A `start`'s own VMC receiver, `HOST:PORT`, if its address is one the
/// configuration allows (`[vmc] allow`).
async fn vmc_target(target: &str, allow: &[std::net::IpAddr]) -> Result<SocketAddr, Failure> {
    let addr = tokio::net::lookup_host(target)
        .await
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| {
            Failure::new(
                ErrorCode::Unsupported,
                format!("vmc {target:?}: not a HOST:PORT that resolves"),
            )
        })?;
    if !allow.contains(&addr.ip()) {
        return Err(Failure::new(
            ErrorCode::Forbidden,
            format!(
                "vmc {target:?}: {} is not on the server's [vmc] allow list",
                addr.ip()
            ),
        ));
    }
    Ok(addr)
}

fn too_big(limit: usize) -> Failure {
    Failure::new(
        ErrorCode::TooBig,
        format!("message larger than the limit of {limit} bytes"),
    )
}

/// A message waiting for its time.
struct Held {
    due: Instant,
    is_frame: bool,
    text: Utf8Bytes,
    vmc: Option<VmcPacket>,
    /// The frame on other profiles ([`super::views`]).
    alt: Vec<(Profile, Utf8Bytes)>,
}

async fn run(
    socket: &mut WebSocket,
    sessions: &Arc<Sessions>,
    registration: Registration,
    engine: Engine,
    settings: StreamSettings,
    shutdown: Arc<Signal>,
) -> Result<End, Option<Failure>> {
    let params = sessions.params().clone();
    let metrics = sessions.metrics().clone();
    let entry = registration.entry.clone();
    let latency = Duration::from_millis(engine.latency_ms);
    let bytes_per_s =
        settings.format.bytes() as f64 * settings.channels as f64 * settings.sample_rate_hz as f64;
    let (job, mut out_rx) = sessions.workers().start(engine);
    let credits = Arc::new(Semaphore::new(INPUT_CREDITS));
    let mut credit: Option<OwnedSemaphorePermit> = None;

    let mut pace = settings.pace;
    let mut held: VecDeque<Held> = VecDeque::new();
    let mut t0: Option<Instant> = None;
    let mut audio_bytes: u64 = 0;
    // Frames taken from the engine: the next one has this `seq`.
    let mut frames_taken: u64 = 0;
    let mut engine_done = false;
    let mut stopped = false;
    let mut draining = shutdown.fired();
    let (_waiting, mut drain_signal) = shutdown.register();
    let mut last_heard = Instant::now();
    let mut chatter = Chatter::new();
    let mut ping =
        tokio::time::interval_at(Instant::now() + params.ping_interval, params.ping_interval);
    let patience = 2 * params.ping_interval;
    // Both timers live across events: one made per loop would be added to
    // and removed from tokio's timer wheel on every message.
    let wake = sleep_until(Instant::now());
    tokio::pin!(wake);
    let mut wake_armed: Option<Instant> = None;
    let idle = sleep_until(last_heard + params.idle_timeout);
    tokio::pin!(idle);
    if draining {
        job.push(Input::Stop, None);
        stopped = true;
    }

    loop {
        let due_of = |seq: u64| {
            t0.filter(|_| pace == Pace::Realtime)
                .map(|t0| t0 + Duration::from_secs_f64(frame_centre_s(seq)) + latency)
        };
        // `realtime`: output is taken when it is due (the timer), not as it
        // is made, which would wake this task twice per frame; it is
        // awaited only once the next frame is late, the input has run out
        // of credits (they come back with the output), or the stream ends.
        let next_frame_due = due_of(frames_taken);
        let now = Instant::now();
        // Once the next frame is late, its arrival wakes the task instead.
        let wake_at = held
            .front()
            .map(|h| h.due)
            .or(next_frame_due.filter(|&d| d > now));
        if let Some(at) = wake_at.filter(|&at| wake_armed != Some(at)) {
            wake.as_mut().reset(at);
            wake_armed = Some(at);
        }
        let starved = credit.is_none() && credits.available_permits() == 0;
        let take_output = !engine_done
            && held.len() < MAX_HELD
            && (stopped || starved || next_frame_due.is_none_or(|d| d <= now));
        tokio::select! {
            biased;
            _ = &mut drain_signal, if !draining => {
                draining = true;
                pace = Pace::Asap;
                for h in held.iter_mut() {
                    h.due = Instant::now();
                }
                if !stopped {
                    stopped = true;
                    job.push(Input::Stop, None);
                }
            }
            out = out_rx.recv(), if take_output => match out {
                Some(o) => {
                    take(o, &mut held, &mut frames_taken, due_of, &metrics)?;
                    engine_done = drain(&mut out_rx, &mut held, &mut frames_taken, due_of, &metrics)?;
                }
                None => engine_done = true,
            },
            _ = &mut wake, if wake_at.is_some() => {
                wake_armed = None;
                if !engine_done {
                    engine_done = drain(&mut out_rx, &mut held, &mut frames_taken, due_of, &metrics)?;
                }
            }
            c = credits.clone().acquire_owned(), if !stopped && credit.is_none() => credit = c.ok(),
            msg = socket.recv(), if !stopped && credit.is_some() => {
                last_heard = Instant::now();
                match msg {
                    Some(Ok(Message::Binary(bytes))) => {
                        settings.format.check_message(bytes.len())?;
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
                        if bytes.is_empty() {
                            chatter.count()?;
                        } else {
                            job.push(Input::Pcm(bytes), credit.take());
                        }
                    }
                    Some(Ok(Message::Text(t))) => match ClientMessage::parse(&t)? {
                        ClientMessage::Affect(a) => job.push(Input::Affect(a.check()?), credit.take()),
                        ClientMessage::Stop => { stopped = true; job.push(Input::Stop, credit.take()); }
                        ClientMessage::Start(_) => return Err(Some(Failure::new(ErrorCode::BadMessage, "`start` twice"))),
                    },
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => chatter.count()?,
                    // The client left: nothing to flush to.
                    Some(Ok(Message::Close(_))) | None => return Ok(End::ClientLeft),
                    Some(Err(e)) if is_too_big(&e) => return Err(Some(too_big(params.max_message_bytes))),
                    Some(Err(_)) => return Ok(End::ClientLeft),
                }
            }
            _ = ping.tick() => {
                if last_heard.elapsed() > 2 * params.ping_interval && !stopped {
                    return Err(Some(Failure::new(ErrorCode::Timeout, "no pong within two ping intervals")));
                }
                within(patience, &metrics, socket.send(Message::Ping(Bytes::new()))).await?;
            }
            _ = &mut idle, if !stopped => {
                // Moved on lazily: resetting it on every message would cost
                // a timer-wheel update each.
                let deadline = last_heard + params.idle_timeout;
                if deadline > Instant::now() {
                    idle.as_mut().reset(deadline);
                } else {
                    return Err(Some(Failure::new(ErrorCode::Timeout, format!("no message for {:?}", params.idle_timeout))));
                }
            }
        }
        // Everything due leaves in one write.
        let now = Instant::now();
        if held.front().is_some_and(|h| h.due <= now) {
            let write = async {
                while held.front().is_some_and(|h| h.due <= now) {
                    if let Some(h) = held.pop_front() {
                        send(socket, &entry, &metrics, h, pace).await?;
                    }
                }
                socket.flush().await
            };
            within(patience, &metrics, write).await?;
        }
        if engine_done {
            // After `stop`, everything has been sent once its time comes.
            while let Some(h) = held.pop_front() {
                tokio::time::sleep_until(h.due).await;
                let write = async {
                    send(socket, &entry, &metrics, h, pace).await?;
                    socket.flush().await
                };
                within(patience, &metrics, write).await?;
            }
            close(socket, if draining { 1001 } else { 1000 }).await;
            return Ok(if draining {
                End::Shutdown
            } else {
                End::Stopped
            });
        }
    }
}

/// Runs a write, which must finish within `patience`: a client that reads
/// nothing would otherwise hold its connection (and its timers) forever.
/// A failed or stalled write drops the connection: nothing can reach the
/// client to tell it.
async fn within(
    patience: Duration,
    metrics: &super::metrics::Metrics,
    write: impl std::future::Future<Output = Result<(), axum::Error>>,
) -> Result<(), Option<Failure>> {
    match timeout(patience, write).await {
        Ok(written) => written.map_err(|_| None),
        Err(_) => {
            metrics.error(ErrorCode::Timeout);
            tracing::debug!("dropping a stream client that reads nothing");
            Err(None)
        }
    }
}

/// Takes one output of the engine: a message is held for its time.
fn take(
    o: Output,
    held: &mut VecDeque<Held>,
    frames_taken: &mut u64,
    due_of: impl Fn(u64) -> Option<Instant>,
    metrics: &super::metrics::Metrics,
) -> Result<(), Option<Failure>> {
    match o {
        Output::Message(m, made) => {
            metrics
                .frame_queue_seconds
                .observe(made.elapsed().as_secs_f64());
            if m.is_frame {
                *frames_taken = m.seq + 1;
            }
            let due = due_of(m.seq).unwrap_or_else(Instant::now);
            held.push_back(Held {
                due,
                is_frame: m.is_frame,
                text: m.text.into(),
                vmc: m.vmc,
                alt: m.alt.into_iter().map(|(p, t)| (p, t.into())).collect(),
            });
        }
        Output::Credit(c) => drop(c),
        Output::Failed(f) => return Err(Some(f)),
    }
    Ok(())
}

/// Takes whatever output is ready without waiting; whether the engine is
/// done (its channel closed).
fn drain(
    out_rx: &mut mpsc::UnboundedReceiver<Output>,
    held: &mut VecDeque<Held>,
    frames_taken: &mut u64,
    due_of: impl Fn(u64) -> Option<Instant> + Copy,
    metrics: &super::metrics::Metrics,
) -> Result<bool, Option<Failure>> {
    while held.len() < MAX_HELD {
        match out_rx.try_recv() {
            Ok(o) => take(o, held, frames_taken, due_of, metrics)?,
            Err(mpsc::error::TryRecvError::Empty) => return Ok(false),
            Err(mpsc::error::TryRecvError::Disconnected) => return Ok(true),
        }
    }
    Ok(false)
}

/// Queues one message for the client (the caller flushes: messages due
/// together leave in one write) and sends it to the subscribers.
async fn send(
    socket: &mut WebSocket,
    entry: &super::session::Entry,
    metrics: &super::metrics::Metrics,
    h: Held,
    pace: Pace,
) -> Result<(), axum::Error> {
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
    if let Some(p) = h.vmc {
        p.send();
    }
    entry.views.send(h.is_frame, &h.text, &h.alt);
    let _ = entry.broadcast.send(h.text.clone());
    let started = std::time::Instant::now();
    socket.feed(Message::Text(h.text)).await?;
    metrics
        .frame_send_seconds
        .observe(started.elapsed().as_secs_f64());
    Ok(())
}
