//! `WS /v1/sessions/{id}/frames`: a subscriber gets the session's `session`
//! message, then every message the session sends (frames, segments,
//! affect, `end`), then close 1000 (1001 when the session ended because the
//! server is shutting down). Not a stage (no delay). With
//! `?skeleton=P` its frames are on profile `P` instead of the session's own
//! ([`super::views`]); an unknown profile gets `error` `unsupported`.
//!
//! In a cluster (`[nats]`) a subscriber may ask any node for a session
//! on another: its messages come through NATS ([`super::nats`]), the
//! same bytes in the same order; if that node is lost the subscriber gets
//! `end` with `"reason":"node_lost"` and close 4502.
//!
//! Each subscriber reads a tokio broadcast channel of the session's
//! messages with room for `subscriber_queue` of them: the session never
//! waits for a subscriber; one that falls further behind loses the oldest
//! messages and gets a `dropped` message saying how many. A subscriber
//! sends nothing but control frames: more than 10 a second (after a burst
//! of 50; `socket::Chatter`) gets `error` `rate_exceeded`. A peer that
//! answers no ping within two ping intervals gets `error` `timeout`; one
//! that reads nothing at all blocks the writes, so a write that cannot
//! finish within two ping intervals drops the connection (nothing can be
//! told to a peer that does not read).

use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{Message, Utf8Bytes, WebSocket};
use futures_util::SinkExt;
use tokio::sync::broadcast::{
    self,
    error::{RecvError, TryRecvError},
};
use tokio::time::{timeout, Instant};

use super::metrics::Metrics;
use super::nats::Nats;
use super::protocol::{to_json, DroppedMessage, ErrorCode, Failure};
use super::session::{Sessions, Subscription};
use super::signal::Signal;
use super::socket::{close, fail, Chatter};
use gestus_core::retarget::Profile;

/// Serves one subscriber to the end of its session (`draining`: fired
/// once the server drains, which makes the close code 1001).
pub(crate) async fn serve(
    mut socket: WebSocket,
    sessions: Arc<Sessions>,
    nats: Option<Arc<Nats>>,
    id: String,
    skeleton: Option<String>,
    draining: Arc<Signal>,
) {
    let profile = skeleton
        .map(|name| {
            name.parse::<Profile>()
                .map_err(|e| Failure::new(ErrorCode::Unsupported, e.to_string()))
        })
        .transpose();
    let subscription = match profile {
        Ok(profile) => subscription(&sessions, nats.as_ref(), &id, profile).await,
        Err(f) => Err(f),
    };
    let Subscription {
        session_message: session,
        mut rx,
        member,
    } = match subscription {
        Ok(s) => s,
        Err(f) => {
            fail(&mut socket, &sessions, &f).await;
            return;
        }
    };
    let metrics = sessions.metrics().clone();
    let ping_interval = sessions.params().ping_interval;
    // How long a peer may go without answering a ping, or without taking a write.
    let patience = 2 * ping_interval;
    metrics.subscribers.inc();
    let mut ping = tokio::time::interval_at(Instant::now() + ping_interval, ping_interval);
    let mut last_heard = Instant::now();
    let mut chatter = Chatter::new();
    let mut outcome = socket.send(Message::Text(session)).await.map(|_| None);
    while let Ok(None) = outcome {
        outcome = tokio::select! {
            m = rx.recv() => match m {
                Ok(text) => write_queued(&mut socket, &mut rx, &metrics, Ok(text), patience).await,
                Err(RecvError::Lagged(n)) => {
                    let lost = Err(TryRecvError::Lagged(n));
                    write_queued(&mut socket, &mut rx, &metrics, lost, patience).await
                }
                Err(RecvError::Closed) => Ok(Some(member.close_code(draining.fired()))),
            },
            m = socket.recv() => match m {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => Ok(Some(0)),
                Some(Ok(_)) => {
                    last_heard = Instant::now();
                    match chatter.count() {
                        Ok(()) => Ok(None),
                        Err(f) => {
                            let _ = timeout(patience, fail(&mut socket, &sessions, &f)).await;
                            Ok(Some(0))
                        }
                    }
                }
            },
            _ = ping.tick() => {
                if last_heard.elapsed() > patience {
                    let f = Failure::new(ErrorCode::Timeout, "no pong within two ping intervals");
                    let _ = timeout(patience, fail(&mut socket, &sessions, &f)).await;
                    Ok(Some(0))
                } else {
                    let ping = socket.send(Message::Ping(Default::default()));
                    timeout(patience, ping).await.unwrap_or(Ok(())).map(|_| None)
                }
            }
        };
    }
    if let Ok(Some(code @ 1000..)) = outcome {
        let _ = timeout(patience, close(&mut socket, code)).await;
    }
    metrics.subscribers.dec();
    drop(member);
}

/// Session `id`'s subscription on `profile` (`None`: its own) or, in a
/// cluster, for a session on another node, through NATS (on the session's
/// own profile only).
async fn subscription(
    sessions: &Sessions,
    nats: Option<&Arc<Nats>>,
    id: &str,
    profile: Option<Profile>,
) -> Result<Subscription, Failure> {
    match (sessions.subscribe(id, profile), nats) {
        (Err(f), Some(c)) if f.code == ErrorCode::UnknownSession => {
            // Boxed: its state (NATS requests) would otherwise be in every
            // subscriber's task, local ones too, for their whole life.
            let remote = Box::pin(c.subscribe(id)).await?;
            if profile.is_some() {
                return Err(Failure::new(
                    ErrorCode::Unsupported,
                    format!(
                        "session {id:?} lives on another node, whose subscribers here get its own skeleton: no ?skeleton="
                    ),
                ));
            }
            Ok(remote)
        }
        (result, _) => result,
    }
}

/// Writes `first` and everything already queued behind it in one write.
/// `Ok(Some(0))`: the peer took nothing for `patience`, the connection is
/// to be dropped; `Ok(None)`: written.
async fn write_queued(
    socket: &mut WebSocket,
    rx: &mut broadcast::Receiver<Utf8Bytes>,
    metrics: &Metrics,
    first: Result<Utf8Bytes, TryRecvError>,
    patience: Duration,
) -> Result<Option<u16>, axum::Error> {
    let write = async {
        let mut next = first;
        loop {
            let message = match next {
                Ok(text) => {
                    if text.as_str().starts_with(r#"{"type":"frame""#) {
                        metrics.frames_out.inc();
                    }
                    text
                }
                Err(TryRecvError::Lagged(n)) => dropped(metrics, n),
                Err(_) => break,
            };
            socket.feed(Message::Text(message)).await?;
            next = rx.try_recv();
        }
        socket.flush().await
    };
    match timeout(patience, write).await {
        Ok(written) => written.map(|()| None),
        Err(_) => {
            metrics.error(ErrorCode::Timeout);
            tracing::debug!("dropping a subscriber that reads nothing");
            Ok(Some(0))
        }
    }
}

/// Counts `n` lost messages and words the notice.
fn dropped(metrics: &Metrics, n: u64) -> Utf8Bytes {
    metrics.messages_dropped.inc_by(n);
    to_json(&DroppedMessage {
        r#type: "dropped",
        messages: n,
    })
    .into()
}
