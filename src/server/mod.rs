//! The server: WebSocket streaming of speech in and arm-gesture frames out
//! (axum + tokio), the shell around the synchronous [`Pipeline`]
//! (`gestus_core::pipeline`). Delay: the pipeline's plus, for `realtime` streams,
//! pacing to `latency_ms` after audio time (`proto/stream-v1.md`).
//!
//! | route | module |
//! |---|---|
//! | `GET /` | [`web`] (the page) |
//! | `WS /v1/stream` | [`stream`]: a client streams PCM, gets its session's messages |
//! | `WS /v1/sessions/{id}/frames[?skeleton=P]` | [`subscribe`]: any number of subscribers per session, each on the session's skeleton profile or its own |
//! | `GET /v1/sessions` | the live sessions ([`Sessions::list`]; in a cluster every node's, [`cluster`]) |
//! | `POST /v1/sessions/{id}/record` | [`record`]: records a live session |
//! | `GET /v1/recordings` | the recordings ([`record::Recordings::list`]) |
//! | `GET /v1/model` | the live model ([`live::ModelInfo`]) |
//! | `POST /v1/admin/reload` | reads the model file again ([`Sessions::reload`]); admin token |
//! | `GET /healthz`, `GET /metrics` | liveness; Prometheus text ([`metrics`]) |
//!
//! The async side only moves bytes: the streams' pipelines run on a pool of
//! one worker thread per core ([`workers`] says why a pool and how it stays
//! fair). Every `/v1` route checks the bearer token (`Authorization: Bearer …`, or `?token=…` for
//! browsers, whose WebSocket API cannot set headers) and the browser's
//! `Origin` (the server's own, or one in `allowed_origins`) before any
//! WebSocket opens; refusals are HTTP 401/403 with an `error` body.
//! Connections are accepted by [`listen`]: a request head must arrive
//! within `handshake_timeout`, and an address may hold at most
//! `max_connections_per_ip` connections (HTTP 429 past it). The streams
//! opened with one token are at most `max_sessions_per_token`. The admin
//! routes (`/v1/admin/…`) check the admin token instead (`Authorization:
//! Bearer …` only; none configured: 403 `forbidden`), and the Origin.
//!
//! Model reload ([`live`]): SIGHUP ([`reload_on_hangup`]) or
//! `POST /v1/admin/reload` reads the model file again; new sessions get the
//! new model, running ones finish on theirs; a file that is unreadable, not
//! a model or not servable is refused (one log line) and the old model
//! stays.
//!
//! With `ServerParams::cluster` set, the server joins a cluster of nodes
//! through NATS ([`cluster`]): subscribers on any node, one session list,
//! `/healthz` `degraded` while NATS is unreachable.
//!
//! With `ServerParams::vmc` set, the chosen sessions' frames also go to a
//! VMC receiver over UDP ([`vmc`]), as each frame goes to the WebSocket.
//!
//! Logs (tracing, `info`): each session's opening (id, peer, structure,
//! lag) and end (frames, duration, reason), each model reload (`warn` when
//! refused), and the shutdown.
//!
//! Shutdown: when `shutdown` resolves the server stops accepting and stops
//! the microphone; every stream flushes its tail and gets `end` (close code
//! 1001), and so does every subscriber, once it has been sent all that its
//! session produced. [`run`] returns once no session and no WebSocket
//! connection is left, or when `shutdown_deadline` has passed: connections
//! still open then (a peer that stopped reading) are dropped, so that none
//! outlives `run`.
//!
//! [`Pipeline`]: gestus_core::pipeline::Pipeline

mod engine;
mod error;
#[cfg(fuzzing)]
pub mod fuzzing;
mod listen;
pub mod live;
pub mod metrics;
pub mod mic;
pub mod nats;
mod outgoing;
pub mod protocol;
pub mod record;
pub mod session;
pub mod settings;
mod signal;
mod socket;
pub mod stream;
pub mod subscribe;
mod tally;
mod views;
pub mod vmc;
pub mod web;
pub mod workers;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::extract::ws::{WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, Query, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Json, Router};
use tokio::net::TcpListener;
use tokio_util::task::TaskTracker;

