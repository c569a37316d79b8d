//! Configuration files: `config/default.toml` documents every setting with
//! its default; a user's file may set any subset (serde + toml). Unknown keys
//! are errors, so a typo never passes silently.
//!
//! The `[server]` table is overridden by environment variables
//! ([`ServerConfig::apply_env`], names in [`ENV_VARS`]) and then by
//! command-line flags; [`ServerConfig::check`] turns it into the valid
//! [`ServerParams`] the server runs with. The `[vmc]` table (off unless
//! `target` is set; `gestus serve --vmc`, `--vmc-session`) is checked by
//! [`VmcConfig::check`] into [`ServerParams::vmc`]. The `[record]` table
//! (off unless `dir` is set) is [`crate::server::record`]'s, checked into
//! [`ServerParams::record`]. The `[cluster]` table (off unless `nats` is
//! set; `gestus serve --nats`, `--node`, `GESTUS_NATS`, `GESTUS_NODE`) is
//! checked by [`ClusterConfig::check`] into [`ServerParams::cluster`].

use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::hsmm::structure::Structure;
use crate::prosody::ProsodyConfig;
use crate::server::record::config::{RecordConfig, RecordParams};

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub prosody: ProsodyConfig,
    pub server: ServerConfig,
    pub vmc: VmcConfig,
    /// `[record]`: recordings of live sessions (`docs/recording.md`).
    pub record: RecordConfig,
    /// `[cluster]`: nodes joined through NATS (`docs/deploy.md`).
    pub cluster: ClusterConfig,
}

/// The `[cluster]` table: several servers joined through a NATS server
/// (`crate::server::cluster`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterConfig {
    /// The NATS server, `nats://HOST:PORT`; empty: a single node.
    pub nats: String,
    /// This node's name, unique in the cluster; empty: the host name.
    pub node: String,
    /// Seconds between heartbeats (the directory's refresh).
    pub heartbeat_s: f64,
    /// A node silent this long is lost, seconds.
    pub node_timeout_s: f64,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig {
            nats: String::new(),
            node: String::new(),
            heartbeat_s: 1.0,
            node_timeout_s: 5.0,
        }
    }
}

/// The checked `[cluster]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ClusterParams {
    /// As given: it may carry credentials (`nats://USER:PASSWORD@HOST:PORT`,
    /// or a token, `nats://TOKEN@HOST:PORT`).
    pub nats: String,
    /// The same without credentials, for logs and `/healthz`.
    pub nats_shown: String,
    pub node: String,
    pub heartbeat: Duration,
    pub node_timeout: Duration,
}

/// The longest node name: a Kubernetes pod name fits.
pub const MAX_NODE_NAME: usize = 64;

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

/// The `[server]` table, as written (see `config/default.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// `ADDR:PORT`; port 0 picks a free port.
    pub listen: String,
    /// A model bundle; empty: the built-in default model.
    pub model: String,
    /// Decoder lag of a stream whose `start` names none, milliseconds.
    pub lag_ms: u64,
    /// Emission structure of a stream whose `start` names none.
    pub structure: String,
    /// Live sessions at most (streams and local sessions).
    pub max_sessions: usize,
    /// Streams (`/v1/stream` connections) opened with one bearer token at
    /// most; 0: no limit but `max_sessions`. With the one `token` it caps
    /// every client together.
    pub max_sessions_per_token: usize,
    /// Subscribers one session may have at most.
    pub max_subscribers: usize,
    /// Open connections (HTTP and WebSocket) one peer address may have at
    /// most; 0: no limit (behind a reverse proxy every client has the
    /// proxy's address).
    pub max_connections_per_ip: usize,
    /// Largest WebSocket message accepted, bytes.
    pub max_message_bytes: usize,
    /// A `realtime` stream may send audio at most this many times faster
    /// than real time (plus one second of burst).
    pub max_rate_factor: f64,
    /// Messages a subscriber may fall behind before it loses the oldest.
    pub subscriber_queue: usize,
    /// From a connection's opening (or its last response) to a whole
    /// request head, and from the WebSocket opening to the client's
    /// `start`, seconds.
    pub handshake_timeout_s: f64,
    /// A stream with no message from its client for this long is closed, seconds.
    pub idle_timeout_s: f64,
    /// The server pings every connection this often; no answer within two
    /// intervals closes it, seconds.
    pub ping_interval_s: f64,
    /// On SIGTERM/SIGINT sessions get this long to flush and end, seconds.
    pub shutdown_deadline_s: f64,
    /// Bearer token required on every `/v1` route; empty: no authentication.
    pub token: String,
    /// Bearer token of the admin routes (`POST /v1/admin/reload`), which do
    /// not take `token`; empty: the admin routes are off (403).
    pub admin_token: String,
    /// Origins (e.g. `https://app.example`) browsers may connect from besides
    /// the server's own; `"*"` allows any.
    pub allowed_origins: Vec<String>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            listen: "127.0.0.1:8040".into(),
            model: String::new(),
            lag_ms: 1000,
            structure: "p|ahat".into(),
            max_sessions: 1000,
            max_sessions_per_token: 0,
            max_subscribers: 256,
            max_connections_per_ip: 64,
            max_message_bytes: 1 << 20,
            max_rate_factor: 4.0,
            subscriber_queue: 256,
            handshake_timeout_s: 10.0,
            idle_timeout_s: 30.0,
            ping_interval_s: 15.0,
            shutdown_deadline_s: 5.0,
            token: String::new(),
            admin_token: String::new(),
            allowed_origins: Vec::new(),
        }
    }
}

