//! The VMC sender (`gestus serve --vmc HOST:PORT [--vmc-session ID]`, or
//! the `[vmc]` table): every frame of the chosen sessions goes out as one
//! VMC bundle ([`gestus_core::vmc`]) in one UDP datagram to the receiver, at the
//! moment the frame goes to the WebSocket client and the subscribers.
//! Delay: 0 frames. Its settings, [`VmcConfig`], are checked once into
//! [`VmcParams`].
//!
//! - One non-blocking UDP socket for the server, shared by the sessions.
//!   A send that fails or would block (the socket's buffer is full) drops
//!   that datagram and counts it ([`VmcSender::dropped`], and
//!   `gestus_vmc_datagrams_dropped` in `/metrics`): VMC is lossy by
//!   design, so the next frame, whole on its own, repairs it, and nothing on
//!   the frame path ever waits for the receiver or fails a session.
//! - UDP needs no connection, so a receiver that starts late gets the
//!   stream from its next frame; one that stops costs nothing.
//! - Which sessions: with `session` set only that session id's (for the
//!   microphone, `mic`); without it every session's. Several sessions then
//!   reach the receiver interleaved, frame by frame, and as VMC has no
//!   notion of a source the avatar takes whichever bundle came last: name
//!   one session when more than one may be live.
//! - Cost per frame: retargeting and encoding on the worker thread (no
//!   allocation), one copy of the bundle (the one allocation, as for the
//!   frame's JSON: the bundle waits with the frame for its due time), and
//!   one `send_to` on the thread that sends the frame (the connection's
//!   async task; the microphone's thread for its session).

use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::metrics::Metrics;
use gestus_core::animation::Frame;
use gestus_core::model::SkeletonSpec;
use gestus_core::settings::SettingError;
use gestus_core::vmc::VmcEncoder;

/// The `[vmc]` table: frames sent to a VMC receiver over UDP (see
/// `docs/vmc.md`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VmcConfig {
    /// The receiver, `HOST:PORT` (VMC's usual port is 39539); empty: off.
    pub target: String,
    /// Only this session id's frames (e.g. `mic`); empty: every session's.
    pub session: String,
    /// Hosts (IP addresses or names) a stream's `start` may name as its own
    /// VMC receiver (`"vmc": "HOST:PORT"`); empty: none may.
    pub allow: Vec<String>,
}

/// The checked `[vmc]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct VmcParams {
    pub target: SocketAddr,
    pub session: Option<String>,
}

impl VmcConfig {
    /// The checked settings; `None` when VMC is off. The host is resolved
    /// once, here: a name that does not resolve is a start-up error, not a
    /// silent loss of every datagram.
    pub fn check(&self) -> Result<Option<VmcParams>, SettingError> {
        let error = |name, value: &str, problem: String| {
            SettingError::new("vmc", name, format!("{value:?}"), problem)
        };
        if self.target.is_empty() {
            if !self.session.is_empty() {
                return Err(error(
                    "session",
                    &self.session,
                    "needs a target (--vmc HOST:PORT)".into(),
                ));
            }
            return Ok(None);
        }
        let target = self
            .target
            .to_socket_addrs()
            .map_err(|e| error("target", &self.target, format!("not a HOST:PORT ({e})")))?
            .next()
            .ok_or_else(|| error("target", &self.target, "resolves to no address".into()))?;
        Ok(Some(VmcParams {
            target,
            session: (!self.session.is_empty()).then(|| self.session.clone()),
        }))
    }

    /// Every address of the `allow` hosts, resolved once, here (a name
    /// that does not resolve is a start-up error).
    pub fn allowed(&self) -> Result<Vec<IpAddr>, SettingError> {
        let mut ips = Vec::new();
        for host in &self.allow {
            let resolved = (host.as_str(), 0).to_socket_addrs().map_err(|e| {
                SettingError::new(
                    "vmc",
                    "allow",
                    format!("{host:?}"),
                    format!("not a host ({e})"),
                )
            })?;
            ips.extend(resolved.map(|a| a.ip()));
        }
        Ok(ips)
    }
}

/// The server's VMC target and socket.
pub struct VmcSender {
    socket: UdpSocket,
    target: SocketAddr,
    session: Option<String>,
    /// Checked at start-up: every session's encoder is a clone.
    prototype: VmcEncoder,
    /// Counts the datagrams sent and dropped.
    metrics: Arc<Metrics>,
}

/// A session's VMC output: its encoder and the server's sender.
#[derive(Debug)]
pub(crate) struct VmcStream {
    encoder: VmcEncoder,
    sender: Arc<VmcSender>,
}

/// One frame's bundle, waiting with the frame for its time.
#[derive(Debug)]
pub(crate) struct VmcPacket {
    bytes: Vec<u8>,
    sender: Arc<VmcSender>,
}

