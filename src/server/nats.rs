//! Cluster mode (`[cluster]`, `gestus serve --nats URL --node NAME`):
//! servers joined through a NATS server, so that a subscriber may connect
//! to any node for a session that lives on another, and `GET /v1/sessions`
//! on any node lists the whole cluster. Not a stage: it adds one NATS hop
//! (a loopback round trip is well under a millisecond) to a remote
//! subscriber's frames and no delay to anything else. Without `[cluster]`
//! none of this exists: no task, no connection, no metric.
//!
//! Built on NATS (async-nats): core subjects carry the frames, JetStream
//! key-value buckets hold the directory. What crosses:
//!
//! | subject or bucket | what |
//! |---|---|
//! | `gestus.session.<id>` | every message the session sends its subscribers, the same bytes, serialised once; then a last `close <code>` (not JSON) when it ends |
//! | `gestus.node.<node>.session` | request: a session id; reply: its `session` message (empty: not here) |
//! | bucket `gestus_sessions`, key `<id>` | the session's [`Listing`]: node, start time, structure, lag, … |
//! | bucket `gestus_nodes`, key `<node>` | the node's [`NodeRecord`] |
//!
//! Both buckets are in memory, one value per key, and forget a value a
//! node timeout less a heartbeat after it was written; each node rewrites
//! its own every heartbeat. So a node that dies leaves the directory within the timeout,
//! and a NATS server that restarts empty is filled again within a
//! heartbeat (a node reopens the buckets, creating them if need be).
//!
//! **Publishing** (the session's node): a task per session reads the
//! session's broadcast channel as a subscriber would and publishes each
//! message. The session never waits for it: a publisher that falls behind
//! (a slow NATS link) or finds NATS unreachable skips messages, and once it
//! can publish again sends a `dropped` saying how many.
//!
//! **Remote subscribers** (another node): the first subscriber to a remote
//! session looks it up in the directory, subscribes to its subject and then
//! asks its node for its `session` message, so that every message
//! published after the answer reaches it. One relay per remote session and
//! node feeds a local broadcast channel, which the node's subscribers to it
//! read exactly as they read a local session's: the same `dropped` when one
//! falls behind, `seq` contiguous otherwise. The relay ends when its last
//! subscriber leaves. Remote subscribers get the session's own skeleton
//! profile (`?skeleton=` is for local sessions).
//!
//! **Node loss**: each heartbeat a relay checks that the session's node is
//! still in `gestus_nodes`. Once it is not (and the directory has answered
//! throughout the last node timeout: a NATS server that restarted empty is
//! refilled within a heartbeat), its subscribers get `end` with
//! `"reason":"node_lost"` and close code 4502 (this protocol's own, after HTTP 502: 1014, RFC 6455's "bad gateway", is one that WebSocket clients such as tungstenite refuse as reserved).
//! When this node shuts down, its remote subscribers get `end` with
//! `"reason":"shutdown"` and 1001.
//!
//! **NATS outage**: the client reconnects forever (async-nats); meanwhile
//! local sessions and subscribers go on, publishers skip, the directory is
//! not written, `GET /healthz` says `degraded`, and `GET /v1/sessions`
//! lists the local sessions with `"partial": true`. A remote subscriber
//! waits (NATS resubscribes on reconnect; the publisher's `dropped` tells
//! what was lost) unless the session's node is gone when NATS is back.
//!
//! Session ids begin with the node's name, which must be unique in the
//! cluster; a session's directory entry is created (not overwritten), so
//! a clash of names fails that session's opening with `internal` rather
//! than hiding another node's session.

pub mod config;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use async_nats::connection::State;
use async_nats::jetstream::kv;
use async_nats::jetstream::stream::{self, DiscardPolicy, StorageType};
use async_nats::{Client, ConnectOptions, Event, Subject};
use axum::body::Bytes;
use axum::extract::ws::Utf8Bytes;
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, mpsc, Notify};
use tokio::time::{interval, timeout, MissedTickBehavior};
use tokio_util::task::TaskTracker;