/// Environment variables that override `[server]` settings: (variable, setting).
pub const ENV_VARS: [(&str, &str); 12] = [
    ("GESTUS_LISTEN", "listen"),
    ("GESTUS_MODEL", "model"),
    ("GESTUS_TOKEN", "token"),
    ("GESTUS_ADMIN_TOKEN", "admin_token"),
    ("GESTUS_LAG_MS", "lag_ms"),
    ("GESTUS_STRUCTURE", "structure"),
    ("GESTUS_MAX_SESSIONS", "max_sessions"),
    ("GESTUS_MAX_SESSIONS_PER_TOKEN", "max_sessions_per_token"),
    ("GESTUS_MAX_SUBSCRIBERS", "max_subscribers"),
    ("GESTUS_MAX_CONNECTIONS_PER_IP", "max_connections_per_ip"),
    ("GESTUS_MAX_MESSAGE_BYTES", "max_message_bytes"),
    ("GESTUS_ALLOWED_ORIGINS", "allowed_origins"),
];

/// Longest decoder lag a stream may ask for, milliseconds (the decoder's
/// window is allocated per session).
pub const MAX_LAG_MS: u64 = 10_000;

/// The checked `[server]` settings.
#[derive(Clone, Debug)]
pub struct ServerParams {
    pub listen: SocketAddr,
    pub model: Option<PathBuf>,
    pub lag_ms: u64,
    pub structure: Structure,
    pub max_sessions: usize,
    /// `None`: no limit.
    pub max_sessions_per_token: Option<usize>,
    pub max_subscribers: usize,
    /// `None`: no limit.
    pub max_connections_per_ip: Option<usize>,
    pub max_message_bytes: usize,
    pub max_rate_factor: f64,
    pub subscriber_queue: usize,
    pub handshake_timeout: Duration,
    pub idle_timeout: Duration,
    pub ping_interval: Duration,
    pub shutdown_deadline: Duration,
    pub token: Option<String>,
    pub admin_token: Option<String>,
    pub allowed_origins: Vec<String>,
    /// Where frames also go as VMC bundles; `None`: nowhere.
    pub vmc: Option<VmcParams>,
    /// The addresses a stream's `start` may send its VMC to
    /// ([`VmcConfig::allowed`]).
    pub vmc_allow: Vec<IpAddr>,
    /// Where recordings go and their limits (`[record]`).
    pub record: RecordParams,
    /// The cluster this server joins; `None`: it runs alone.
    pub cluster: Option<ClusterParams>,
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Parse { path: String, source: TomlError },
    #[error("server setting {name} = {value}: {problem}")]
    Server {
        name: &'static str,
        value: String,
        problem: String,
    },
    #[error("vmc setting {name} = {value:?}: {problem}")]
    Vmc {
        name: &'static str,
        value: String,
        problem: String,
    },
    #[error("cluster setting {name} = {value:?}: {problem}")]
    Cluster {
        name: &'static str,
        value: String,
        problem: String,
    },
}

