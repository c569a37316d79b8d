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
use std::pin::Pin;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket};
use futures_util::SinkExt;
use tokio::sync::{mpsc, OwnedSemaphorePermit, Semaphore};
use tokio::time::{sleep_until, timeout, Instant, Sleep};

use super::engine::Engine;
use super::metrics::Metrics;
use super::nats::Nats;
use super::outgoing::Outgoing;
use super::protocol::{close_code, ClientMessage, ErrorCode, Failure, Pace, StreamSettings};
use super::session::{Entry, Registration, Sessions};
use super::settings::ServerParams;
use super::signal::Signal;
use super::socket::{close, fail, is_too_big, Chatter};
use super::workers::{Input, JobHandle, Output, INPUT_CREDITS};
use gestus_core::clock::frame_centre_s;

/// `realtime` messages held for their time before output is paused.
pub const MAX_HELD: usize = 2048;
/// Audio a `realtime` client may send ahead of the rate limit, seconds.
const RATE_BURST_S: f64 = 1.0;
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
            let exit = run(
                &mut socket,
                &sessions,
                registration,
                engine,
                settings,
                draining,
            )
            .await;
            tracing::info!(
                id = %entry.id,
                frames = entry.frames.load(Ordering::Relaxed),
                duration_s = format_args!("{:.3}", entry.opened.elapsed().as_secs_f64()),
                reason = exit.as_str(),
                "session ended"
            );
            if let Exit::Failed(f) = exit {
                fail(&mut socket, &sessions, &f).await;
            }
        }
        Err(f) => fail(&mut socket, &sessions, &f).await,
    }
}

/// How a stream's task ends.
enum Exit {
    /// The session is over; the client has everything it will get.
    Ended(End),
    /// The session failed: the client is sent `error` and its close code.
    Failed(Failure),
    /// A write failed or stalled: nothing can reach the client any more.
    Dropped,
}

impl Exit {
    fn as_str(&self) -> &'static str {
        match self {
            Exit::Ended(end) => end.as_str(),
            Exit::Failed(f) => f.code.as_str(),
            Exit::Dropped => "dropped: a write failed or stalled",
        }
    }
}

impl From<Failure> for Exit {
    fn from(f: Failure) -> Self {
        Exit::Failed(f)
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

/// One event's handling: `Err` ends the stream with that exit.
type Step = Result<(), Exit>;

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
    message: Outgoing<Utf8Bytes>,
}

/// One stream's state between events: the pacing of its output, the
/// client's input and its limits. The event loop is [`run`]; each event
/// has a method.
struct Stream<'a> {
    socket: &'a mut WebSocket,
    params: &'a ServerParams,
    metrics: Arc<Metrics>,
    entry: Arc<Entry>,
    settings: StreamSettings,
    job: JobHandle,
    output: mpsc::UnboundedReceiver<Output>,
    /// Input credits: one is taken for each message read from the client
    /// and comes back with its output ([`INPUT_CREDITS`]).
    credits: Arc<Semaphore>,
    credit: Option<OwnedSemaphorePermit>,
    latency: Duration,
    bytes_per_s: f64,
    /// `asap` once the server drains, whatever the client asked.
    pace: Pace,
    held: VecDeque<Held>,
    /// When the first PCM came: the time base of `realtime` pacing.
    t0: Option<Instant>,
    audio_bytes: u64,
    /// Frames taken from the engine: the next one has this `seq`.
    frames_taken: u64,
    engine_done: bool,
    stopped: bool,
    draining: bool,
    last_heard: Instant,
    chatter: Chatter,
    /// How long a write may take, and a ping its pong.
    patience: Duration,
}