pub use error::ServerError;
use metrics::Metrics;
use protocol::{ErrorCode, Failure};
use session::Sessions;
use tally::Tally;

use crate::server::settings::ServerParams;
use gestus_core::model::Model;
use live::LiveModel;
use signal::Signal;

/// A server before it runs: its sessions can already be opened in-process
/// ([`Sessions::open_local`], e.g. for the microphone).
pub struct Server {
    sessions: Arc<Sessions>,
    mic: Option<mic::LiveMic>,
}

#[derive(Clone)]
struct App {
    sessions: Arc<Sessions>,
    /// Fired when shutdown starts: the sessions drain.
    draining: Arc<Signal>,
    /// Every WebSocket connection, from its upgrade request to its end.
    connections: TaskTracker,
    /// Fired at the shutdown deadline: drops the connections still open.
    abandon: Arc<Signal>,
    /// Open `/v1/stream` connections per bearer token presented.
    streams_per_token: Arc<Tally<String>>,
    /// The cluster joined, if any (`[cluster]`).
    nats: Option<Arc<nats::Nats>>,
}

/// The bearer token a request presented (and the guard accepted).
#[derive(Clone)]
struct Credential(String);

impl Server {
    /// A server of a model handed in-process (no file to reload; its hash is
    /// of its JSON form, see [`live`]).
    pub fn new(params: ServerParams, model: Arc<Model>) -> Result<Self, ServerError> {
        Self::with_model(params, LiveModel::new(model, None, None)?)
    }

    /// A server of `model` (e.g. [`LiveModel::read`] of `params.model`), if
    /// it can serve it ([`live::check_servable`]).
    pub fn with_model(params: ServerParams, model: LiveModel) -> Result<Self, ServerError> {
        let metrics = match params.nats {
            Some(_) => Metrics::with_nats(),
            None => Metrics::new(),
        };
        Ok(Server {
            sessions: Arc::new(Sessions::new(model, Arc::new(params), metrics)?),
            mic: None,
        })
    }

    /// The server's sessions.
    pub fn sessions(&self) -> &Arc<Sessions> {
        &self.sessions
    }

    /// Starts the live session `mic` from the input device (`None`: the
    /// default one, see [`mic::start`]); shutdown stops it (its subscribers
    /// get its tail, `end` and close 1001).
    pub fn start_mic(&mut self, device: Option<&str>) -> Result<(), mic::MicStartError> {
        self.mic = Some(mic::start(&self.sessions, device)?);
        Ok(())
    }

    /// Serves `listener` until `shutdown` resolves, then drains (module doc).
    pub async fn run(
        self,
        listener: TcpListener,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), ServerError> {
        let draining = Arc::new(Signal::default());
        let nats = match self.sessions.params().nats.clone() {
            Some(params) => {
                let c = nats::Nats::join(params, &self.sessions, draining.clone()).await?;
                self.sessions.set_peers(c.clone());
                Some(c)
            }
            None => None,
        };
        let app = App {
            sessions: self.sessions.clone(),
            draining: draining.clone(),
            connections: TaskTracker::new(),
            abandon: Arc::default(),
            streams_per_token: Arc::default(),
            nats: nats.clone(),
        };
        let (connections, abandon) = (app.connections.clone(), app.abandon.clone());
        let deadline = self.sessions.params().shutdown_deadline;
        let signal = async move {
            shutdown.await;
            tracing::info!("shutting down: draining sessions");
            draining.fire();
        };
        let params = self.sessions.params();
        let limits = listen::Limits {
            header_read_timeout: params.handshake_timeout,
            max_connections_per_ip: params.max_connections_per_ip,
        };
        // Returns once plain HTTP requests are done; upgraded WebSockets are
        // the connections', waited for below.
        let metrics = self.sessions.metrics().clone();
        listen::serve(listener, router(app), limits, metrics, signal).await;
        let sessions = self.sessions;
        let mic = self.mic;
        connections.close();
        let drained = tokio::time::timeout(deadline, async {
            if let Some(mic) = mic {
                // Joins the capture's threads: not on a runtime worker.
                let _ = tokio::task::spawn_blocking(move || mic.stop()).await;
            }
            sessions.wait_empty().await;
            connections.wait().await;
        })
        .await;
        if drained.is_err() {
            tracing::warn!(
                "{} sessions and {} connections still live after the {deadline:?} shutdown deadline: dropped",
                sessions.len(),
                connections.len()
            );
            abandon.fire();
            connections.wait().await;
        }
        if let Some(c) = nats {
            c.leave().await;
        }
        tracing::info!("shut down");
        Ok(())
    }
}

