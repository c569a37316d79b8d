//! Sessions: the registry of live sessions, the per-session engine that
//! runs the synchronous [`Pipeline`] and turns its output into protocol
//! messages, and the in-process [`LocalSession`] (the microphone's seam).
//! Delay: the pipeline's (prosody look-ahead + decoder lag); the engine adds
//! none.
//!
//! Threads: a WebSocket stream's engine runs on the server's pool of
//! workers ([`super::workers`] says why a pool, and how it stays fair), so
//! the async workers only move bytes. A [`LocalSession`] runs its engine on
//! the caller's thread.
//!
//! Allocation: the engine allocates in `new` (the pipeline) and then only
//! serialises: one `String` per outgoing message.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::extract::ws::Utf8Bytes;
use serde::Serialize;
use tokio::sync::{broadcast, Notify};

use super::metrics::Metrics;
use super::protocol::{
    to_json, AffectMessage, EndMessage, ErrorCode, Failure, Pace, SampleFormat, SegmentMessage,
    SessionMessage, SkeletonMessage, StreamSettings,
};
use super::workers::Workers;
use crate::animation::Frame;
use crate::audio::AudioError;
use crate::clock::{frame_centre_s, FPS, HOP_S};
use crate::config::ServerParams;
use crate::model::Model;
use crate::pipeline::{
    ClientAffect, FrameContext, Pipeline, PipelineConfig, PipelineError, SharedModel,
};

/// An `affect` message goes out every this many frames (5 per second).
const AFFECT_EVERY_FRAMES: u64 = 8;

/// One outgoing message: the `seq` of the frame it belongs to and its JSON.
pub(crate) struct Outgoing {
    pub seq: u64,
    pub is_frame: bool,
    pub text: String,
}

/// A session's synthesis: the pipeline plus the protocol's view of it.
pub(crate) struct Engine {
    pipeline: Pipeline,
    format: SampleFormat,
    channels: usize,
    sample_rate_hz: u32,
    pcm: Vec<f32>,
    tracker: Tracker,
    pub latency_ms: u64,
    pub lookahead_ms: u64,
}

/// Turns frames into `segment`, `frame` and `affect` messages.
struct Tracker {
    open: Option<OpenSegment>,
    frames: u64,
}

#[derive(Clone, Copy)]
struct OpenSegment {
    class: usize,
    start: u64,
    predicted_frames: u64,
}

fn pipeline_failure(e: PipelineError) -> Failure {
    match e {
        PipelineError::Audio(e @ AudioError::NonFinite { .. }) => {
            Failure::new(ErrorCode::BadSamples, e.to_string())
        }
        e => Failure::new(ErrorCode::Internal, e.to_string()),
    }
}

impl Engine {
    /// An engine for a checked stream (`unsupported` if the model or the
    /// audio stage refuses the settings).
    pub fn new(
        model: &Model,
        shared: &SharedModel,
        settings: &StreamSettings,
    ) -> Result<Self, Failure> {
        let lag_frames = (settings.lag_ms as usize).div_ceil((HOP_S * 1000.0) as usize);
        let config = PipelineConfig {
            sample_rate_hz: settings.sample_rate_hz,
            channels: settings.channels,
            structure: settings.structure,
            lag_frames,
            affect: settings.affect,
        };
        let pipeline = Pipeline::with_shared(model, shared, &config).map_err(|e| match e {
            PipelineError::Audio(_) | PipelineError::Model(_) => {
                Failure::new(ErrorCode::Unsupported, e.to_string())
            }
            e => Failure::new(ErrorCode::Internal, e.to_string()),
        })?;
        let hop_ms = HOP_S * 1000.0;
        let delay_ms = pipeline.delay_frames() as f64 * hop_ms;
        // Frames are due one frame (or one resampler chunk, if longer)
        // after the audio that completes them.
        let slack_ms = (pipeline.input_buffering_s() * 1000.0).max(hop_ms);
        let lookahead_frames = pipeline.delay_frames() - lag_frames;
        Ok(Engine {
            latency_ms: (delay_ms + slack_ms).ceil() as u64,
            lookahead_ms: (lookahead_frames as f64 * hop_ms) as u64,
            pipeline,
            format: settings.format,
            channels: settings.channels as usize,
            sample_rate_hz: settings.sample_rate_hz,
            pcm: Vec::new(),
            tracker: Tracker {
                open: None,
                frames: 0,
            },
        })
    }