/// A TOML syntax or field error, shown on one line (toml's own message
/// spans several, with a source excerpt) so that a command's error stays one
/// line; the original is its [`source`](std::error::Error::source).
#[derive(Debug)]
pub struct TomlError(pub toml::de::Error);

impl std::fmt::Display for TomlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = self.0.to_string();
        f.write_str(&text.split_whitespace().collect::<Vec<_>>().join(" "))
    }
}

impl std::error::Error for TomlError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.0)
    }
}

impl Config {
    /// Reads a TOML file; missing settings keep their defaults.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: name.clone(),
            source,
        })?;
        Config::parse(&text).map_err(|source| ConfigError::Parse { path: name, source })
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Config, TomlError> {
        toml::from_str(text).map_err(TomlError)
    }

    /// The configuration as TOML (what `gestus serve --print-config` shows).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

fn server_error(name: &'static str, value: impl ToString, problem: impl ToString) -> ConfigError {
    ConfigError::Server {
        name,
        value: value.to_string(),
        problem: problem.to_string(),
    }
}

impl ServerConfig {
    /// Applies the [`ENV_VARS`] that `lookup` knows (the process environment
    /// in `gestus serve`; a map in tests).
    pub fn apply_env(
        &mut self,
        lookup: impl Fn(&str) -> Option<String>,
    ) -> Result<(), ConfigError> {
        let number = |name: &'static str, v: &str| {
            v.trim()
                .parse::<u64>()
                .map_err(|e| server_error(name, v, e))
        };
        for (var, name) in ENV_VARS {
            let Some(v) = lookup(var) else { continue };
            match name {
                "listen" => self.listen = v,
                "model" => self.model = v,
                "token" => self.token = v,
                "admin_token" => self.admin_token = v,
                "structure" => self.structure = v,
                "lag_ms" => self.lag_ms = number(name, &v)?,
                "max_sessions" => self.max_sessions = number(name, &v)? as usize,
                "max_sessions_per_token" => {
                    self.max_sessions_per_token = number(name, &v)? as usize
                }
                "max_subscribers" => self.max_subscribers = number(name, &v)? as usize,
                "max_connections_per_ip" => {
                    self.max_connections_per_ip = number(name, &v)? as usize
                }
                "max_message_bytes" => self.max_message_bytes = number(name, &v)? as usize,
                _ => {
                    self.allowed_origins = v
                        .split(',')
                        .map(str::trim)
                        .filter(|s| !s.is_empty())
                        .map(String::from)
                        .collect()
                }
            }
        }
        Ok(())
    }

    /// Checks every setting once.
    pub fn check(&self) -> Result<ServerParams, ConfigError> {
        let listen = self
            .listen
            .parse::<SocketAddr>()
            .map_err(|e| server_error("listen", &self.listen, e))?;
        let structure = self
            .structure
            .parse::<Structure>()
            .map_err(|e| server_error("structure", &self.structure, e))?;
        if self.lag_ms > MAX_LAG_MS {
            return Err(server_error(
                "lag_ms",
                self.lag_ms,
                format!("at most {MAX_LAG_MS}"),
            ));
        }
        if self.max_sessions == 0 {
            return Err(server_error("max_sessions", 0, "must be at least 1"));
        }
        if self.max_subscribers == 0 {
            return Err(server_error("max_subscribers", 0, "must be at least 1"));
        }
        if self.max_message_bytes < 1024 {
            return Err(server_error(
                "max_message_bytes",
                self.max_message_bytes,
                "must be at least 1024",
            ));
        }
        if !(self.max_rate_factor.is_finite() && self.max_rate_factor >= 1.0) {
            return Err(server_error(
                "max_rate_factor",
                self.max_rate_factor,
                "must be at least 1",
            ));
        }
        if self.subscriber_queue == 0 {
            return Err(server_error("subscriber_queue", 0, "must be at least 1"));
        }
        if !self.admin_token.is_empty() && self.admin_token == self.token {
            // Else every client could reload the model.
            return Err(server_error(
                "admin_token",
                "(hidden)",
                "must differ from token",
            ));
        }
        let seconds = |name: &'static str, s: f64| {
            if s.is_finite() && s > 0.0 && s < 1e6 {
                Ok(Duration::from_secs_f64(s))
            } else {
                Err(server_error(
                    name,
                    s,
                    "must be a positive number of seconds",
                ))
            }
        };
        Ok(ServerParams {
            listen,
            model: (!self.model.is_empty()).then(|| PathBuf::from(&self.model)),
            lag_ms: self.lag_ms,
            structure,
            max_sessions: self.max_sessions,
            max_sessions_per_token: (self.max_sessions_per_token > 0)
                .then_some(self.max_sessions_per_token),
            max_subscribers: self.max_subscribers,
            max_connections_per_ip: (self.max_connections_per_ip > 0)
                .then_some(self.max_connections_per_ip),
            max_message_bytes: self.max_message_bytes,
            max_rate_factor: self.max_rate_factor,
            subscriber_queue: self.subscriber_queue,
            handshake_timeout: seconds("handshake_timeout_s", self.handshake_timeout_s)?,
            idle_timeout: seconds("idle_timeout_s", self.idle_timeout_s)?,
            ping_interval: seconds("ping_interval_s", self.ping_interval_s)?,
            shutdown_deadline: seconds("shutdown_deadline_s", self.shutdown_deadline_s)?,
            token: (!self.token.is_empty()).then(|| self.token.clone()),
            admin_token: (!self.admin_token.is_empty()).then(|| self.admin_token.clone()),
            allowed_origins: self.allowed_origins.clone(),
            vmc: None,
            vmc_allow: Vec::new(),
            record: RecordParams::default(),
            cluster: None,
        })
    }
}