/// Runs a server on `listener` until `shutdown` resolves (see [`Server`]).
pub async fn run(
    listener: TcpListener,
    params: ServerParams,
    model: Arc<Model>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    Server::new(params, model)?.run(listener, shutdown).await
}

/// A future that resolves on SIGINT (Ctrl-C) or SIGTERM.
///
/// The handlers are installed here, before the future is first polled: a
/// signal that arrives between `listening on` and the server's first poll
/// must still drain it rather than kill the process (a regression seen in CI).
#[cfg(unix)]
pub fn shutdown_signal() -> std::io::Result<impl Future<Output = ()> + Send + 'static> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate())?;
    let mut interrupt = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = term.recv() => {}
            _ = interrupt.recv() => {}
        }
    })
}

/// A future that resolves on Ctrl-C.
#[cfg(not(unix))]
pub fn shutdown_signal() -> std::io::Result<impl Future<Output = ()> + Send + 'static> {
    Ok(async {
        let _ = tokio::signal::ctrl_c().await;
    })
}

/// A future that reloads the model ([`Sessions::reload`]) on every SIGHUP,
/// never resolving: spawn it. As for [`shutdown_signal`], the handler is
/// installed here, so that a SIGHUP right after `listening on` reloads
/// rather than kills the process (SIGHUP's default action). Call it within
/// the runtime.
#[cfg(unix)]
pub fn reload_on_hangup(
    sessions: Arc<Sessions>,
) -> std::io::Result<impl Future<Output = ()> + Send + 'static> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut hangup = signal(SignalKind::hangup())?;
    Ok(async move {
        while hangup.recv().await.is_some() {
            let sessions = sessions.clone();
            // Its outcome is logged; reading and building the model are
            // blocking work, not for a runtime worker.
            let _ = tokio::task::spawn_blocking(move || sessions.reload()).await;
        }
    })
}

/// Without SIGHUP: never resolves (`POST /v1/admin/reload` still reloads).
#[cfg(not(unix))]
pub fn reload_on_hangup(
    _sessions: Arc<Sessions>,
) -> std::io::Result<impl Future<Output = ()> + Send + 'static> {
    Ok(std::future::pending())
}

fn router(app: App) -> Router {
    let v1 = Router::new()
        .route("/v1/stream", get(stream_route))
        .route("/v1/sessions", get(list_route))
        .route("/v1/sessions/{id}/frames", get(subscribe_route))
        .route("/v1/sessions/{id}/record", post(record_route))
        .route("/v1/recordings", get(recordings_route))
        .route("/v1/model", get(model_route))
        .route_layer(middleware::from_fn_with_state(app.clone(), guard));
    let admin = Router::new()
        .route("/v1/admin/reload", post(reload_route))
        .route_layer(middleware::from_fn_with_state(app.clone(), admin_guard));
    Router::new()
        .merge(v1)
        .merge(admin)
        .route("/healthz", get(health_route))
        .route("/metrics", get(metrics_route))
        .merge(web::router())
        .with_state(app)
}

fn refuse(status: StatusCode, f: Failure) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "application/json")],
        f.to_json(),
    )
        .into_response()
}