    /// Audio seconds in `bytes` of PCM.
    pub fn audio_s(&self, bytes: usize) -> f64 {
        (bytes / self.format.bytes()) as f64 / (self.channels as f64 * self.sample_rate_hz as f64)
    }

    /// Bytes of PCM in `seconds` of audio: a whole number of sample
    /// frames, at least one.
    pub fn bytes_in(&self, seconds: f64) -> usize {
        let frame_bytes = self.format.bytes() * self.channels;
        ((seconds * self.sample_rate_hz as f64) as usize).max(1) * frame_bytes
    }

    /// Pushes PCM in the stream's format (a whole number of samples: the
    /// connection checks that).
    pub fn push_bytes(
        &mut self,
        bytes: &[u8],
        emit: &mut impl FnMut(Outgoing),
    ) -> Result<(), Failure> {
        let mut pcm = std::mem::take(&mut self.pcm);
        pcm.clear();
        match self.format {
            SampleFormat::S16le => pcm.extend(
                bytes
                    .chunks_exact(2)
                    .map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0),
            ),
            SampleFormat::F32le => pcm.extend(
                bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            ),
        }
        let result = self.push_f32(&pcm, emit);
        self.pcm = pcm;
        result
    }

    pub fn push_f32(
        &mut self,
        pcm: &[f32],
        emit: &mut impl FnMut(Outgoing),
    ) -> Result<(), Failure> {
        let Engine {
            pipeline, tracker, ..
        } = self;
        pipeline
            .push_f32_with(pcm, &mut |f, cx| tracker.on_frame(f, cx, emit))
            .map_err(pipeline_failure)
    }

    pub fn set_affect(&mut self, affect: Option<ClientAffect>) {
        self.pipeline.set_affect(affect);
    }

    /// Ends the stream: the tail of frames, the last segment, then `end`.
    pub fn finish(&mut self, emit: &mut impl FnMut(Outgoing)) -> Result<(), Failure> {
        let Engine {
            pipeline, tracker, ..
        } = self;
        pipeline
            .finish_with(&mut |f, cx| tracker.on_frame(f, cx, emit))
            .map_err(pipeline_failure)?;
        let seq = tracker.frames.saturating_sub(1);
        if let Some(open) = tracker.open.take() {
            emit(tracker.segment(open, tracker.frames - open.start, true, seq));
        }
        emit(Outgoing {
            seq,
            is_frame: false,
            text: to_json(&EndMessage {
                r#type: "end",
                frames: tracker.frames,
            }),
        });
        Ok(())
    }

    /// The `session` message for session `id`.
    pub fn session_message(&self, id: &str, settings: &StreamSettings, model: &Model) -> String {
        to_json(&SessionMessage {
            r#type: "session",
            id,
            fps: FPS,
            latency_ms: self.latency_ms,
            lag_ms: settings.lag_ms,
            lookahead_ms: self.lookahead_ms,
            pace: settings.pace.as_str(),
            structure: settings.structure.to_string(),
            sample_rate: settings.sample_rate_hz,
            format: settings.format.as_str(),
            channels: settings.channels,
            skeleton: SkeletonMessage::new(&model.skeleton),
        })
    }
}

impl Tracker {
    fn segment(&self, s: OpenSegment, duration: u64, committed: bool, seq: u64) -> Outgoing {
        Outgoing {
            seq,
            is_frame: false,
            text: to_json(&SegmentMessage {
                r#type: "segment",
                class: s.class,
                start: s.start,
                t: frame_centre_s(s.start),
                duration,
                committed,
            }),
        }
    }

