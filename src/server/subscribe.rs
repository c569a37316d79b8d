//! `WS /v1/sessions/{id}/frames`: a subscriber gets the session's `session`
//! message, then every message the session sends (frames, segments,
//! affect, `end`). Not a stage (no delay).
//!
//! Each subscriber reads a tokio broadcast channel of the session's
//! messages with room for `subscriber_queue` of them: the session never
//! waits for a subscriber; one that falls further behind loses the oldest
//! messages and gets a `dropped` message saying how many.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use axum::extract::ws::{Message, WebSocket};
use tokio::sync::broadcast::error::RecvError;
use tokio::time::Instant;

use super::protocol::{to_json, DroppedMessage, ErrorCode, Failure};
use super::session::Sessions;
use super::stream::{close, fail};

/// Serves one subscriber to the end of its session.
pub(crate) async fn serve(mut socket: WebSocket, sessions: Arc<Sessions>, id: String) {
    let Some((session, mut rx, entry)) = sessions.subscribe(&id) else {
        let f = Failure::new(ErrorCode::UnknownSession, format!("no live session {id:?}"));
        fail(&mut socket, &sessions, &f).await;
        return;
    };
    let metrics = sessions.metrics().clone();
    let ping_interval = sessions.params().ping_interval;
    entry.subscribers.fetch_add(1, Ordering::Relaxed);
    metrics.subscribers.inc();
    // Holding the entry would keep the broadcast sender alive past the session.
    let subscribers = Arc::downgrade(&entry);
    drop(entry);
    let mut ping = tokio::time::interval_at(Instant::now() + ping_interval, ping_interval);
    let mut last_heard = Instant::now();
    let mut outcome = socket.send(Message::Text(session)).await.map(|_| None);
    while let Ok(None) = outcome {
        outcome = tokio::select! {
            m = rx.recv() => match m {
                Ok(text) => {
                    let is_frame = text.as_str().starts_with(r#"{"type":"frame""#);
                    let r = socket.send(Message::Text(text)).await;
                    if is_frame && r.is_ok() {
                        metrics.frames_out.inc();
                    }
                    r.map(|_| None)
                }
                Err(RecvError::Lagged(n)) => {
                    metrics.messages_dropped.inc_by(n);
                    let notice = to_json(&DroppedMessage { r#type: "dropped", messages: n });
                    socket.send(Message::Text(notice.into())).await.map(|_| None)
                }
                Err(RecvError::Closed) => Ok(Some(1000)),
            },
            m = socket.recv() => match m {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => Ok(Some(0)),
                Some(Ok(_)) => {
                    last_heard = Instant::now();
                    Ok(None)
                }
            },
            _ = ping.tick() => {
                if last_heard.elapsed() > 2 * ping_interval {
                    let f = Failure::new(ErrorCode::Timeout, "no pong within two ping intervals");
                    fail(&mut socket, &sessions, &f).await;
                    Ok(Some(0))
                } else {
                    socket.send(Message::Ping(Default::default())).await.map(|_| None)
                }
            }
        };
    }
    if let Ok(Some(code @ 1000..)) = outcome {
        close(&mut socket, code).await;
    }
    metrics.subscribers.dec();
    if let Some(e) = subscribers.upgrade() {
        e.subscribers.fetch_sub(1, Ordering::Relaxed);
    }
}