use super::metrics::Metrics;
use super::protocol::{close_code, to_json, DroppedMessage, EndMessage, ErrorCode, Failure};
use super::session::{count_in, Entry, Member, Peers, SessionInfo, Sessions, Subscription, Tied};
use super::signal::Signal;
use config::NatsParams;

/// How long one NATS request (a directory read or write, a `session`
/// message) may take before it counts as failed.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(2);
/// How long shutdown waits for the publishers to hand NATS their last
/// messages.
const LEAVE_TIMEOUT: Duration = Duration::from_secs(2);
/// Directory writes in flight at once during a heartbeat.
const WRITES_IN_FLIGHT: usize = 64;

const SESSIONS_BUCKET: &str = "gestus_sessions";
const NODES_BUCKET: &str = "gestus_nodes";

/// A session as the directory holds it: as `GET /v1/sessions` lists it
/// on its node (with `node`; `frames` and `subscribers` as of the write),
/// and when it opened, from which a reader tells its age.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Listing {
    #[serde(flatten)]
    pub info: SessionInfo,
    /// Opened at, ms since the Unix epoch.
    pub started_unix_ms: u64,
}

/// A node as the directory holds it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NodeRecord {
    pub node: String,
    pub started_unix_ms: u64,
    pub sessions: usize,
}

#[derive(Clone)]
struct Buckets {
    sessions: kv::Store,
    nodes: kv::Store,
}

/// This node's membership of the cluster.
pub(crate) struct Nats {
    params: NatsParams,
    client: Client,
    buckets: Mutex<Option<Buckets>>,
    started_unix_ms: u64,
    /// `[server] subscriber_queue` and `max_subscribers`, for relayed
    /// sessions as for local ones.
    subscriber_queue: usize,
    max_subscribers: usize,
    handle: tokio::runtime::Handle,
    sessions: Weak<Sessions>,
    draining: Arc<Signal>,
    metrics: Arc<Metrics>,
    /// Ids of sessions that ended here, for the heartbeat task to delete.
    ended: mpsc::UnboundedSender<String>,
    /// The remote sessions this node relays, by id.
    mirrors: Mutex<HashMap<String, Weak<Mirror>>>,
    /// The last heartbeat reached NATS and wrote the directory.
    healthy: AtomicBool,
    /// The publishers and the relays, waited for on leaving.
    tasks: TaskTracker,
    /// Fired on leaving: the heartbeat and the responder stop.
    leaving: Arc<Signal>,
}

/// A remote session relayed to this node's subscribers. Only its relay
/// holds it strongly, so that its channel closes when the relay ends.
pub(crate) struct Mirror {
    id: String,
    node: String,
    session_message: Utf8Bytes,
    broadcast: broadcast::Sender<Utf8Bytes>,
    subscribers: AtomicUsize,
    /// Told when a subscriber leaves.
    left: Notify,
    /// The close code its subscribers get when it ends.
    close_code: Arc<AtomicU16>,
}

/// A subscriber's hold on a remote session: counts it out when dropped.
pub(crate) struct Tie {
    mirror: Weak<Mirror>,
    close_code: Arc<AtomicU16>,
    metrics: Arc<Metrics>,
}

impl Tied for Tie {
    fn close_code(&self) -> u16 {
        self.close_code.load(Ordering::Acquire)
    }
}

impl Drop for Tie {
    fn drop(&mut self) {
        self.metrics.remote_subscribers.dec();
        if let Some(m) = self.mirror.upgrade() {
            m.subscribers.fetch_sub(1, Ordering::AcqRel);
            m.left.notify_one();
        }
    }
}

fn unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

fn session_subject(id: &str) -> Subject {
    Subject::from(format!("gestus.session.{id}"))
}

fn node_subject(node: &str) -> String {
    format!("gestus.node.{node}.session")
}

