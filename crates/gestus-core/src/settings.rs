//! What every settings file shares: the one TOML error type that the
//! server's configuration, the corpus manifest and `corpus.toml` all report.
//! Each table's own struct and checks live beside the code it sets
//! (`prosody::ProsodyConfig`, the server's tables in `gestus::server`).
//! No frames, no delay.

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

/// Parses a TOML document into `T`, the error on one line.
pub fn from_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, TomlError> {
    toml::from_str(text).map_err(TomlError)
}

/// A setting out of its range or of the wrong form: which table, which
/// setting, its value as the user wrote it, and what is wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{table} setting {name} = {value}: {problem}")]
pub struct SettingError {
    pub table: &'static str,
    pub name: &'static str,
    pub value: String,
    pub problem: String,
}

impl SettingError {
    pub fn new(table: &'static str, name: &'static str, value: String, problem: String) -> Self {
        SettingError {
            table,
            name,
            value,
            problem,
        }
    }
}
