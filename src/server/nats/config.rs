//! The `[nats]` settings of a node joined to others through a NATS server
//! ([`NatsConfig`], `gestus serve --nats`/`--node`, `GESTUS_NATS`,
//! `GESTUS_NODE`), checked once into the [`NatsParams`] the node runs with.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use gestus_core::settings::SettingError;

/// The `[nats]` table: several servers joined through a NATS server
/// ([`super`]). Read from `[cluster]` too, its old name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NatsConfig {
    /// The NATS server, `nats://HOST:PORT`; empty: a single node.
    pub nats: String,
    /// This node's name, unique in the cluster; empty: the host name.
    pub node: String,
    /// Seconds between heartbeats (the directory's refresh).
    pub heartbeat_s: f64,
    /// A node silent this long is lost, seconds.
    pub node_timeout_s: f64,
}

impl Default for NatsConfig {
    fn default() -> Self {
        NatsConfig {
            nats: String::new(),
            node: String::new(),
            heartbeat_s: 1.0,
            node_timeout_s: 5.0,
        }
    }
}

/// The checked `[nats]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct NatsParams {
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

impl NatsConfig {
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
    pub fn check(&self) -> Result<Option<NatsParams>, SettingError> {
        let error = |name, value: &str, problem: String| {
            SettingError::new("nats", name, format!("{value:?}"), problem)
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
        Ok(Some(NatsParams {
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

#[cfg(test)]
mod tests {
    use super::*;
    use gestus_core::settings::from_toml;

    #[test]
    fn nats_is_off_by_default_and_its_settings_are_checked() {
        assert_eq!(NatsConfig::default().check().unwrap(), None);
        let mut c: NatsConfig =
            from_toml("nats = \"nats://127.0.0.1:4222\"\nnode = \"a-1\"\n").unwrap();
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
        let named: NatsConfig = from_toml("nats = \"nats://127.0.0.1:4222\"\n").unwrap();
        let host = named.check().unwrap().unwrap().node;
        assert!(!host.is_empty() && host.len() <= MAX_NODE_NAME, "{host:?}");
        let bad_url = NatsConfig {
            nats: "http://[::1".into(),
            ..NatsConfig::default()
        };
        let e = bad_url.check().unwrap_err().to_string();
        assert!(e.starts_with("nats setting nats"), "{e}");
        for (text, name) in [
            ("node = \"a.b\"", "node"),
            ("node = \"a b\"", "node"),
            (&format!("node = \"{}\"", "n".repeat(65)), "node"),
            ("heartbeat_s = 0.0", "heartbeat_s"),
            ("heartbeat_s = 2.0\nnode_timeout_s = 3.0", "node_timeout_s"),
        ] {
            let c = from_toml::<NatsConfig>(&format!("nats = \"nats://h:4222\"\n{text}\n"));
            let c = match c {
                Ok(c) => c,
                Err(e) => panic!("{text}: {e}"),
            };
            let e = c.check().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("nats setting {name}")),
                "{text}: {e}"
            );
        }
    }
}