/// The stream that holds key-value bucket `bucket`, as async-nats's
/// `create_key_value` makes it (names, subjects, one value per key,
/// rollups, direct gets), made here because that call first asks for the
/// account's details in a form Debian's nats-server 2.9 does not answer.
fn bucket_stream(bucket: &str, max_age: Duration) -> stream::Config {
    stream::Config {
        name: format!("KV_{bucket}"),
        subjects: vec![format!("$KV.{bucket}.>")],
        max_messages_per_subject: 1,
        max_age,
        storage: StorageType::Memory,
        allow_rollup: true,
        deny_delete: true,
        allow_direct: true,
        num_replicas: 1,
        discard: DiscardPolicy::New,
        ..Default::default()
    }
}

/// The last message a session's subject carries: `close <code>`.
fn closing(payload: &[u8]) -> Option<u16> {
    std::str::from_utf8(payload.strip_prefix(b"close ")?)
        .ok()?
        .parse()
        .ok()
}

impl Nats {
    /// Joins the cluster of `params.nats` as `params.node`: connects (in
    /// the background if NATS is not there yet: the node starts degraded)
    /// and starts the heartbeat and the responder. Sessions already live
    /// (the microphone's) are published from now on.
    pub(crate) async fn join(
        params: NatsParams,
        sessions: &Arc<Sessions>,
        draining: Arc<Signal>,
    ) -> Result<Arc<Nats>, async_nats::ConnectError> {
        let node = params.node.clone();
        let url = params.nats_shown.clone();
        let mut options = ConnectOptions::new()
            .name(format!("gestus {node}"))
            .retry_on_initial_connect()
            .max_reconnects(None)
            .connection_timeout(REQUEST_TIMEOUT)
            .request_timeout(Some(REQUEST_TIMEOUT))
            .reconnect_delay_callback(|attempts| {
                Duration::from_millis((250 * attempts as u64).min(2000))
            })
            .event_callback(move |event| {
                let url = url.clone();
                async move {
                    match event {
                        Event::Connected => tracing::info!("NATS connected: {url}"),
                        Event::Disconnected => {
                            tracing::warn!("NATS connection lost: {url}; serving local sessions")
                        }
                        Event::SlowConsumer(_) => {
                            tracing::warn!("NATS: a relay fell behind; messages lost")
                        }
                        _ => {}
                    }
                }
            });
        // async-nats does not take credentials from the URL itself.
        if let Ok(addr) = params.nats.parse::<async_nats::ServerAddr>() {
            match (addr.username(), addr.password()) {
                (Some(user), Some(password)) => {
                    options = options.user_and_password(user.into(), password.into())
                }
                (Some(token), None) => options = options.token(token.into()),
                _ => {}
            }
        }
        let client = options.connect(params.nats.as_str()).await?;
        let (ended, ended_rx) = mpsc::unbounded_channel();
        let metrics = sessions.metrics().clone();
        let nats = Arc::new(Nats {
            started_unix_ms: unix_ms(),
            subscriber_queue: sessions.params().subscriber_queue,
            max_subscribers: sessions.params().max_subscribers,
            handle: tokio::runtime::Handle::current(),
            sessions: Arc::downgrade(sessions),
            draining,
            metrics,
            ended,
            mirrors: Mutex::default(),
            healthy: AtomicBool::new(false),
            tasks: TaskTracker::new(),
            leaving: Arc::default(),
            buckets: Mutex::new(None),
            client,
            params,
        });
        tokio::spawn(nats.clone().heartbeat(ended_rx));
        tokio::spawn(nats.clone().respond());
        Ok(nats)
    }

    /// This node's name.
    pub(crate) fn node(&self) -> &str {
        &self.params.node
    }

    fn connected(&self) -> bool {
        self.client.connection_state() == State::Connected
    }

    /// Why this node is degraded, if it is: NATS unreachable, or the last
    /// heartbeat could not write the directory.
    pub(crate) fn degraded(&self) -> Option<String> {
        if !self.connected() {
            Some(format!("NATS unreachable at {}", self.params.nats_shown))
        } else if !self.healthy.load(Ordering::Acquire) {
            Some("the cluster directory is not written yet".into())
        } else {
            None
        }
    }