/// Token, Origin and draining checks of every `/v1` request.
async fn guard(State(app): State<App>, mut request: Request, next: Next) -> Response {
    let params = app.sessions.params();
    if let Some(token) = &params.token {
        let headers = request.headers();
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        let query = request
            .uri()
            .query()
            .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("token=")));
        let given = bearer.or(query).unwrap_or("");
        if !same_secret(given.as_bytes(), token.as_bytes()) {
            app.sessions.metrics().error(ErrorCode::Unauthorized);
            let problem = if given.is_empty() { "missing" } else { "wrong" };
            return refuse(
                StatusCode::UNAUTHORIZED,
                Failure::new(ErrorCode::Unauthorized, format!("{problem} bearer token")),
            );
        }
        let credential = Credential(given.to_string());
        request.extensions_mut().insert(credential);
    }
    origin_and_draining(&app, request, next).await
}

/// The Origin and draining checks every `/v1` request passes after its token's.
async fn origin_and_draining(app: &App, request: Request, next: Next) -> Response {
    let params = app.sessions.params();
    if let Some(origin) = forbidden_origin(request.headers(), &params.allowed_origins) {
        app.sessions.metrics().error(ErrorCode::ForbiddenOrigin);
        return refuse(
            StatusCode::FORBIDDEN,
            Failure::new(
                ErrorCode::ForbiddenOrigin,
                format!("origin {origin:?} is not allowed"),
            ),
        );
    }
    if app.draining.fired() {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            Failure::new(ErrorCode::ShuttingDown, "the server is shutting down"),
        );
    }
    next.run(request).await
}

/// The admin routes' checks: the admin token in the `Authorization` header
/// (not the query: an admin secret does not belong in URLs, which get
/// logged), then Origin and draining. Without an admin token configured
/// the admin routes are off: 403 `forbidden`.
async fn admin_guard(State(app): State<App>, request: Request, next: Next) -> Response {
    let Some(token) = &app.sessions.params().admin_token else {
        app.sessions.metrics().error(ErrorCode::Forbidden);
        return refuse(
            StatusCode::FORBIDDEN,
            Failure::new(
                ErrorCode::Forbidden,
                "the admin routes are off: the server has no admin_token",
            ),
        );
    };
    let given = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .unwrap_or("");
    if !same_secret(given.as_bytes(), token.as_bytes()) {
        app.sessions.metrics().error(ErrorCode::Unauthorized);
        let problem = if given.is_empty() { "missing" } else { "wrong" };
        return refuse(
            StatusCode::UNAUTHORIZED,
            Failure::new(ErrorCode::Unauthorized, format!("{problem} admin token")),
        );
    }
    origin_and_draining(&app, request, next).await
}

/// Compares in time independent of where the inputs differ.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The request's Origin, if a browser sent one that is neither the
/// server's own (same host as the `Host` header) nor allowed.
fn forbidden_origin(headers: &HeaderMap, allowed: &[String]) -> Option<String> {
    let origin = headers.get(header::ORIGIN)?.to_str().unwrap_or("?");
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok());
    let origin_host = origin.split_once("://").map(|(_, h)| h);
    let own = host.is_some() && origin_host == host;
    let listed = allowed.iter().any(|a| a == "*" || a == origin);
    (!own && !listed).then(|| origin.to_string())
}

/// The WebSocket read buffer per connection, small: tungstenite zero-fills
/// the buffer's free capacity before every read (its default is 128 KiB),
/// once per PCM chunk and per poll; bigger messages take several reads.
const READ_BUFFER_BYTES: usize = 4 * 1024;