impl ClusterConfig {
    /// Applies `GESTUS_NATS` and `GESTUS_NODE`, if `lookup` knows them.
    pub fn apply_env(&mut self, lookup: impl Fn(&str) -> Option<String>) {
        if let Some(v) = lookup("GESTUS_NATS") {
            self.nats = v;
        }
        if let Some(v) = lookup("GESTUS_NODE") {
            self.node = v;
        }
    }

    /// The checked settings; `None` when `nats` is empty (a single node).
    /// The node's name defaults to the host's (`/proc/sys/kernel/hostname`,
    /// else `HOSTNAME`), cut to what a name may hold.
    pub fn check(&self) -> Result<Option<ClusterParams>, ConfigError> {
        let error = |name, value: &str, problem: String| ConfigError::Cluster {
            name,
            value: value.to_string(),
            problem,
        };
        if self.nats.is_empty() {
            return Ok(None);
        }
        let addr = self
            .nats
            .parse::<async_nats::ServerAddr>()
            .map_err(|e| error("nats", &self.nats, format!("not a NATS URL ({e})")))?;
        let nats_shown = format!("{}://{}:{}", addr.scheme(), addr.host(), addr.port());
        let node = if self.node.is_empty() {
            host_name()
        } else {
            self.node.clone()
        };
        if node.is_empty()
            || node.len() > MAX_NODE_NAME
            || !node
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        {
            return Err(error(
                "node",
                &node,
                format!("a node name is 1 to {MAX_NODE_NAME} of A-Z a-z 0-9 _ -"),
            ));
        }
        let seconds = |name, s: f64| {
            (s.is_finite() && s > 0.0 && s <= 3600.0)
                .then(|| Duration::from_secs_f64(s))
                .ok_or_else(|| error(name, &s.to_string(), "seconds in (0, 3600]".into()))
        };
        let heartbeat = seconds("heartbeat_s", self.heartbeat_s)?;
        let node_timeout = seconds("node_timeout_s", self.node_timeout_s)?;
        if node_timeout < 3 * heartbeat {
            return Err(error(
                "node_timeout_s",
                &self.node_timeout_s.to_string(),
                format!("at least three heartbeats ({} s)", 3.0 * self.heartbeat_s),
            ));
        }
        Ok(Some(ClusterParams {
            nats: self.nats.clone(),
            nats_shown,
            node,
            heartbeat,
            node_timeout,
        }))
    }
}