    /// How long the directory keeps a value: a node timeout less the
    /// heartbeat at which relays look, so that a dead node's remote
    /// subscribers are told within the node timeout (at least two
    /// heartbeats, as the timeout is at least three: one missed heartbeat
    /// forgets nothing).
    fn bucket_max_age(&self) -> Duration {
        self.params.node_timeout - self.params.heartbeat
    }

    fn buckets(&self) -> Option<Buckets> {
        lock(&self.buckets).clone()
    }

    /// The buckets, if open and NATS is connected.
    fn reachable_buckets(&self) -> Option<Buckets> {
        self.buckets().filter(|_| self.connected())
    }

    /// Opens the directory's buckets, creating those that do not exist
    /// (the first node, or a NATS server that restarted empty).
    async fn open_buckets(&self) -> Result<Buckets, String> {
        let js = async_nats::jetstream::new(self.client.clone());
        let open = |name: &'static str| {
            let js = js.clone();
            let config = bucket_stream(name, self.bucket_max_age());
            async move {
                if let Ok(store) = js.get_key_value(name).await {
                    return Ok(store);
                }
                js.create_stream(config)
                    .await
                    .map_err(|e| format!("bucket {name}: {e}"))?;
                js.get_key_value(name)
                    .await
                    .map_err(|e| format!("bucket {name}: {e}"))
            }
        };
        let sessions = open(SESSIONS_BUCKET).await?;
        let nodes = open(NODES_BUCKET).await?;
        let buckets = Buckets { sessions, nodes };
        *lock(&self.buckets) = Some(buckets.clone());
        Ok(buckets)
    }

    /// Publishes `rx`'s messages (a session's) on `subject` until the
    /// session ends, then `close <code>`.
    async fn publish(
        client: Client,
        metrics: Arc<Metrics>,
        draining: Arc<Signal>,
        subject: Subject,
        mut rx: broadcast::Receiver<Utf8Bytes>,
    ) {
        let send = |payload: Bytes| {
            let (client, metrics, subject) = (&client, &metrics, &subject);
            async move {
                let sent = client.publish(subject.clone(), payload).await.is_ok();
                if sent {
                    metrics.nats_published.inc();
                }
                sent
            }
        };
        let mut skipped = 0u64;
        loop {
            let text = match rx.recv().await {
                Ok(text) => text,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    skipped += n;
                    continue;
                }
                Err(broadcast::error::RecvError::Closed) => break,
            };
            if client.connection_state() != State::Connected {
                skipped += 1;
                continue;
            }
            if skipped > 0 {
                let notice = to_json(&DroppedMessage {
                    r#type: "dropped",
                    messages: skipped,
                });
                if send(notice.into()).await {
                    skipped = 0;
                }
            }
            if !send(Bytes::from(text)).await {
                skipped += 1;
            }
        }
        let code = if draining.fired() {
            close_code::GOING_AWAY
        } else {
            close_code::NORMAL
        };
        send(format!("close {code}").into()).await;
    }

    /// Writes a local session's listing (`info`, [`Sessions::info`]'s),
    /// creating it: an id already in the directory (another node of the
    /// same name) fails the session. With NATS unreachable it is left to
    /// the heartbeats.
    pub(crate) async fn announce(&self, info: SessionInfo) -> Result<(), Failure> {
        let Some(buckets) = self.reachable_buckets() else {
            return Ok(());
        };
        let id = info.id.clone();
        let value = Self::listing(info);
        match timeout(REQUEST_TIMEOUT, buckets.sessions.create(&id, value)).await {
            Ok(Ok(_)) => Ok(()),
            Ok(Err(e)) if e.kind() == kv::CreateErrorKind::AlreadyExists => Err(Failure::new(
                ErrorCode::Internal,
                format!(
                    "session id {id:?} is already in the cluster's directory: is another node named {:?}?",
                    self.node()
                ),
            )),
            // The heartbeat writes it.
            _ => Ok(()),
        }
    }

    /// A local session's directory value ([`Sessions::info`]'s).
    fn listing(info: SessionInfo) -> Bytes {
        let age_ms = (info.age_s * 1000.0) as u64;
        let listing = Listing {
            started_unix_ms: unix_ms().saturating_sub(age_ms),
            info,
        };
        serde_json::to_vec(&listing).expect("serialises").into()
    }

    /// Every heartbeat: the NATS round trip, this node's record and its
    /// sessions' listings rewritten; between them, ended sessions deleted.
    async fn heartbeat(self: Arc<Self>, mut ended: mpsc::UnboundedReceiver<String>) {
        let (_leaving, mut left) = self.leaving.register();
        let mut tick = interval(self.params.heartbeat);
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let (mut last_ok, mut warned) = (Instant::now(), false);
        // Sessions that ended while the directory could not be written.
        let mut unlisted: Vec<String> = Vec::new();
        loop {
            tokio::select! {
                biased;
                _ = &mut left => break,
                Some(id) = ended.recv() => {
                    let deleted = match self.reachable_buckets() {
                        Some(b) => matches!(timeout(REQUEST_TIMEOUT, b.sessions.delete(&id)).await, Ok(Ok(()))),
                        None => false,
                    };
                    if !deleted {
                        // Again after the next good heartbeat (the listing
                        // expires meanwhile, unless NATS is back first).
                        unlisted.push(id);
                    }
                }
                _ = tick.tick() => {
                    let beat = self.beat().await;
                    if let Err(e) = &beat {
                        // Once per outage: at once after a good heartbeat, or
                        // after a node timeout of trying at start-up.
                        let was_healthy = self.healthy.swap(false, Ordering::AcqRel);
                        if was_healthy || (!warned && last_ok.elapsed() >= self.params.node_timeout) {
                            tracing::warn!("cluster heartbeat failed: {e}");
                            warned = true;
                        }
                        *lock(&self.buckets) = None;
                    } else {
                        last_ok = Instant::now();
                        warned = false;
                        if let Some(b) = self.buckets() {
                            for id in std::mem::take(&mut unlisted) {
                                let _ = timeout(REQUEST_TIMEOUT, b.sessions.delete(&id)).await;
                            }
                        }
                        if !self.healthy.swap(true, Ordering::AcqRel) {
                            tracing::info!(node = %self.params.node, "in the cluster directory");
                        }
                    }
                    self.metrics.nats_connected.set(i64::from(beat.is_ok()));
                }
            }
        }
    }

    async fn beat(&self) -> Result<(), String> {
        if !self.connected() {
            return Err(format!("NATS unreachable at {}", self.params.nats_shown));
        }
        let sent = Instant::now();
        timeout(REQUEST_TIMEOUT, self.client.flush())
            .await
            .map_err(|_| "no answer to a ping".to_string())?
            .map_err(|e| e.to_string())?;
        self.metrics
            .nats_rtt_seconds
            .set(sent.elapsed().as_secs_f64());
        let buckets = match self.buckets() {
            Some(b) => b,
            None => self.open_buckets().await?,
        };
        let Some(sessions) = self.sessions.upgrade() else {
            return Ok(());
        };
        let entries = sessions.entries();
        let record = NodeRecord {
            node: self.params.node.clone(),
            started_unix_ms: self.started_unix_ms,
            sessions: entries.len(),
        };
        let record = serde_json::to_vec(&record).expect("serialises");
        timeout(
            REQUEST_TIMEOUT,
            buckets.nodes.put(&self.params.node, record.into()),
        )
        .await
        .map_err(|_| "directory write timed out".to_string())?
        .map_err(|e| format!("directory write: {e}"))?;
        let listings: Vec<(String, Bytes)> = entries
            .iter()
            .map(|e| (e.id.clone(), Self::listing(sessions.info(e))))
            .collect();
        let writes = futures_util::stream::iter(listings.into_iter().map(|(id, value)| {
            let store = buckets.sessions.clone();
            async move { timeout(REQUEST_TIMEOUT, store.put(id, value)).await }
        }))
        .buffer_unordered(WRITES_IN_FLIGHT)
        .collect::<Vec<_>>()
        .await;
        match writes.into_iter().find(|w| !matches!(w, Ok(Ok(_)))) {
            None => Ok(()),
            Some(Err(_)) => Err("directory write timed out".into()),
            Some(Ok(Err(e))) => Err(format!("directory write: {e}")),
            Some(Ok(Ok(_))) => unreachable!("found only failures"),
        }
    }

    /// Answers other nodes' requests for a local session's `session`
    /// message.
    async fn respond(self: Arc<Self>) {
        let (_leaving, mut left) = self.leaving.register();
        let mut requests = match self.client.subscribe(node_subject(self.node())).await {
            Ok(s) => s,
            Err(e) => {
                tracing::error!("cannot answer the cluster's requests: {e}");
                return;
            }
        };
        loop {
            let request = tokio::select! {
                _ = &mut left => break,
                r = requests.next() => match r {
                    Some(r) => r,
                    None => break,
                },
            };
            let Some(reply) = request.reply else { continue };
            let message = std::str::from_utf8(&request.payload)
                .ok()
                .and_then(|id| self.sessions.upgrade()?.entry(id))
                .map_or_else(Bytes::new, |e| Bytes::from(e.session_message.clone()));
            let _ = self.client.publish(reply, message).await;
        }
    }

    /// A subscription to session `id`, which lives on another node.
    pub(crate) async fn subscribe(self: &Arc<Self>, id: &str) -> Result<Subscription, Failure> {
        let unknown = |why: String| Failure::new(ErrorCode::UnknownSession, why);
        if let Some(s) = self.join_mirror(id, None)? {
            return Ok(s);
        }
        let buckets = self.reachable_buckets().ok_or_else(|| {
            unknown(format!(
                "no live session {id:?} here, and the cluster is unreachable"
            ))
        })?;
        let listing = match timeout(REQUEST_TIMEOUT, buckets.sessions.get(id)).await {
            Ok(Ok(Some(v))) => serde_json::from_slice::<Listing>(&v)
                .map_err(|e| unknown(format!("session {id:?}'s listing: {e}")))?,
            Ok(Ok(None)) => return Err(unknown(format!("no live session {id:?} in the cluster"))),
            _ => {
                return Err(unknown(format!(
                    "no live session {id:?} here, and the cluster's directory does not answer"
                )))
            }
        };
        let node = listing
            .info
            .node
            .filter(|n| *n != self.params.node)
            .ok_or_else(|| unknown(format!("no live session {id:?}")))?;
        // Subscribed before asking, so that every message published after
        // the answer arrives.
        let subscriber = self
            .client
            .subscribe(session_subject(id))
            .await
            .map_err(|e| Failure::new(ErrorCode::Internal, e.to_string()))?;
        let answer = timeout(
            REQUEST_TIMEOUT,
            self.client
                .request(node_subject(&node), Bytes::from(id.to_string())),
        )
        .await;
        let session_message = match answer {
            Ok(Ok(m)) if !m.payload.is_empty() => Utf8Bytes::try_from(m.payload)
                .map_err(|e| Failure::new(ErrorCode::Internal, e.to_string()))?,
            Ok(Ok(_)) => return Err(unknown(format!("session {id:?} has ended"))),
            _ => {
                return Err(unknown(format!(
                    "session {id:?}'s node {node:?} does not answer"
                )))
            }
        };
        let mirror = Arc::new(Mirror {
            id: id.to_string(),
            node,
            session_message,
            broadcast: broadcast::channel(self.subscriber_queue).0,
            subscribers: AtomicUsize::new(0),
            left: Notify::new(),
            close_code: Arc::new(AtomicU16::new(close_code::NORMAL)),
        });
        match self.join_mirror(id, Some(&mirror))? {
            Some(s) => {
                if lock(&self.mirrors)
                    .get(id)
                    .is_some_and(|m| m.ptr_eq(&Arc::downgrade(&mirror)))
                {
                    self.tasks
                        .spawn_on(self.clone().relay(mirror, subscriber), &self.handle);
                }
                Ok(s)
            }
            None => unreachable!("a mirror was offered"),
        }
    }

    /// Counts a subscriber in on the relayed session `id`, if there is one,
    /// else on `new` (made the relayed one). Under the mirrors' lock, so
    /// that a relay never ends between its lookup and the count.
    fn join_mirror(
        &self,
        id: &str,
        new: Option<&Arc<Mirror>>,
    ) -> Result<Option<Subscription>, Failure> {
        let mut mirrors = lock(&self.mirrors);
        let mirror = match (mirrors.get(id).and_then(Weak::upgrade), new) {
            (Some(m), _) => m,
            (None, Some(new)) => {
                mirrors.insert(id.to_string(), Arc::downgrade(new));
                new.clone()
            }
            (None, None) => return Ok(None),
        };
        count_in(
            &mirror.subscribers,
            self.max_subscribers,
            id,
            " on this node",
        )?;
        self.metrics.remote_subscribers.inc();
        Ok(Some(Subscription {
            session_message: mirror.session_message.clone(),
            rx: mirror.broadcast.subscribe(),
            member: Member::Remote(Box::new(Tie {
                mirror: Arc::downgrade(&mirror),
                close_code: mirror.close_code.clone(),
                metrics: self.metrics.clone(),
            })),
        }))
    }

    /// Whether `mirror` has no subscriber left; if so it is no longer the
    /// relayed one (under the mirrors' lock, see [`Self::join_mirror`]).
    fn release_if_unwatched(&self, mirror: &Arc<Mirror>) -> bool {
        let mut mirrors = lock(&self.mirrors);
        if mirror.subscribers.load(Ordering::Acquire) > 0 {
            return false;
        }
        mirrors.remove(&mirror.id);
        true
    }

    /// Whether `node` is in the directory; `None`: the directory does not
    /// answer (NATS away), which says nothing of the node.
    async fn node_alive(&self, node: &str) -> Option<bool> {
        let buckets = self.reachable_buckets()?;
        match timeout(REQUEST_TIMEOUT, buckets.nodes.get(node)).await {
            Ok(Ok(v)) => Some(v.is_some()),
            _ => None,
        }
    }

    /// Relays a remote session's messages to `mirror`'s channel until the
    /// session ends, its node is lost, this node shuts down, or no
    /// subscriber is left.
    async fn relay(self: Arc<Self>, mirror: Arc<Mirror>, mut subscriber: async_nats::Subscriber) {
        let (_draining, mut draining) = self.draining.register();
        let mut tick = interval(self.params.heartbeat);
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut frames = 0u64;
        // When the directory last did not answer.
        let mut unsure: Option<Instant> = None;
        let end = |frames, reason| {
            to_json(&EndMessage {
                r#type: "end",
                frames,
                reason: Some(reason),
            })
        };
        let code = loop {
            tokio::select! {
                m = subscriber.next() => {
                    let Some(m) = m else { break close_code::INTERNAL };
                    self.metrics.nats_received.inc();
                    if let Some(code) = closing(&m.payload) {
                        break code;
                    }
                    if let Ok(text) = Utf8Bytes::try_from(m.payload) {
                        if text.as_str().starts_with(r#"{"type":"frame""#) {
                            frames += 1;
                        }
                        let _ = mirror.broadcast.send(text);
                    }
                }
                _ = tick.tick() => {
                    if self.release_if_unwatched(&mirror) {
                        return;
                    }
                    match self.node_alive(&mirror.node).await {
                        // Absent from a directory that answered without a
                        // break for a node timeout: not a NATS server that
                        // restarted empty and is being filled again.
                        Some(false) if unsure.is_none_or(|t| t.elapsed() >= self.params.node_timeout) => {
                            tracing::info!(id = %mirror.id, node = %mirror.node, "session's node lost");
                            let _ = mirror.broadcast.send(end(frames, "node_lost").into());
                            break close_code::NODE_LOST;
                        }
                        None => unsure = Some(Instant::now()),
                        _ => {}
                    }
                }
                _ = mirror.left.notified() => {
                    if self.release_if_unwatched(&mirror) {
                        return;
                    }
                }
                _ = &mut draining => {
                    let _ = mirror.broadcast.send(end(frames, "shutdown").into());
                    break close_code::GOING_AWAY;
                }
            }
        };
        mirror.close_code.store(code, Ordering::Release);
        let mut mirrors = lock(&self.mirrors);
        if mirrors
            .get(&mirror.id)
            .is_some_and(|m| m.ptr_eq(&Arc::downgrade(&mirror)))
        {
            mirrors.remove(&mirror.id);
        }
    }

    /// The other nodes' sessions, oldest first, and whether the directory
    /// answered (with NATS away: none, `false`).
    pub(crate) async fn remote_list(&self) -> (Vec<SessionInfo>, bool) {
        let Some(buckets) = self.reachable_buckets() else {
            return (Vec::new(), false);
        };
        let read = async {
            let mut keys = buckets.sessions.keys().await.map_err(|_| ())?;
            let mut ids = Vec::new();
            while let Some(k) = keys.next().await {
                ids.push(k.map_err(|_| ())?);
            }
            let values = futures_util::stream::iter(ids.into_iter().map(|id| {
                let store = buckets.sessions.clone();
                async move { (id.clone(), store.get(id).await) }
            }))
            .buffer_unordered(WRITES_IN_FLIGHT)
            .collect::<Vec<_>>()
            .await;
            Ok::<_, ()>(values)
        };
        let Ok(Ok(values)) = timeout(REQUEST_TIMEOUT, read).await else {
            return (Vec::new(), false);
        };
        let now_ms = unix_ms();
        let mut listed: Vec<_> = values
            .into_iter()
            .filter_map(|(id, v)| {
                let Listing {
                    mut info,
                    started_unix_ms,
                } = serde_json::from_slice(&v.ok()??).ok()?;
                info.id = id;
                info.age_s = now_ms.saturating_sub(started_unix_ms) as f64 / 1000.0;
                (info.node.as_deref() != Some(&self.params.node)).then_some(info)
            })
            .collect();
        listed.sort_by(|a, b| b.age_s.total_cmp(&a.age_s));
        (listed, true)
    }

    /// Leaves the cluster (after the drain): the publishers' last messages
    /// out, this node out of the directory, the connection flushed.
    pub(crate) async fn leave(&self) {
        self.leaving.fire();
        self.tasks.close();
        let _ = timeout(LEAVE_TIMEOUT, self.tasks.wait()).await;
        if let Some(b) = self.reachable_buckets() {
            let _ = timeout(REQUEST_TIMEOUT, b.nodes.delete(&self.params.node)).await;
        }
        let _ = timeout(REQUEST_TIMEOUT, self.client.flush()).await;
    }
}

impl Peers for Nats {
    fn attach(&self, entry: &Entry) {
        let publish = Nats::publish(
            self.client.clone(),
            self.metrics.clone(),
            self.draining.clone(),
            session_subject(&entry.id),
            entry.broadcast.subscribe(),
        );
        self.tasks.spawn_on(publish, &self.handle);
    }

    /// Session `id` ended here: out of the directory.
    fn ended(&self, id: &str) {
        let _ = self.ended.send(id.to_string());
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere while holding the lock leaves the value intact.
    m.lock().unwrap_or_else(|p| p.into_inner())
}
