//! What the stream and the subscriber connections share on their
//! WebSocket: the limit on messages that carry nothing ([`Chatter`]),
//! sending an `error` and closing with its code ([`fail`]), the closing
//! handshake ([`close`]), and telling an oversized message from other read
//! errors ([`is_too_big`]). No delay of its own.

use std::time::Duration;

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use tokio::time::{timeout, Instant};

use super::protocol::{ErrorCode, Failure};
use super::session::Sessions;

/// Messages that carry nothing to process (pings, pongs, empty binary
/// messages) a connection may send per second on average, and in a burst
/// ahead of that: a client needs at most a pong per server ping.
pub const CHATTER_PER_S: f64 = 10.0;
pub const CHATTER_BURST: f64 = 50.0;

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