async fn run(
    socket: &mut WebSocket,
    sessions: &Arc<Sessions>,
    registration: Registration,
    engine: Engine,
    settings: StreamSettings,
    shutdown: Arc<Signal>,
) -> Exit {
    let params = sessions.params();
    let latency = Duration::from_millis(engine.latency_ms);
    let (job, output) = sessions.workers().start(engine);
    let mut s = Stream {
        socket,
        params,
        metrics: sessions.metrics().clone(),
        entry: registration.entry.clone(),
        latency,
        bytes_per_s: settings.format.bytes() as f64
            * settings.channels as f64
            * settings.sample_rate_hz as f64,
        pace: settings.pace,
        settings,
        job,
        output,
        credits: Arc::new(Semaphore::new(INPUT_CREDITS)),
        credit: None,
        held: VecDeque::new(),
        t0: None,
        audio_bytes: 0,
        frames_taken: 0,
        engine_done: false,
        stopped: false,
        draining: shutdown.fired(),
        last_heard: Instant::now(),
        chatter: Chatter::new(),
        patience: 2 * params.ping_interval,
    };
    match s.event_loop(&shutdown).await {
        Ok(()) => unreachable!("the loop ends only with an exit"),
        Err(exit) => exit,
    }
}

impl Stream<'_> {
    /// Waits for events and handles each, until one ends the stream.
    async fn event_loop(&mut self, shutdown: &Arc<Signal>) -> Step {
        let (_waiting, mut drain_signal) = shutdown.register();
        let mut ping = tokio::time::interval_at(
            Instant::now() + self.params.ping_interval,
            self.params.ping_interval,
        );
        // Both timers live across events: one made per loop would be added
        // to and removed from tokio's timer wheel on every message.
        let wake = sleep_until(Instant::now());
        tokio::pin!(wake);
        let mut wake_armed: Option<Instant> = None;
        let idle = sleep_until(self.last_heard + self.params.idle_timeout);
        tokio::pin!(idle);
        if self.draining {
            self.stop(None);
        }
        loop {
            // `realtime`: output is taken when it is due (the timer), not
            // as it is made, which would wake this task twice per frame; it
            // is awaited only once the next frame is late, the input has
            // run out of credits (they come back with the output), or the
            // stream ends.
            let next_frame_due = self.due_of(self.frames_taken);
            let now = Instant::now();
            // Once the next frame is late, its arrival wakes the task instead.
            let wake_at = self
                .held
                .front()
                .map(|h| h.due)
                .or(next_frame_due.filter(|&d| d > now));
            if let Some(at) = wake_at.filter(|&at| wake_armed != Some(at)) {
                wake.as_mut().reset(at);
                wake_armed = Some(at);
            }
            let starved = self.credit.is_none() && self.credits.available_permits() == 0;
            let take_output = !self.engine_done
                && self.held.len() < MAX_HELD
                && (self.stopped || starved || next_frame_due.is_none_or(|d| d <= now));
            let reading = !self.stopped && self.credit.is_some();
            let waiting_for_credit = !self.stopped && self.credit.is_none();
            tokio::select! {
                biased;
                _ = &mut drain_signal, if !self.draining => self.on_drain(),
                out = self.output.recv(), if take_output => self.on_output(out)?,
                _ = &mut wake, if wake_at.is_some() => {
                    wake_armed = None;
                    self.on_wake()?;
                }
                c = self.credits.clone().acquire_owned(), if waiting_for_credit => self.credit = c.ok(),
                msg = self.socket.recv(), if reading => self.on_client(msg)?,
                _ = ping.tick() => self.on_ping().await?,
                _ = &mut idle, if !self.stopped => self.on_idle(idle.as_mut())?,
            }
            self.send_due().await?;
            if self.engine_done {
                return Err(self.finish().await);
            }
        }
    }

    /// When a message of frame `seq` is due: `None` at once (`asap`, or
    /// before the first PCM).
    fn due_of(&self, seq: u64) -> Option<Instant> {
        self.t0
            .filter(|_| self.pace == Pace::Realtime)
            .map(|t0| t0 + Duration::from_secs_f64(frame_centre_s(seq)) + self.latency)
    }

    /// Asks the engine for the end of the stream, once.
    fn stop(&mut self, credit: Option<OwnedSemaphorePermit>) {
        if !self.stopped {
            self.stopped = true;
            self.job.push(Input::Stop, credit);
        }
    }

    /// The server drains: everything goes out at once, and the stream ends.
    fn on_drain(&mut self) {
        self.draining = true;
        self.pace = Pace::Asap;
        let now = Instant::now();
        for h in self.held.iter_mut() {
            h.due = now;
        }
        self.stop(None);
    }

    fn on_output(&mut self, out: Option<Output>) -> Step {
        match out {
            Some(o) => {
                self.take(o)?;
                self.drain_output()
            }
            None => {
                self.engine_done = true;
                Ok(())
            }
        }
    }

    fn on_wake(&mut self) -> Step {
        if self.engine_done {
            return Ok(());
        }
        self.drain_output()
    }

    /// Takes whatever output is ready without waiting; notes when the
    /// engine is done (its channel closed).
    fn drain_output(&mut self) -> Step {
        while self.held.len() < MAX_HELD {
            match self.output.try_recv() {
                Ok(o) => self.take(o)?,
                Err(mpsc::error::TryRecvError::Empty) => return Ok(()),
                Err(mpsc::error::TryRecvError::Disconnected) => {
                    self.engine_done = true;
                    return Ok(());
                }
            }
        }
        Ok(())
    }

    /// Takes one output of the engine: a message is held for its time.
    fn take(&mut self, o: Output) -> Step {
        match o {
            Output::Message(m, made) => {
                self.metrics
                    .frame_queue_seconds
                    .observe(made.elapsed().as_secs_f64());
                if let Outgoing::Frame { seq, .. } = m {
                    self.frames_taken = seq + 1;
                }
                let due = self.due_of(m.seq()).unwrap_or_else(Instant::now);
                self.held.push_back(Held {
                    due,
                    message: m.into_bytes(),
                });
            }
            Output::Credit(c) => drop(c),
            Output::Failed(f) => return Err(Exit::Failed(f)),
        }
        Ok(())
    }

    /// A message from the client: PCM, `affect`, `stop`, or a control frame.
    fn on_client(&mut self, msg: Option<Result<Message, axum::Error>>) -> Step {
        self.last_heard = Instant::now();
        match msg {
            Some(Ok(Message::Binary(bytes))) => self.on_pcm(bytes),
            Some(Ok(Message::Text(t))) => match ClientMessage::parse(&t)? {
                ClientMessage::Affect(a) => {
                    self.job.push(Input::Affect(a.check()?), self.credit.take());
                    Ok(())
                }
                ClientMessage::Stop => {
                    let credit = self.credit.take();
                    self.stop(credit);
                    Ok(())
                }
                ClientMessage::Start(_) => {
                    Err(Failure::new(ErrorCode::BadMessage, "`start` twice").into())
                }
            },
            Some(Ok(Message::Ping(_) | Message::Pong(_))) => Ok(self.chatter.count()?),
            // The client left: nothing to flush to.
            Some(Ok(Message::Close(_))) | None => Err(Exit::Ended(End::ClientLeft)),
            Some(Err(e)) if is_too_big(&e) => Err(too_big(self.params.max_message_bytes).into()),
            Some(Err(_)) => Err(Exit::Ended(End::ClientLeft)),
        }
    }

    /// PCM: checked against the format and, `realtime`, the rate limit.
    fn on_pcm(&mut self, bytes: Bytes) -> Step {
        self.settings.format.check_message(bytes.len())?;
        let now = Instant::now();
        let start = *self.t0.get_or_insert(now);
        self.audio_bytes += bytes.len() as u64;
        if self.settings.pace == Pace::Realtime {
            let audio_s = self.audio_bytes as f64 / self.bytes_per_s;
            let elapsed_s = (now - start).as_secs_f64();
            let allowed_s = self.params.max_rate_factor * elapsed_s + RATE_BURST_S;
            if audio_s > allowed_s {
                return Err(Failure::new(
                    ErrorCode::RateExceeded,
                    format!(
                        "{audio_s:.2} s of audio in {elapsed_s:.2} s: a realtime stream may send at most {}x real time",
                        self.params.max_rate_factor
                    ),
                )
                .into());
            }
        }
        if bytes.is_empty() {
            self.chatter.count()?;
        } else {
            self.job.push(Input::Pcm(bytes), self.credit.take());
        }
        Ok(())
    }

    async fn on_ping(&mut self) -> Step {
        if self.last_heard.elapsed() > self.patience && !self.stopped {
            return Err(
                Failure::new(ErrorCode::Timeout, "no pong within two ping intervals").into(),
            );
        }
        let ping = self.socket.send(Message::Ping(Bytes::new()));
        within(self.patience, &self.metrics, ping).await
    }

    /// The idle timer: moved on lazily, as resetting it on every message
    /// would cost a timer-wheel update each.
    fn on_idle(&mut self, idle: Pin<&mut Sleep>) -> Step {
        let deadline = self.last_heard + self.params.idle_timeout;
        if deadline > Instant::now() {
            idle.reset(deadline);
            Ok(())
        } else {
            Err(Failure::new(
                ErrorCode::Timeout,
                format!("no message for {:?}", self.params.idle_timeout),
            )
            .into())
        }
    }

    /// Everything due leaves in one write.
    async fn send_due(&mut self) -> Step {
        let now = Instant::now();
        if self.held.front().is_none_or(|h| h.due > now) {
            return Ok(());
        }
        let Stream {
            socket,
            metrics,
            entry,
            held,
            pace,
            patience,
            ..
        } = self;
        let write = async {
            while held.front().is_some_and(|h| h.due <= now) {
                if let Some(h) = held.pop_front() {
                    send(socket, entry, metrics, h, *pace).await?;
                }
            }
            socket.flush().await
        };
        within(*patience, metrics, write).await
    }

    /// After `stop`, everything is sent once its time comes; then the
    /// closing handshake.
    async fn finish(&mut self) -> Exit {
        while let Some(h) = self.held.pop_front() {
            tokio::time::sleep_until(h.due).await;
            let write = async {
                send(self.socket, &self.entry, &self.metrics, h, self.pace).await?;
                self.socket.flush().await
            };
            if let Err(exit) = within(self.patience, &self.metrics, write).await {
                return exit;
            }
        }
        let (code, end) = if self.draining {
            (close_code::GOING_AWAY, End::Shutdown)
        } else {
            (close_code::NORMAL, End::Stopped)
        };
        close(self.socket, code).await;
        Exit::Ended(end)
    }
}

