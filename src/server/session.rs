//! Sessions: the registry of live sessions and the in-process
//! [`LocalSession`] (the microphone's seam). A WebSocket stream's engine
//! runs on the server's worker pool; a [`LocalSession`] runs its engine on
//! the caller's thread. Delay: the engine's (none of its own).
//!
//! The registry also holds the live model ([`super::live`]): a session
//! starts on the one live at its opening and keeps it to its end, whatever
//! [`Sessions::reload`] swaps in meanwhile.

use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, RwLock, Weak};
use std::time::{Duration, Instant};

use axum::extract::ws::Utf8Bytes;
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, Notify};

use super::engine::Engine;
use super::error::ServerError;
use super::live::{check_servable, LiveModel, LoadError};
use super::metrics::Metrics;
use super::outgoing::Outgoing;
use super::protocol::{
    close_code, to_json, ErrorCode, Failure, Pace, SampleFormat, SkeletonMessage, StreamSettings,
};
use super::record::{RecordSlot, Recordings};
use super::views::{View, Views};
use super::vmc::{VmcSender, VmcStream};
use super::workers::{panic_failure, Workers};
use crate::server::settings::ServerParams;
use crate::server::vmc::VmcParams;
use gestus_core::clock::frame_centre_s;
use gestus_core::retarget::{Profile, Retargeter};

/// A live session as the registry holds it.
pub(crate) struct Entry {
    pub id: String,
    pub source: &'static str,
    pub settings: StreamSettings,
    /// The model it started on, to its end.
    pub model: Arc<LiveModel>,
    pub opened: Instant,
    pub frames: AtomicU64,
    pub subscribers: AtomicUsize,
    pub broadcast: broadcast::Sender<Utf8Bytes>,
    pub session_message: Utf8Bytes,
    /// Channels for subscribers on other skeleton profiles.
    pub views: Arc<Views>,
    /// Where a record request hands the engine its recorder.
    pub record: Arc<RecordSlot>,
}

/// What [`Sessions::subscribe`] hands a subscriber.
pub(crate) struct Subscription {
    pub session_message: Utf8Bytes,
    pub rx: broadcast::Receiver<Utf8Bytes>,
    /// Counts the subscriber out when dropped.
    pub member: Member,
}

/// A subscriber's place in its session's count.
pub(crate) enum Member {
    /// On a session of this node (weakly: holding it would keep its
    /// channel open past its end), on its own profile or on `view`.
    Local {
        entry: Weak<Entry>,
        view: Option<Profile>,
    },
    /// On another node's session ([`super::cluster`]); counted out when
    /// its tie drops.
    Remote(Box<dyn Tied>),
}

/// A subscriber's hold on another node's session.
pub(crate) trait Tied: Send + Sync {
    /// The close code once the relayed channel has closed.
    fn close_code(&self) -> u16;
}

/// What the registry tells the cluster this server has joined
/// ([`super::cluster`]) of its sessions.
pub(crate) trait Peers: Send + Sync {
    /// Session `entry` opened (or was live when the cluster was joined):
    /// its messages are to be published.
    fn attach(&self, entry: &Entry);
    /// Session `id` ended: out of the directory.
    fn ended(&self, id: &str);
}

impl Member {
    /// The close code once the session's channel has closed: 1000, or
    /// 1001 while the server drains; a remote session's relay may say
    /// otherwise (4502: its node was lost).
    pub(crate) fn close_code(&self, draining: bool) -> u16 {
        match self {
            Member::Remote(tied) => tied.close_code(),
            Member::Local { .. } if draining => close_code::GOING_AWAY,
            Member::Local { .. } => close_code::NORMAL,
        }
    }
}

impl Drop for Member {
    fn drop(&mut self) {
        if let Member::Local { entry, view } = self {
            if let Some(e) = entry.upgrade() {
                e.subscribers.fetch_sub(1, Ordering::Relaxed);
                if let Some(p) = view {
                    e.views.count(*p, false);
                }
            }
        }
    }
}