/// Why VMC cannot start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VmcError {
    #[error("vmc: cannot open a UDP socket for {target}: {source}")]
    Socket {
        target: SocketAddr,
        source: std::io::Error,
    },
    #[error("vmc: the model's skeleton cannot be retargeted to Unity's: {0}")]
    Retarget(#[from] gestus_core::retarget::RetargetError),
}

impl std::fmt::Debug for VmcSender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VmcSender")
            .field("target", &self.target)
            .field("session", &self.session)
            .field("sent", &self.sent())
            .field("dropped", &self.dropped())
            .finish_non_exhaustive()
    }
}

impl VmcSender {
    /// A sender to `params.target` for frames on `skeleton`, counting in
    /// `metrics`.
    pub fn new(
        params: &VmcParams,
        skeleton: &SkeletonSpec,
        metrics: Arc<Metrics>,
    ) -> Result<Self, VmcError> {
        let target = params.target;
        let any: SocketAddr = if target.is_ipv4() {
            (Ipv4Addr::UNSPECIFIED, 0).into()
        } else {
            (Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let socket = UdpSocket::bind(any)
            .and_then(|s| s.set_nonblocking(true).map(|()| s))
            .map_err(|source| VmcError::Socket { target, source })?;
        Ok(VmcSender {
            socket,
            target,
            session: params.session.clone(),
            prototype: VmcEncoder::new(skeleton)?,
            metrics,
        })
    }

    /// The receiver's address.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// Datagrams sent.
    pub fn sent(&self) -> u64 {
        self.metrics.vmc_datagrams_sent.get()
    }

    /// Datagrams dropped (send error or full socket buffer).
    pub fn dropped(&self) -> u64 {
        self.metrics.vmc_datagrams_dropped.get()
    }

    /// Session `id`'s VMC output, if it is one of the chosen sessions.
    pub(crate) fn stream_for(self: &Arc<Self>, id: &str) -> Option<VmcStream> {
        if self.session.as_deref().is_some_and(|s| s != id) {
            return None;
        }
        Some(self.stream())
    }

    /// A session's VMC output through this sender, whatever its id.
    pub(crate) fn stream(self: &Arc<Self>) -> VmcStream {
        VmcStream {
            encoder: self.prototype.clone(),
            sender: self.clone(),
        }
    }

    fn send(&self, bytes: &[u8]) {
        match self.socket.send_to(bytes, self.target) {
            Ok(_) => {
                self.metrics.vmc_datagrams_sent.inc();
            }
            Err(e) => {
                let before = self.metrics.vmc_datagrams_dropped.inc();
                // The first drop says why; a stream of them would flood the log.
                if before == 0 {
                    tracing::warn!(target = %self.target, "vmc: dropping a datagram: {e}");
                }
            }
        }
    }
}

impl VmcStream {
    /// `frame`'s bundle, to send when the frame goes out.
    pub(crate) fn packet(&mut self, frame: &Frame) -> VmcPacket {
        VmcPacket {
            bytes: self.encoder.encode(frame).to_vec(),
            sender: self.sender.clone(),
        }
    }
}

impl VmcPacket {
    /// Sends the bundle; never blocks, never fails (a drop is counted).
    pub(crate) fn send(&self) {
        self.sender.send(&self.bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestus_core::settings::from_toml;

    #[test]
    fn vmc_is_off_by_default_and_its_target_must_be_an_address() {
        assert_eq!(VmcConfig::default().check().unwrap(), None);
        let c: VmcConfig = from_toml("target = \"127.0.0.1:39539\"\nsession = \"mic\"\n").unwrap();
        let p = c.check().unwrap().unwrap();
        assert_eq!(p.target, "127.0.0.1:39539".parse().unwrap());
        assert_eq!(p.session.as_deref(), Some("mic"));
        for (target, session) in [("nowhere", ""), ("127.0.0.1", ""), ("", "mic")] {
            let v = VmcConfig {
                target: target.into(),
                session: session.into(),
                allow: Vec::new(),
            };
            let e = v.check().unwrap_err().to_string();
            assert!(e.starts_with("vmc setting"), "{e}");
        }
        assert!(from_toml::<VmcConfig>("port = 1\n").is_err());
    }

    #[test]
    fn the_vmc_allow_list_is_resolved_once_and_a_bad_host_is_an_error() {
        assert!(VmcConfig::default().allowed().unwrap().is_empty());
        let c: VmcConfig = from_toml("allow = [\"127.0.0.1\", \"::1\", \"localhost\"]\n").unwrap();
        let ips = c.allowed().unwrap();
        let loopback: IpAddr = [127, 0, 0, 1].into();
        assert_eq!(ips[..2], [loopback, std::net::Ipv6Addr::LOCALHOST.into()]);
        assert!(ips[2..].iter().all(|ip| ip.is_loopback()), "{ips:?}");
        let bad: VmcConfig = from_toml("allow = [\"no such host\"]\n").unwrap();
        let e = bad.allowed().unwrap_err().to_string();
        assert!(e.starts_with("vmc setting allow = \"no such host\""), "{e}");
    }
}