/// Runs a write, which must finish within `patience`: a client that reads
/// nothing would otherwise hold its connection (and its timers) forever.
/// A failed or stalled write drops the connection: nothing can reach the
/// client to tell it.
async fn within(
    patience: Duration,
    metrics: &Metrics,
    write: impl std::future::Future<Output = Result<(), axum::Error>>,
) -> Step {
    match timeout(patience, write).await {
        Ok(written) => written.map_err(|_| Exit::Dropped),
        Err(_) => {
            metrics.error(ErrorCode::Timeout);
            tracing::debug!("dropping a stream client that reads nothing");
            Err(Exit::Dropped)
        }
    }
}

/// Queues one message for the client (the caller flushes: messages due
/// together leave in one write) and sends it to the subscribers.
async fn send(
    socket: &mut WebSocket,
    entry: &Entry,
    metrics: &Metrics,
    h: Held,
    pace: Pace,
) -> Result<(), axum::Error> {
    if let Outgoing::Frame { vmc, .. } = &h.message {
        if pace == Pace::Realtime {
            metrics.frame_lateness_seconds.observe(
                Instant::now()
                    .saturating_duration_since(h.due)
                    .as_secs_f64(),
            );
        }
        entry.frames.fetch_add(1, Ordering::Relaxed);
        metrics.frames_out.inc();
        if let Some(p) = vmc {
            p.send();
        }
    }
    entry.views.send(&h.message);
    let (Outgoing::Frame { text, .. } | Outgoing::Message { text, .. }) = h.message;
    let _ = entry.broadcast.send(text.clone());
    let started = std::time::Instant::now();
    socket.feed(Message::Text(text)).await?;
    metrics
        .frame_send_seconds
        .observe(started.elapsed().as_secs_f64());
    Ok(())
}