/// The host's name, as far as a node name may hold it (other characters
/// become `-`).
fn host_name() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    name.trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '-'
            }
        })
        .take(MAX_NODE_NAME)
        .collect()
}

impl VmcConfig {
    /// The checked settings; `None` when VMC is off. The host is resolved
    /// once, here: a name that does not resolve is a start-up error, not a
    /// silent loss of every datagram.
    pub fn check(&self) -> Result<Option<VmcParams>, ConfigError> {
        let error = |name, value: &str, problem: String| ConfigError::Vmc {
            name,
            value: value.to_string(),
            problem,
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
    pub fn allowed(&self) -> Result<Vec<IpAddr>, ConfigError> {
        let mut ips = Vec::new();
        for host in &self.allow {
            let resolved = (host.as_str(), 0)
                .to_socket_addrs()
                .map_err(|e| ConfigError::Vmc {
                    name: "allow",
                    value: host.clone(),
                    problem: format!("not a host ({e})"),
                })?;
            ips.extend(resolved.map(|a| a.ip()));
        }
        Ok(ips)
    }
}

impl Default for ServerParams {
    fn default() -> Self {
        ServerConfig::default()
            .check()
            .expect("the default server settings are valid")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_default_file_is_the_built_in_default() {
        let text = include_str!("../config/default.toml");
        assert_eq!(Config::parse(text).unwrap(), Config::default());
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults() {
        let c = Config::parse("[prosody]\nf0_max_hz = 400.0\n").unwrap();
        assert_eq!(c.prosody.f0_max_hz, 400.0);
        assert_eq!(c.prosody.f0_min_hz, ProsodyConfig::default().f0_min_hz);
    }

    #[test]
    fn unknown_keys_are_errors() {
        let e = Config::parse("[prosody]\nf0_mx_hz = 400.0\n").unwrap_err();
        let shown = e.to_string();
        assert!(shown.contains("f0_mx_hz"), "{shown}");
        assert!(!shown.contains('\n'), "one line: {shown}");
        // The one-line form keeps toml's own error as its source.
        let source = std::error::Error::source(&e).expect("a source");
        assert!(source.to_string().contains('\n'), "{source}");
    }

    #[test]
    fn the_printed_configuration_reads_back_the_same() {
        let mut c = Config::default();
        c.server.token = "secret".into();
        c.server.allowed_origins = vec!["https://a.example".into()];
        assert_eq!(Config::parse(&c.to_toml()).unwrap(), c);
    }

    #[test]
    fn environment_variables_override_the_file() {
        let mut s = ServerConfig::default();
        let env = |k: &str| match k {
            "GESTUS_LISTEN" => Some("0.0.0.0:0".to_string()),
            "GESTUS_TOKEN" => Some("t0k".to_string()),
            "GESTUS_ADMIN_TOKEN" => Some("adm1n".to_string()),
            "GESTUS_LAG_MS" => Some("500".to_string()),
            "GESTUS_ALLOWED_ORIGINS" => Some("https://a.example, https://b.example".to_string()),
            _ => None,
        };
        s.apply_env(env).unwrap();
        let p = s.check().unwrap();
        assert_eq!(p.listen.port(), 0);
        assert_eq!(p.token.as_deref(), Some("t0k"));
        assert_eq!(p.admin_token.as_deref(), Some("adm1n"));
        assert_eq!(p.lag_ms, 500);
        assert_eq!(p.max_connections_per_ip, Some(64), "the default");
        let unlimited = |k: &str| (k == "GESTUS_MAX_CONNECTIONS_PER_IP").then(|| "0".to_string());
        let mut no_limit = s.clone();
        no_limit.apply_env(unlimited).unwrap();
        assert_eq!(no_limit.check().unwrap().max_connections_per_ip, None);
        assert_eq!(
            p.allowed_origins,
            ["https://a.example", "https://b.example"]
        );
        let bad = s.apply_env(|k| (k == "GESTUS_MAX_SESSIONS").then(|| "many".to_string()));
        assert!(bad.unwrap_err().to_string().contains("max_sessions"));
    }

    #[test]
    fn vmc_is_off_by_default_and_its_target_must_be_an_address() {
        assert_eq!(Config::default().vmc.check().unwrap(), None);
        let c = Config::parse("[vmc]\ntarget = \"127.0.0.1:39539\"\nsession = \"mic\"\n").unwrap();
        let p = c.vmc.check().unwrap().unwrap();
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
        assert!(Config::parse("[vmc]\nport = 1\n").is_err());
    }

    #[test]
    fn the_vmc_allow_list_is_resolved_once_and_a_bad_host_is_an_error() {
        assert!(Config::default().vmc.allowed().unwrap().is_empty());
        let c = Config::parse("[vmc]\nallow = [\"127.0.0.1\", \"::1\", \"localhost\"]\n").unwrap();
        let ips = c.vmc.allowed().unwrap();
        let loopback: IpAddr = [127, 0, 0, 1].into();
        assert_eq!(ips[..2], [loopback, std::net::Ipv6Addr::LOCALHOST.into()]);
        assert!(ips[2..].iter().all(|ip| ip.is_loopback()), "{ips:?}");
        let bad = Config::parse("[vmc]\nallow = [\"no such host\"]\n").unwrap();
        let e = bad.vmc.allowed().unwrap_err().to_string();
        assert!(e.starts_with("vmc setting allow = \"no such host\""), "{e}");
    }

    #[test]
    fn out_of_range_server_settings_are_errors() {
        for (text, name) in [
            ("listen = \"nowhere\"", "listen"),
            ("lag_ms = 100000", "lag_ms"),
            ("structure = \"q\"", "structure"),
            ("max_rate_factor = 0.5", "max_rate_factor"),
            ("max_subscribers = 0", "max_subscribers"),
            ("idle_timeout_s = -1.0", "idle_timeout_s"),
            ("token = \"t\"\nadmin_token = \"t\"", "admin_token"),
        ] {
            let c = Config::parse(&format!("[server]\n{text}\n")).unwrap();
            let e = c.server.check().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }

    #[test]
    fn the_cluster_is_off_by_default_and_its_settings_are_checked() {
        assert_eq!(Config::default().cluster.check().unwrap(), None);
        let mut c = Config::parse("[cluster]\nnats = \"nats://127.0.0.1:4222\"\nnode = \"a-1\"\n")
            .unwrap()
            .cluster;
        let p = c.check().unwrap().unwrap();
        assert_eq!(
            (p.node.as_str(), p.heartbeat),
            ("a-1", Duration::from_secs(1))
        );
        assert_eq!(p.node_timeout, Duration::from_secs(5));
        c.apply_env(|k| match k {
            "GESTUS_NATS" => Some("nats://nats:4222".into()),
            "GESTUS_NODE" => Some("pod-7f9c".into()),
            _ => None,
        });
        let p = c.check().unwrap().unwrap();
        assert_eq!(
            (p.nats.as_str(), p.node.as_str()),
            ("nats://nats:4222", "pod-7f9c")
        );
        let named = Config::parse("[cluster]\nnats = \"nats://127.0.0.1:4222\"\n").unwrap();
        let host = named.cluster.check().unwrap().unwrap().node;
        assert!(!host.is_empty() && host.len() <= MAX_NODE_NAME, "{host:?}");
        let bad_url = ClusterConfig {
            nats: "http://[::1".into(),
            ..ClusterConfig::default()
        };
        let e = bad_url.check().unwrap_err().to_string();
        assert!(e.starts_with("cluster setting nats"), "{e}");
        for (text, name) in [
            ("node = \"a.b\"", "node"),
            ("node = \"a b\"", "node"),
            (&format!("node = \"{}\"", "n".repeat(65)), "node"),
            ("heartbeat_s = 0.0", "heartbeat_s"),
            ("heartbeat_s = 2.0\nnode_timeout_s = 3.0", "node_timeout_s"),
        ] {
            let c = Config::parse(&format!("[cluster]\nnats = \"nats://h:4222\"\n{text}\n"));
            let c = match c {
                Ok(c) => c,
                Err(e) => panic!("{text}: {e}"),
            };
            let e = c.cluster.check().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("cluster setting {name}")),
                "{text}: {e}"
            );
        }
    }
}
