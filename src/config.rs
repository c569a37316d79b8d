//! Configuration files: `config/default.toml` documents every setting with
//! its default; a user's file may set any subset (serde + toml). Unknown keys
//! are errors, so a typo never passes silently.
//!
//! [`Config`] only assembles the tables; each table's struct and checks
//! live beside the code it sets: `[prosody]` in
//! `gestus_core::prosody::ProsodyConfig`, `[server]` in
//! [`crate::server::settings`], `[vmc]` in [`crate::server::vmc`],
//! `[record]` in [`crate::server::record`] and `[nats]` in
//! [`crate::server::nats::config`]. The `[nats]` table was called
//! `[cluster]`; a file that still says `[cluster]` is read as `[nats]`,
//! with a warning in [`Config::warnings`].

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::server::nats::config::NatsConfig;
use crate::server::record::RecordConfig;
use crate::server::settings::ServerConfig;
use crate::server::vmc::VmcConfig;
use gestus_core::prosody::ProsodyConfig;
use gestus_core::settings::TomlError;

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub prosody: ProsodyConfig,
    pub server: ServerConfig,
    pub vmc: VmcConfig,
    /// `[record]`: recordings of live sessions (`docs/recording.md`).
    pub record: RecordConfig,
    /// `[nats]`: nodes joined through NATS (`docs/deploy.md`).
    pub nats: NatsConfig,
    /// `[cluster]`, the old name of `[nats]`: moved into `nats` by
    /// [`Config::parse`], never written.
    #[serde(skip_serializing)]
    cluster: Option<NatsConfig>,
    /// What reading the file found worth telling the user (an old table
    /// name), one line each.
    #[serde(skip)]
    pub warnings: Vec<String>,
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

    /// Parses TOML text; a `[cluster]` table becomes `[nats]` (both at once
    /// are an error, as one would silently lose the other).
    pub fn parse(text: &str) -> Result<Config, TomlError> {
        let mut config: Config = gestus_core::settings::from_toml(text)?;
        if let Some(old) = config.cluster.take() {
            if config.nats != NatsConfig::default() {
                return Err(TomlError(serde::de::Error::custom(
                    "both [nats] and [cluster], its old name: keep [nats] only",
                )));
            }
            config.nats = old;
            config
                .warnings
                .push("the [cluster] table is now called [nats]; read as [nats]".into());
        }
        Ok(config)
    }

    /// The configuration as TOML (what `gestus serve --print-config` shows).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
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
    fn the_old_cluster_table_is_read_as_nats_with_a_warning() {
        let old =
            Config::parse("[cluster]\nnats = \"nats://127.0.0.1:4222\"\nnode = \"a\"\n").unwrap();
        let new =
            Config::parse("[nats]\nnats = \"nats://127.0.0.1:4222\"\nnode = \"a\"\n").unwrap();
        assert_eq!(old.nats, new.nats);
        assert_eq!(old.nats.node, "a");
        assert!(new.warnings.is_empty());
        assert_eq!(old.warnings.len(), 1);
        assert!(old.warnings[0].contains("[nats]"), "{:?}", old.warnings);
        // Written back under its new name only.
        let printed = old.to_toml();
        assert!(
            printed.contains("[nats]") && !printed.contains("[cluster]"),
            "{printed}"
        );
        let both = Config::parse("[cluster]\nnode = \"a\"\n[nats]\nnode = \"b\"\n").unwrap_err();
        assert!(
            both.to_string().contains("both [nats] and [cluster]"),
            "{both}"
        );
    }
}