    fn on_frame(&mut self, f: &Frame, cx: &FrameContext, emit: &mut impl FnMut(Outgoing)) {
        let seq = f.seq;
        let predicted = |start: u64| seq - start + 1 + cx.remaining_frames.max(0.0).round() as u64;
        match self.open {
            Some(mut open) if open.class == f.class => {
                let p = predicted(open.start);
                if p != open.predicted_frames {
                    open.predicted_frames = p;
                    self.open = Some(open);
                    emit(self.segment(open, p, false, seq));
                }
            }
            previous => {
                if let Some(done) = previous {
                    emit(self.segment(done, seq - done.start, true, seq));
                }
                let open = OpenSegment {
                    class: f.class,
                    start: seq,
                    predicted_frames: predicted(seq),
                };
                self.open = Some(open);
                emit(self.segment(open, open.predicted_frames, false, seq));
            }
        }
        emit(Outgoing {
            seq,
            is_frame: true,
            text: to_json(f),
        });
        if seq % AFFECT_EVERY_FRAMES == 0 {
            emit(Outgoing {
                seq,
                is_frame: false,
                text: to_json(&AffectMessage {
                    r#type: "affect",
                    seq,
                    t: f.t_s,
                    affect: cx.affect,
                    estimate: cx.estimate,
                }),
            });
        }
        self.frames = seq + 1;
    }
}

/// A live session as the registry holds it.
pub(crate) struct Entry {
    pub id: String,
    pub source: &'static str,
    pub settings: StreamSettings,
    pub opened: Instant,
    pub frames: AtomicU64,
    pub subscribers: AtomicUsize,
    pub broadcast: broadcast::Sender<Utf8Bytes>,
    pub session_message: Utf8Bytes,
}

/// A live session, as `GET /v1/sessions` lists it.
#[derive(Clone, Debug, Serialize)]
pub struct SessionInfo {
    pub id: String,
    /// `"stream"` (a `/v1/stream` client) or `"local"` (in-process, e.g. the microphone).
    pub source: &'static str,
    pub pace: &'static str,
    pub structure: String,
    pub sample_rate: u32,
    pub frames: u64,
    pub subscribers: usize,
    pub age_s: f64,
}

/// The live sessions of one server.
pub struct Sessions {
    model: Arc<Model>,
    /// The model's read-only tables, one copy for every session.
    shared: Arc<SharedModel>,
    workers: Workers,
    params: Arc<ServerParams>,
    metrics: Arc<Metrics>,
    live: Mutex<HashMap<String, Arc<Entry>>>,
    next_id: AtomicU64,
    emptied: Notify,
}

/// Removes its session from the registry when dropped.
pub(crate) struct Registration {
    sessions: Arc<Sessions>,
    pub entry: Arc<Entry>,
}

impl Drop for Registration {
    fn drop(&mut self) {
        let empty = {
            let mut live = self.sessions.lock();
            live.remove(&self.entry.id);
            live.is_empty()
        };
        self.sessions.metrics.sessions.dec();
        if empty {
            self.sessions.emptied.notify_waiters();
        }
    }
}

