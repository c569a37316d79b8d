//! The accept loop: every TCP connection, from its accept to its close
//! (upgraded WebSockets included), served by hyper with two limits that
//! `axum::serve` does not set. Not a stage (no delay).
//!
//! - A request head must arrive whole within `handshake_timeout` of the
//!   connection's start (or of the previous response): without hyper's
//!   header-read timer a connection that never sends a request, or sends
//!   its headers a byte a second (slow loris), is held forever, one file
//!   descriptor each.
//! - At most `max_connections_per_ip` connections per peer address: the
//!   one past it gets HTTP 429 with an `error` `too_many_connections` body
//!   and is closed, before hyper sees it.
//!
//! `gestus_connections` counts the open connections.

use std::future::Future;
use std::net::IpAddr;
use std::pin::{pin, Pin};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::extract::ConnectInfo;
use axum::{Extension, Router};
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio_util::task::TaskTracker;

use super::metrics::Metrics;
use super::protocol::{ErrorCode, Failure};
use super::tally::{Slot, Tally};

/// How long a refused connection gets to read its 429 before it is closed.
const REFUSAL_WAIT: Duration = Duration::from_secs(1);

/// The accept loop's limits.
pub(crate) struct Limits {
    pub header_read_timeout: Duration,
    /// `None`: no limit.
    pub max_connections_per_ip: Option<usize>,
}

/// Serves `router` on `listener` until `shutdown` resolves; then stops
/// accepting, lets every connection finish its request (hyper's graceful
/// shutdown) and returns once they have. An upgraded WebSocket is no
/// longer hyper's: the caller waits for those.
pub(crate) async fn serve(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    metrics: Arc<Metrics>,
    shutdown: impl Future<Output = ()>,
) {
    let peers = Arc::new(Tally::<IpAddr>::default());
    let connections = TaskTracker::new();
    let (stop, stopping) = watch::channel(false);
    let mut shutdown = pin!(shutdown);
    loop {
        let (tcp, peer) = tokio::select! {
            biased;
            () = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    accept_failed(e).await;
                    continue;
                }
            },
        };
        no_delay(&tcp);
        let Some(slot) = peers.admit(peer.ip(), limits.max_connections_per_ip) else {
            metrics.error(ErrorCode::TooManyConnections);
            tokio::spawn(refuse(tcp, limits.max_connections_per_ip.unwrap_or(0)));
            continue;
        };
        let service = TowerToHyperService::new(router.clone().layer(Extension(ConnectInfo(peer))));
        let mut stopping = stopping.clone();
        let io = TokioIo::new(Counted::new(tcp, slot, metrics.clone()));
        let header_read_timeout = limits.header_read_timeout;
        connections.spawn(async move {
            let mut builder = Builder::new(TokioExecutor::new());
            builder
                .http1()
                .timer(TokioTimer::new())
                .header_read_timeout(header_read_timeout);
            let mut conn = pin!(builder.serve_connection_with_upgrades(io, service));
            tokio::select! {
                served = conn.as_mut() => {
                    if let Err(e) = served {
                        tracing::debug!("connection from {peer}: {e}");
                    }
                }
                _ = stopping.changed() => {
                    conn.as_mut().graceful_shutdown();
                    let _ = conn.await;
                }
            }
        });
    }
    drop(listener);
    let _ = stop.send(true);
    connections.close();
    connections.wait().await;
}

/// Turns Nagle's algorithm off: with it on, a subscriber (which sends
/// nothing, so its ACKs are delayed) has each small frame held until the
/// previous one is acknowledged.
fn no_delay(tcp: &TcpStream) {
    if let Err(e) = tcp.set_nodelay(true) {
        tracing::warn!("cannot set TCP_NODELAY: {e}");
    }
}

/// Errors of `accept` are the peer's (it left before the accept: go on)
/// or the process's (out of file descriptors: wait for some to close
/// rather than spin).
async fn accept_failed(e: std::io::Error) {
    use std::io::ErrorKind::{ConnectionAborted, ConnectionRefused, ConnectionReset};
    if !matches!(
        e.kind(),
        ConnectionAborted | ConnectionRefused | ConnectionReset
    ) {
        tracing::warn!("accept: {e}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Answers a connection past the per-address limit with HTTP 429 and
/// closes it once the peer has read it (or after [`REFUSAL_WAIT`]): what
/// it sent is read and dropped, as closing with unread bytes would reset
/// the connection before the peer could read the answer.
async fn refuse(mut tcp: TcpStream, limit: usize) {
    let body = Failure::new(
        ErrorCode::TooManyConnections,
        format!("this address has its maximum of {limit} open connections"),
    )
    .to_json();
    let response = format!(
        "HTTP/1.1 429 Too Many Requests\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = tokio::time::timeout(REFUSAL_WAIT, async {
        tcp.write_all(response.as_bytes()).await?;
        tcp.shutdown().await?;
        let mut sink = [0u8; 1024];
        while tcp.read(&mut sink).await? > 0 {}
        Ok::<_, std::io::Error>(())
    })
    .await;
}

/// A connection that holds its [`Slot`] (and its place in the gauge) for
/// as long as it is open: hyper hands the stream on to the WebSocket at an
/// upgrade, so the slot goes with it.
struct Counted {
    tcp: TcpStream,
    _slot: Slot<IpAddr>,
    metrics: Arc<Metrics>,
}

impl Counted {
    fn new(tcp: TcpStream, slot: Slot<IpAddr>, metrics: Arc<Metrics>) -> Self {
        metrics.connections.inc();
        Counted {
            tcp,
            _slot: slot,
            metrics,
        }
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.metrics.connections.dec();
    }
}

impl AsyncRead for Counted {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.tcp).poll_read(cx, buf)
    }
}

impl AsyncWrite for Counted {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.tcp).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.tcp).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.tcp.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.tcp).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.tcp).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: subscribers' frames were delayed by Nagle's algorithm.
    #[tokio::test]
    async fn accepted_connections_have_nagle_off() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let _client = TcpStream::connect(listener.local_addr().unwrap())
            .await
            .unwrap();
        let (tcp, _) = listener.accept().await.unwrap();
        no_delay(&tcp);
        assert!(tcp.nodelay().unwrap());
    }
}
