//! The `[server]` settings ([`ServerConfig`], as written; environment
//! variables in [`ENV_VARS`], then `gestus serve`'s flags, override them),
//! checked once by [`ServerConfig::check`] into the [`ServerParams`] the
//! server runs with, which also carry the checked `[vmc]`, `[record]` and
//! `[nats]` tables of their own modules.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::nats::config::NatsParams;
use super::record::RecordParams;
use super::vmc::VmcParams;
use gestus_core::hsmm::Structure;
use gestus_core::pipeline::MAX_LAG_MS;
use gestus_core::settings::SettingError;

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
    /// ([`super::vmc::VmcConfig::allowed`]).
    pub vmc_allow: Vec<IpAddr>,
    /// Where recordings go and their limits (`[record]`).
    pub record: RecordParams,
    /// The cluster this server joins through NATS; `None`: it runs alone.
    pub nats: Option<NatsParams>,
}

fn server_error(name: &'static str, value: impl ToString, problem: impl ToString) -> SettingError {
    SettingError::new("server", name, value.to_string(), problem.to_string())
}

impl ServerConfig {
    /// Applies the [`ENV_VARS`] that `lookup` knows (the process environment
    /// in `gestus serve`; a map in tests).
    pub fn apply_env(
        &mut self,
        lookup: impl Fn(&str) -> Option<String>,
    ) -> Result<(), SettingError> {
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
    pub fn check(&self) -> Result<ServerParams, SettingError> {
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
            nats: None,
        })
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
            let c: ServerConfig = gestus_core::settings::from_toml(text).unwrap();
            let e = c.check().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }
}