impl App {
    /// Upgrades to a WebSocket served by `serve`. The connection counts as
    /// live from this request on (so that shutdown waits for it) and is
    /// dropped if still open at the shutdown deadline.
    fn upgrade<F, Fut>(self, ws: WebSocketUpgrade, serve: F) -> Response
    where
        F: FnOnce(WebSocket, App) -> Fut + Send + 'static,
        Fut: Future<Output = ()> + Send + 'static,
    {
        let live = self.connections.token();
        ws.read_buffer_size(READ_BUFFER_BYTES)
            .on_upgrade(move |socket| async move {
                let _live = live;
                let (_registered, abandoned) = self.abandon.register();
                tokio::select! {
                    biased;
                    () = serve(socket, self) => {}
                    _ = abandoned => {}
                }
            })
    }
}

/// A stream, counted against its token's `max_sessions_per_token` (with
/// no token configured there is nothing to count by): past it the
/// WebSocket opens only for `too_many_sessions`.
async fn stream_route(
    State(app): State<App>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    credential: Option<Extension<Credential>>,
    ws: WebSocketUpgrade,
) -> Response {
    let params = app.sessions.params();
    let limit = params.max_message_bytes;
    let ws = ws.max_message_size(limit).max_frame_size(limit);
    let per_token = params.max_sessions_per_token;
    let slot = match credential {
        Some(Extension(Credential(token))) => match app.streams_per_token.admit(token, per_token) {
            Some(slot) => Some(slot),
            None => {
                let f = Failure::new(
                    ErrorCode::TooManySessions,
                    format!(
                        "this token has its maximum of {} live sessions",
                        per_token.unwrap_or(0)
                    ),
                );
                return app.upgrade(ws, move |mut socket, app| async move {
                    socket::fail(&mut socket, &app.sessions, &f).await
                });
            }
        },
        None => None,
    };
    app.upgrade(ws, move |socket, app| async move {
        let _counted = slot;
        stream::serve(socket, app.sessions, app.nats, app.draining, peer).await
    })
}

/// A subscriber's query: `skeleton` (a profile name) and, for the guard,
/// `token`.
#[derive(serde::Deserialize)]
struct SubscribeQuery {
    skeleton: Option<String>,
}

async fn subscribe_route(
    State(app): State<App>,
    Path(id): Path<String>,
    Query(query): Query<SubscribeQuery>,
    ws: WebSocketUpgrade,
) -> Response {
    // Subscribers send nothing but control frames.
    app.upgrade(ws.max_message_size(4096), |socket, app| {
        subscribe::serve(
            socket,
            app.sessions,
            app.nats,
            id,
            query.skeleton,
            app.draining,
        )
    })
}

/// `ok`, or in a cluster whose NATS is unreachable `degraded: …` (still
/// 200: the node serves its own sessions and subscribers).
async fn health_route(State(app): State<App>) -> String {
    match app.nats.as_ref().and_then(|c| c.degraded()) {
        Some(why) => format!("degraded: {why}\n"),
        None => "ok\n".into(),
    }
}

/// This server's sessions; in a cluster every node's, `"partial": true`
/// when the directory did not answer (only this node's are listed then).
async fn list_route(State(app): State<App>) -> Json<serde_json::Value> {
    let mut sessions = app.sessions.list();
    let Some(nats) = &app.nats else {
        return Json(serde_json::json!({ "type": "sessions", "sessions": sessions }));
    };
    let (remote, complete) = nats.remote_list().await;
    sessions.extend(remote);
    let mut listed = serde_json::json!({ "type": "sessions", "sessions": sessions });
    if !complete {
        listed["partial"] = true.into();
    }
    Json(listed)
}