impl Sessions {
    pub(crate) fn new(
        model: Arc<Model>,
        params: Arc<ServerParams>,
        metrics: Arc<Metrics>,
    ) -> Result<Self, super::ServerError> {
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
        let shared = SharedModel::new(&model)?;
        // Every class pair's unit-selection bounds (131 ms of CPU at M = 40),
        // off the start-up path and off the first sessions' frames; a
        // session that needs one meanwhile waits for it.
        let pool = shared.pool().clone();
        std::thread::Builder::new()
            .name("gestus-warm".into())
            .spawn(move || crate::animation::fill_transition_bounds(&pool))?;
        Ok(Sessions {
            workers: Workers::new(threads, metrics.clone())?,
            shared,
            model,
            params,
            metrics,
            live: Mutex::new(HashMap::new()),
            next_id: AtomicU64::new(1),
            emptied: Notify::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<String, Arc<Entry>>> {
        // A panic elsewhere while holding the lock leaves the map intact.
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn model(&self) -> &Arc<Model> {
        &self.model
    }

    pub(crate) fn shared(&self) -> &Arc<SharedModel> {
        &self.shared
    }

    pub(crate) fn params(&self) -> &ServerParams {
        &self.params
    }

    /// The threads that run the stream sessions' engines.
    pub(crate) fn workers(&self) -> &Workers {
        &self.workers
    }

    pub(crate) fn metrics(&self) -> &Arc<Metrics> {
        &self.metrics
    }

    /// Live sessions.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether another session would exceed the limit.
    pub(crate) fn full(&self) -> bool {
        self.len() >= self.params.max_sessions
    }

    /// A fresh session id.
    pub(crate) fn new_id(&self) -> String {
        let n = self.next_id.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        format!("s{n}-{nanos:08x}")
    }

    /// Registers a session under `id`.
    pub(crate) fn register(
        self: &Arc<Self>,
        id: String,
        source: &'static str,
        settings: StreamSettings,
        session_message: String,
    ) -> Result<Registration, Failure> {
        let (broadcast, _) = broadcast::channel(self.params.subscriber_queue);
        let entry = Arc::new(Entry {
            id: id.clone(),
            source,
            settings,
            opened: Instant::now(),
            frames: AtomicU64::new(0),
            subscribers: AtomicUsize::new(0),
            broadcast,
            session_message: session_message.into(),
        });
        {
            let mut live = self.lock();
            if live.len() >= self.params.max_sessions {
                return Err(Failure::new(
                    ErrorCode::TooManySessions,
                    format!(
                        "the server has its maximum of {} sessions",
                        self.params.max_sessions
                    ),
                ));
            }
            if live.contains_key(&id) {
                return Err(Failure::new(
                    ErrorCode::BadMessage,
                    format!("a session named {id:?} is already live"),
                ));
            }
            live.insert(id, entry.clone());
        }
        self.metrics.sessions.inc();
        self.metrics.sessions_opened.inc();
        Ok(Registration {
            sessions: self.clone(),
            entry,
        })
    }

    /// The `session` message and a receiver of session `id`'s messages.
    pub(crate) fn subscribe(
        &self,
        id: &str,
    ) -> Option<(Utf8Bytes, broadcast::Receiver<Utf8Bytes>, Arc<Entry>)> {
        let live = self.lock();
        let e = live.get(id)?;
        Some((
            e.session_message.clone(),
            e.broadcast.subscribe(),
            e.clone(),
        ))
    }

    /// The live sessions, oldest first.
    pub fn list(&self) -> Vec<SessionInfo> {
        let mut v: Vec<_> = self
            .lock()
            .values()
            .map(|e| {
                (
                    e.opened,
                    SessionInfo {
                        id: e.id.clone(),
                        source: e.source,
                        pace: e.settings.pace.as_str(),
                        structure: e.settings.structure.to_string(),
                        sample_rate: e.settings.sample_rate_hz,
                        frames: e.frames.load(Ordering::Relaxed),
                        subscribers: e.subscribers.load(Ordering::Relaxed),
                        age_s: e.opened.elapsed().as_secs_f64(),
                    },
                )
            })
            .collect();
        v.sort_by_key(|(opened, _)| *opened);
        v.into_iter().map(|(_, i)| i).collect()
    }

    /// Waits until no session is live.
    pub(crate) async fn wait_empty(&self) {
        loop {
            let notified = self.emptied.notified();
            if self.is_empty() {
                return;
            }
            notified.await;
        }
    }

    /// Opens a session named `name` fed in-process (the microphone): its
    /// subscribers connect to `/v1/sessions/{name}/frames`. Frames are
    /// paced as a `realtime` stream's ([`LocalSession`]); the server's
    /// default lag and structure apply.
    pub fn open_local(
        self: &Arc<Self>,
        name: &str,
        sample_rate_hz: u32,
        channels: u16,
    ) -> Result<LocalSession, Failure> {
        let settings = StreamSettings {
            sample_rate_hz,
            format: SampleFormat::F32le,
            channels,
            pace: Pace::Realtime,
            lag_ms: self.params.lag_ms,
            structure: self.params.structure,
            affect: None,
        };
        let engine = Engine::new(&self.model, &self.shared, &settings)?;
        let message = engine.session_message(name, &settings, &self.model);
        let registration = self.register(name.to_string(), "local", settings, message)?;
        Ok(LocalSession {
            engine,
            registration,
            failed: None,
            t0: None,
            held: VecDeque::new(),
        })
    }
}

/// A session fed from this process (see [`Sessions::open_local`]). Not
/// async: call it from a plain thread (e.g. the one draining the
/// microphone's ring buffer). Dropping it ends the session.
///
/// Paced as a `realtime` stream: a message of frame `k` goes out at
/// `T0 + t_k + latency`, `T0` being the first push, on the first
/// [`LocalSession::push_f32`] or [`LocalSession::publish_due`] call after
/// that time (the microphone's thread calls one every few milliseconds).
pub struct LocalSession {
    engine: Engine,
    registration: Registration,
    failed: Option<Failure>,
    t0: Option<Instant>,
    held: VecDeque<(Instant, Outgoing)>,
}

impl LocalSession {
    /// The session's id (its name).
    pub fn id(&self) -> &str {
        &self.registration.entry.id
    }

    /// The end-to-end latency the session's `session` message states, ms.
    pub fn latency_ms(&self) -> u64 {
        self.engine.latency_ms
    }

    /// Pushes interleaved `f32` PCM; its frames go to the subscribers when
    /// due. After an error (NaN samples), the session is over: every later
    /// call returns it.
    pub fn push_f32(&mut self, pcm: &[f32]) -> Result<(), Failure> {
        if let Some(f) = &self.failed {
            return Err(f.clone());
        }
        let LocalSession {
            engine,
            registration,
            failed,
            t0,
            held,
        } = self;
        let metrics = registration.sessions.metrics.clone();
        let started = Instant::now();
        let t0 = *t0.get_or_insert(started);
        let latency = Duration::from_millis(engine.latency_ms);
        let result = engine.push_f32(pcm, &mut |m| {
            held.push_back((
                t0 + Duration::from_secs_f64(frame_centre_s(m.seq)) + latency,
                m,
            ))
        });
        metrics.pipeline(
            pcm.len() as f64 / (engine.channels as f64 * engine.sample_rate_hz as f64),
            started.elapsed(),
        );
        if let Err(f) = &result {
            let _ = registration.entry.broadcast.send(f.to_json().into());
            *failed = Some(f.clone());
        }
        self.publish_due();
        result
    }

    /// Sends the messages whose time has come.
    pub fn publish_due(&mut self) {
        let now = Instant::now();
        while self.held.front().is_some_and(|(due, _)| *due <= now) {
            if let Some((_, m)) = self.held.pop_front() {
                publish(&self.registration.entry, m);
            }
        }
    }

    /// Ends the session: the remaining frames and `end` go out at once (it
    /// ends when the capture or the server stops, with nothing left to pace
    /// against); the session leaves the registry.
    pub fn finish(mut self) -> Result<(), Failure> {
        if let Some(f) = self.failed.take() {
            return Err(f);
        }
        let held = &mut self.held;
        self.engine
            .finish(&mut |m| held.push_back((Instant::now(), m)))?;
        for (_, m) in self.held.drain(..) {
            publish(&self.registration.entry, m);
        }
        Ok(())
    }
}

/// Sends a message to a session's subscribers (none listening is fine).
fn publish(entry: &Entry, m: Outgoing) {
    if m.is_frame {
        entry.frames.fetch_add(1, Ordering::Relaxed);
    }
    let _ = entry.broadcast.send(m.text.into());
}