/// A live session, as `GET /v1/sessions` lists it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SessionInfo {
    pub id: String,
    /// `"stream"` (a `/v1/stream` client) or `"local"` (in-process, e.g. the microphone).
    pub source: String,
    pub pace: String,
    pub structure: String,
    pub sample_rate: u32,
    pub lag_ms: u64,
    pub frames: u64,
    pub subscribers: usize,
    pub age_s: f64,
    /// The node it lives on, in a cluster (`[cluster]`); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node: Option<String>,
}

/// The live sessions of one server.
pub struct Sessions {
    /// What new sessions start on.
    current: RwLock<Arc<LiveModel>>,
    /// Held for a whole reload, so that two (a SIGHUP and a request) do not
    /// interleave.
    reloading: Mutex<()>,
    workers: Workers,
    params: Arc<ServerParams>,
    metrics: Arc<Metrics>,
    live: Mutex<HashMap<String, Arc<Entry>>>,
    next_id: AtomicU64,
    emptied: Notify,
    /// `None` unless VMC is on (`ServerParams::vmc`).
    vmc: Option<Arc<VmcSender>>,
    recordings: Arc<Recordings>,
    /// Set once the server has joined its cluster (`[cluster]`).
    peers: OnceLock<Arc<dyn Peers>>,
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
        if let Some(p) = self.sessions.peers.get() {
            p.ended(&self.entry.id);
        }
        self.sessions.metrics.sessions.dec();
        if empty {
            self.sessions.emptied.notify_waiters();
        }
    }
}

