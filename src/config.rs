//! Configuration files: `config/default.toml` documents every setting with
//! its default; a user's file may set any subset (serde + toml). Unknown keys
//! are errors, so a typo never passes silently.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::prosody::ProsodyConfig;

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub prosody: ProsodyConfig,
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
}

impl Config {
    /// Reads a TOML file; missing settings keep their defaults.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: name.clone(),
            source,
        })?;
        Config::parse(&text).map_err(|message| ConfigError::Parse {
            path: name,
            message,
        })
    }

    /// Parses TOML text; the error is one line.
    pub fn parse(text: &str) -> Result<Config, String> {
        toml::from_str(text).map_err(|e| e.to_string().replace('\n', " ").trim().to_string())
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
        assert!(e.contains("f0_mx_hz"), "{e}");
        assert!(!e.contains('\n'));
    }
}