/// Starts recording session `id`: 201 and the recording's
/// [`record::RecordingInfo`], or an `error` (`docs/recording.md`).
async fn record_route(State(app): State<App>, Path(id): Path<String>) -> Response {
    let sessions = app.sessions.clone();
    let started = tokio::task::spawn_blocking(move || {
        let entry = sessions
            .entry(&id)
            .ok_or(record::RecordError::UnknownSession { id })?;
        record::start(
            sessions.recordings(),
            &entry.model.model,
            &entry.record,
            &entry.id,
            &entry.settings,
        )
    })
    .await;
    match started {
        Ok(Ok(info)) => (
            StatusCode::CREATED,
            Json(serde_json::json!({ "type": "recording", "recording": info })),
        )
            .into_response(),
        Ok(Err(e)) => {
            let f = e.failure();
            app.sessions.metrics().error(f.code);
            let status =
                StatusCode::from_u16(e.http_status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
            refuse(status, f)
        }
        Err(e) => refuse(
            StatusCode::INTERNAL_SERVER_ERROR,
            Failure::new(ErrorCode::Internal, e.to_string()),
        ),
    }
}

async fn recordings_route(State(app): State<App>) -> Response {
    let sessions = app.sessions.clone();
    match tokio::task::spawn_blocking(move || sessions.recordings().list()).await {
        Ok(Ok(list)) => {
            Json(serde_json::json!({ "type": "recordings", "recordings": list })).into_response()
        }
        Ok(Err(e)) => refuse(StatusCode::INTERNAL_SERVER_ERROR, e.failure()),
        Err(e) => refuse(
            StatusCode::INTERNAL_SERVER_ERROR,
            Failure::new(ErrorCode::Internal, e.to_string()),
        ),
    }
}

/// The live model: `{"type":"model","model":{…}}`.
async fn model_route(State(app): State<App>) -> Response {
    let live = app.sessions.model();
    // The hash of a model handed in-process is computed on first use, from
    // megabytes of JSON: not on a runtime worker.
    match tokio::task::spawn_blocking(move || live.info()).await {
        Ok(info) => Json(serde_json::json!({ "type": "model", "model": info })).into_response(),
        Err(e) => refuse(
            StatusCode::INTERNAL_SERVER_ERROR,
            Failure::new(ErrorCode::Internal, e.to_string()),
        ),
    }
}

/// Reloads the model: 200 and the new one as `GET /v1/model` shows it, or
/// an `error` `reload_refused` (409: no model file; 422: the file is not
/// one this server can serve), the old model staying.
async fn reload_route(State(app): State<App>) -> Response {
    let sessions = app.sessions.clone();
    let reloaded = tokio::task::spawn_blocking(move || {
        sessions
            .reload()
            .map(|live| live.info())
            .map_err(|e| (e.http_status(), sessions.refusal(&e)))
    })
    .await;
    match reloaded {
        Ok(Ok(info)) => Json(serde_json::json!({ "type": "model", "model": info })).into_response(),
        Ok(Err((status, message))) => {
            app.sessions.metrics().error(ErrorCode::ReloadRefused);
            refuse(
                StatusCode::from_u16(status).unwrap_or(StatusCode::UNPROCESSABLE_ENTITY),
                Failure::new(ErrorCode::ReloadRefused, message),
            )
        }
        Err(e) => refuse(
            StatusCode::INTERNAL_SERVER_ERROR,
            Failure::new(ErrorCode::Internal, e.to_string()),
        ),
    }
}

async fn metrics_route(State(app): State<App>) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        app.sessions.metrics().render(),
    )
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;

    use crate::server::settings::ServerParams;
    use gestus_core::clock::{frame_centre_s, frames_in};
    use gestus_core::model::Model;

    /// `seconds` of a 150 Hz tone, s16le at 16 kHz.
    fn tone_s16le(seconds: f64) -> Vec<u8> {
        (0..(seconds * 16_000.0) as usize)
            .flat_map(|n| {
                let x = 0.3 * (2.0 * std::f64::consts::PI * 150.0 * n as f64 / 16_000.0).sin();
                ((x * 32767.0) as i16).to_le_bytes()
            })
            .collect()
    }

    async fn start(
        addr: std::net::SocketAddr,
        pace: &str,
    ) -> (
        tokio_tungstenite::WebSocketStream<
            tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
        >,
        serde_json::Value,
    ) {
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/stream"))
            .await
            .unwrap();
        let start = format!(
            r#"{{"type":"start","sample_rate":16000,"format":"s16le","channels":1,"pace":"{pace}"}}"#
        );
        ws.send(Message::text(start)).await.unwrap();
        let Some(Ok(Message::Text(t))) = ws.next().await else {
            panic!("no session message")
        };
        let session = serde_json::from_str(&t).unwrap();
        (ws, session)
    }

    /// A pipeline that panics (planted: `engine::TEST_PANIC_PCM`) ends its
    /// own session with `error` `internal`, is counted, and a realtime
    /// session beside it gets every frame on time.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_panicking_session_gets_internal_and_its_neighbour_every_frame() {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let server = super::Server::new(
            ServerParams::default(),
            std::sync::Arc::new(Model::default_model().unwrap()),
        )
        .unwrap();
        let metrics = server.sessions().metrics().clone();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let serving = tokio::spawn(server.run(listener, async {
            let _ = stopped.await;
        }));

        let audio_s = 4.0;
        let (neighbour, session) = start(addr, "realtime").await;
        let latency_s = session["latency_ms"].as_f64().unwrap() / 1000.0;
        let receiving = tokio::spawn(async move {
            let pcm = tone_s16le(audio_s);
            let t0 = Instant::now();
            let (mut tx, mut rx) = neighbour.split();
            let sending = tokio::spawn(async move {
                for (i, chunk) in pcm.chunks(3200).enumerate() {
                    tokio::time::sleep_until((t0 + Duration::from_millis(100 * i as u64)).into())
                        .await;
                    tx.send(Message::binary(chunk.to_vec())).await.unwrap();
                }
                tx.send(Message::text(r#"{"type":"stop"}"#)).await.unwrap();
                tx
            });
            let mut late_ms = Vec::new();
            while let Some(Ok(Message::Text(t))) = rx.next().await {
                let m: serde_json::Value = serde_json::from_str(&t).unwrap();
                match m["type"].as_str() {
                    Some("frame") => {
                        let seq = m["seq"].as_u64().unwrap();
                        let due = frame_centre_s(seq) + latency_s;
                        late_ms.push((t0.elapsed().as_secs_f64() - due).max(0.0) * 1000.0);
                    }
                    Some("end") => break,
                    Some("error") => panic!("the neighbour got {t}"),
                    _ => {}
                }
            }
            drop(sending.await.unwrap());
            late_ms
        });

        // The panicking session, while the neighbour streams.
        tokio::time::sleep(Duration::from_millis(500)).await;
        let (mut bad, _) = start(addr, "asap").await;
        bad.send(Message::binary(tone_s16le(0.5))).await.unwrap();
        bad.send(Message::binary(super::engine::TEST_PANIC_PCM.to_vec()))
            .await
            .unwrap();
        let mut error = None;
        let mut close = None;
        let within = Duration::from_secs(10);
        while let Some(Ok(m)) = tokio::time::timeout(within, bad.next())
            .await
            .expect("the panicking session is answered")
        {
            match m {
                Message::Text(t) if t.contains(r#""type":"error""#) => error = Some(t),
                Message::Close(c) => close = c.map(|c| u16::from(c.code)),
                _ => {}
            }
        }
        let error: serde_json::Value = serde_json::from_str(&error.expect("an error")).unwrap();
        assert_eq!(error["code"], "internal", "{error}");
        assert_eq!(close, Some(1011));

        let mut late_ms = receiving.await.unwrap();
        assert_eq!(
            late_ms.len() as u64,
            frames_in(audio_s),
            "the neighbour's frames"
        );
        late_ms.sort_by(f64::total_cmp);
        let p99 = late_ms[(late_ms.len() * 99 / 100).min(late_ms.len() - 1)];
        println!("neighbour of a panicking session: lateness p99 {p99:.1} ms");
        assert!(p99 < 1000.0, "lateness p99 {p99} ms");
        assert_eq!(metrics.session_panics.get(), 1);
        assert!(metrics.render().contains("gestus_session_panics_total 1"));
        stop.send(()).unwrap();
        serving.await.unwrap().unwrap();
    }
}