impl Sessions {
    pub(crate) fn new(
        model: LiveModel,
        params: Arc<ServerParams>,
        metrics: Arc<Metrics>,
    ) -> Result<Self, ServerError> {
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
        check_servable(&model.model, &params, None)?;
        let vmc = match &params.vmc {
            Some(v) => Some(Arc::new(VmcSender::new(
                v,
                &model.model.skeleton,
                metrics.clone(),
            )?)),
            None => None,
        };
        Ok(Sessions {
            vmc,
            recordings: Arc::new(Recordings::new(params.record.clone())?),
            workers: Workers::new(threads, metrics.clone())?,
            current: RwLock::new(Arc::new(model)),
            reloading: Mutex::new(()),
            params,
            metrics,
            live: Mutex::new(HashMap::new()),
            next_id: AtomicU64::new(1),
            emptied: Notify::new(),
            peers: OnceLock::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<String, Arc<Entry>>> {
        // A panic elsewhere while holding the lock leaves the map intact.
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The live model: what a session opened now starts on.
    pub fn model(&self) -> Arc<LiveModel> {
        // A panic elsewhere while holding the lock leaves the Arc intact.
        self.current
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Reads the model file (`[server] model`) again and, if it is a model
    /// this server can serve ([`check_servable`]), makes it the live one:
    /// sessions opened from now on start on it, running ones finish on
    /// theirs. Otherwise the live model stays. Either way one log line says
    /// which. Blocking (reads and builds the model): not on a runtime worker.
    pub fn reload(&self) -> Result<Arc<LiveModel>, LoadError> {
        let _one = self.reloading.lock().unwrap_or_else(|p| p.into_inner());
        let old = self.model();
        let result = self.load_again(&old);
        self.metrics.reload(result.is_ok());
        match &result {
            Ok(new) => tracing::info!(
                "model reloaded: {} ({}, {})",
                new.file_name(),
                new.short_hash(),
                new.model.description
            ),
            Err(e) => tracing::warn!("model reload refused: {}", self.refusal(e)),
        }
        result
    }

    /// What a refused reload says (after `model reload refused: ` in the
    /// log, and as the error's message to an admin request).
    pub fn refusal(&self, e: &LoadError) -> String {
        let live = self.model();
        let file = self
            .params
            .model
            .as_ref()
            .map_or_else(|| "built-in".into(), |f| f.display().to_string());
        format!("{file}: {e}; still serving {}", live.short_hash())
    }

    fn load_again(&self, old: &LiveModel) -> Result<Arc<LiveModel>, LoadError> {
        let file = self.params.model.as_ref().ok_or(LoadError::NoFile)?;
        let (model, hash) = LiveModel::read(Some(file))?;
        let vmc_skeleton = self.vmc.as_ref().map(|_| &old.model.skeleton);
        check_servable(&model, &self.params, vmc_skeleton)?;
        let new = Arc::new(LiveModel::new(
            Arc::new(model),
            Some(file.clone()),
            Some(hash),
        )?);
        *self.current.write().unwrap_or_else(|p| p.into_inner()) = new.clone();
        Ok(new)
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

    /// The VMC sender, if VMC is on.
    pub fn vmc(&self) -> Option<&Arc<VmcSender>> {
        self.vmc.as_ref()
    }

    /// The recordings (`[record]`).
    pub fn recordings(&self) -> &Arc<Recordings> {
        &self.recordings
    }

    /// Joins the cluster `peers`: the sessions live now are published from
    /// now on, like every session opened later.
    pub(crate) fn set_peers(&self, peers: Arc<dyn Peers>) {
        for e in self.entries() {
            peers.attach(&e);
        }
        let _ = self.peers.set(peers);
    }

    /// The live sessions.
    pub(crate) fn entries(&self) -> Vec<Arc<Entry>> {
        self.lock().values().cloned().collect()
    }

    /// The live session `id`.
    pub(crate) fn entry(&self, id: &str) -> Option<Arc<Entry>> {
        self.lock().get(id).cloned()
    }

    /// Session `id`'s VMC output, if VMC is on and for this session.
    pub(crate) fn vmc_stream(&self, id: &str) -> Option<VmcStream> {
        self.vmc.as_ref()?.stream_for(id)
    }

    /// A session's own VMC output to `target` (its `start`'s `vmc`), on a
    /// socket of its own, for frames of `model` (the session's).
    pub(crate) fn vmc_stream_to(
        &self,
        target: SocketAddr,
        model: &LiveModel,
    ) -> Result<VmcStream, Failure> {
        let params = VmcParams {
            target,
            session: None,
        };
        let sender = VmcSender::new(&params, &model.model.skeleton, self.metrics.clone())
            .map_err(|e| Failure::new(ErrorCode::Internal, e.to_string()))?;
        Ok(Arc::new(sender).stream())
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

    /// A fresh session id; in a cluster it begins with the node's name.
    pub(crate) fn new_id(&self) -> String {
        let n = self.next_id.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        match &self.params.nats {
            Some(c) => format!("{}-s{n}-{nanos:08x}", c.node),
            None => format!("s{n}-{nanos:08x}"),
        }
    }

    /// Registers a session under `id`, running on `model`.
    pub(crate) fn register(
        self: &Arc<Self>,
        id: String,
        source: &'static str,
        settings: StreamSettings,
        model: Arc<LiveModel>,
        session_message: String,
    ) -> Result<Registration, Failure> {
        let (broadcast, _) = broadcast::channel(self.params.subscriber_queue);
        let entry = Arc::new(Entry {
            id: id.clone(),
            source,
            settings,
            model,
            opened: Instant::now(),
            frames: AtomicU64::new(0),
            subscribers: AtomicUsize::new(0),
            broadcast,
            session_message: session_message.into(),
            views: Arc::default(),
            record: Arc::default(),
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
        if let Some(p) = self.peers.get() {
            p.attach(&entry);
        }
        self.metrics.sessions.inc();
        self.metrics.sessions_opened.inc();
        Ok(Registration {
            sessions: self.clone(),
            entry,
        })
    }

    /// The `session` message and a receiver of session `id`'s messages,
    /// its frames on `profile` (`None`: the session's own); the subscriber
    /// is counted in on the session (`too_many_subscribers` past
    /// `max_subscribers`).
    pub(crate) fn subscribe(
        &self,
        id: &str,
        profile: Option<Profile>,
    ) -> Result<Subscription, Failure> {
        let entry = self.lock().get(id).cloned().ok_or_else(|| {
            Failure::new(ErrorCode::UnknownSession, format!("no live session {id:?}"))
        })?;
        let own = entry.settings.skeleton;
        let Some(p) = profile.filter(|&p| p != own) else {
            self.count_subscriber(&entry)?;
            return Ok(Subscription {
                session_message: entry.session_message.clone(),
                rx: entry.broadcast.subscribe(),
                member: Member::Local {
                    entry: Arc::downgrade(&entry),
                    view: None,
                },
            });
        };
        let view = entry.views.channel(p, || {
            Ok::<_, Failure>(View {
                broadcast: broadcast::channel(self.params.subscriber_queue).0,
                session_message: session_message_on(&entry, p)?,
            })
        })?;
        let rx = view.broadcast.subscribe();
        let session_message = view.session_message.clone();
        self.count_subscriber(&entry)?;
        entry.views.count(p, true);
        Ok(Subscription {
            session_message,
            rx,
            member: Member::Local {
                entry: Arc::downgrade(&entry),
                view: Some(p),
            },
        })
    }

    /// Counts a subscriber in on `entry`, unless it has `max_subscribers`
    /// (the subscriber counts itself out when it ends).
    fn count_subscriber(&self, entry: &Entry) -> Result<(), Failure> {
        count_in(
            &entry.subscribers,
            self.params.max_subscribers,
            &entry.id,
            "",
        )
    }

    /// The live sessions, oldest first.
    pub fn list(&self) -> Vec<SessionInfo> {
        let mut v: Vec<_> = self
            .lock()
            .values()
            .map(|e| (e.opened, self.info(e)))
            .collect();
        v.sort_by_key(|(opened, _)| *opened);
        v.into_iter().map(|(_, i)| i).collect()
    }

    /// Session `e` as the list shows it (and the cluster's directory holds
    /// it).
    pub(crate) fn info(&self, e: &Entry) -> SessionInfo {
        SessionInfo {
            id: e.id.clone(),
            source: e.source.to_string(),
            pace: e.settings.pace.as_str().to_string(),
            structure: e.settings.structure.to_string(),
            sample_rate: e.settings.sample_rate_hz,
            lag_ms: e.settings.lag_ms,
            frames: e.frames.load(Ordering::Relaxed),
            subscribers: e.subscribers.load(Ordering::Relaxed),
            age_s: e.opened.elapsed().as_secs_f64(),
            node: self.params.nats.as_ref().map(|c| c.node.clone()),
        }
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
    /// default lag and structure apply, and the live model, to the session's
    /// end.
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
            skeleton: Profile::Model,
        };
        let live = self.model();
        let mut engine = Engine::new(&live.model, &live.shared, &settings)?;
        engine.set_vmc(self.vmc_stream(name));
        let message = engine.session_message(name, &settings, &live.model);
        let own = settings.skeleton;
        let model = live.model.clone();
        let registration = self.register(name.to_string(), "local", settings, live, message)?;
        engine.set_views(registration.entry.views.clone(), model, own);
        engine.set_recording(registration.entry.record.clone());
        tracing::info!(
            id = %name,
            peer = "local",
            structure = %self.params.structure,
            lag_ms = self.params.lag_ms,
            pace = Pace::Realtime.as_str(),
            "session opened"
        );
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
        // A panic (a bug) ends this session as a stream's ends on the worker
        // pool, rather than the capture's thread.
        let result = catch_unwind(AssertUnwindSafe(|| {
            engine.push_f32(pcm, &mut |m| {
                held.push_back((
                    t0 + Duration::from_secs_f64(frame_centre_s(m.seq())) + latency,
                    m,
                ))
            })
        }))
        .unwrap_or_else(|panic| Err(panic_failure(panic.as_ref(), &metrics)));
        metrics.pipeline(engine.samples_s(pcm.len()), started.elapsed());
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
        let result = self.flush();
        let entry = &self.registration.entry;
        tracing::info!(
            id = %entry.id,
            frames = entry.frames.load(Ordering::Relaxed),
            duration_s = format_args!("{:.3}", entry.opened.elapsed().as_secs_f64()),
            reason = result.as_ref().map_or_else(|f| f.code.as_str(), |()| "finished"),
            "session ended"
        );
        result
    }

    fn flush(&mut self) -> Result<(), Failure> {
        if let Some(f) = self.failed.take() {
            return Err(f);
        }
        let (engine, held) = (&mut self.engine, &mut self.held);
        catch_unwind(AssertUnwindSafe(|| {
            engine.finish(&mut |m| held.push_back((Instant::now(), m)))
        }))
        .unwrap_or_else(|panic| {
            let f = panic_failure(panic.as_ref(), &self.registration.sessions.metrics);
            let _ = self.registration.entry.broadcast.send(f.to_json().into());
            Err(f)
        })?;
        for (_, m) in self.held.drain(..) {
            publish(&self.registration.entry, m);
        }
        Ok(())
    }
}

/// Counts a subscriber in on `subscribers`, session `id`'s, unless it has
/// `max` (`too_many_subscribers`; `place`, e.g. " on this node", ends the
/// message).
pub(crate) fn count_in(
    subscribers: &AtomicUsize,
    max: usize,
    id: &str,
    place: &str,
) -> Result<(), Failure> {
    subscribers
        .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
            (n < max).then_some(n + 1)
        })
        .map(|_| ())
        .map_err(|_| {
            Failure::new(
                ErrorCode::TooManySubscribers,
                format!("session {id:?} has its maximum of {max} subscribers{place}"),
            )
        })
}

/// Session `entry`'s `session` message as it reads on profile `p`:
/// `skeleton` replaced by its model's retargeted to `p`.
fn session_message_on(entry: &Entry, p: Profile) -> Result<Utf8Bytes, Failure> {
    let target = Retargeter::new(&entry.model.model.skeleton, p).map_err(|e| {
        Failure::new(
            ErrorCode::Unsupported,
            format!("the model's skeleton cannot be retargeted to {p}: {e}"),
        )
    })?;
    let mut m: serde_json::Value =
        serde_json::from_str(&entry.session_message).expect("a session message is JSON");
    m["skeleton"] =
        serde_json::to_value(SkeletonMessage::new(target.target(), p)).expect("serialises");
    Ok(to_json(&m).into())
}

/// Sends a message to a session's subscribers (none listening is fine).
fn publish(entry: &Entry, m: Outgoing) {
    let m = m.into_bytes();
    if let Outgoing::Frame { vmc, .. } = &m {
        entry.frames.fetch_add(1, Ordering::Relaxed);
        if let Some(p) = vmc {
            p.send();
        }
    }
    entry.views.send(&m);
    let (Outgoing::Frame { text, .. } | Outgoing::Message { text, .. }) = m;
    let _ = entry.broadcast.send(text);
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestus_core::model::Model;

    /// The in-process session (the microphone's) whose pipeline panics ends
    /// with `internal`, told to its subscribers and counted, and the
    /// calling thread goes on.
    #[test]
    fn a_local_session_whose_pipeline_panics_ends_with_internal() {
        let server = crate::server::Server::new(
            ServerParams::default(),
            Arc::new(Model::default_model().unwrap()),
        )
        .unwrap();
        let sessions = server.sessions().clone();
        let mut local = sessions.open_local("mic", 16_000, 1).unwrap();
        let mut sub = sessions.subscribe("mic", None).unwrap();
        let tone: Vec<f32> = (0..16_000)
            .map(|n| 0.3 * (2.0 * std::f32::consts::PI * 150.0 * n as f32 / 16_000.0).sin())
            .collect();
        local.push_f32(&tone).unwrap();
        let mut planted = tone.clone();
        planted[0] = crate::server::engine::TEST_PANIC_SAMPLE;
        let f = local.push_f32(&planted).unwrap_err();
        assert_eq!(f.code, ErrorCode::Internal);
        assert_eq!(local.push_f32(&tone).unwrap_err().code, ErrorCode::Internal);
        assert_eq!(sessions.metrics().session_panics.get(), 1);
        let told = std::iter::from_fn(|| sub.rx.try_recv().ok())
            .any(|m| m.contains(r#""type":"error""#) && m.contains(r#""code":"internal""#));
        assert!(told, "the subscriber was told");
        assert_eq!(local.finish().unwrap_err().code, ErrorCode::Internal);
        assert!(sessions.is_empty());
    }
}
