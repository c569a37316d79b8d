//! The `[record]` table and its checked form: where recordings go and
//! their limits ([`super`] says what they limit). Its own file, so that
//! `crate::config` can hold the table without depending on the recorder.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// The WAV format's sizes are 32-bit.
pub const MAX_BYTES_LIMIT: u64 = u32::MAX as u64;
/// Smallest `max_bytes`: room for a header and a little motion.
pub const MIN_MAX_BYTES: u64 = 64 * 1024;

/// The `[record]` table (see `config/default.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Where recordings go; empty: recording is off.
    pub dir: String,
    /// One recording's BVH, JSON lines and WAV together, bytes at most.
    pub max_bytes: u64,
    /// Recordings the directory may hold (live ones included).
    pub max_recordings: usize,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            dir: String::new(),
            max_bytes: 1 << 30,
            max_recordings: 100,
        }
    }
}

/// The checked `[record]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordParams {
    /// `None`: recording is off.
    pub dir: Option<PathBuf>,
    pub max_bytes: u64,
    pub max_recordings: usize,
}

impl Default for RecordParams {
    fn default() -> Self {
        RecordConfig::default()
            .check()
            .expect("the default record settings are valid")
    }
}

/// A `[record]` setting out of range.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordConfigError {
    #[error("record setting {name} = {value}: {problem}")]
    Setting {
        name: &'static str,
        value: String,
        problem: String,
    },
}

impl RecordConfig {
    /// Checks every setting once.
    pub fn check(&self) -> Result<RecordParams, RecordConfigError> {
        let bad = |name, value: &dyn std::fmt::Display, problem: String| {
            Err(RecordConfigError::Setting {
                name,
                value: value.to_string(),
                problem,
            })
        };
        if !(MIN_MAX_BYTES..=MAX_BYTES_LIMIT).contains(&self.max_bytes) {
            return bad(
                "max_bytes",
                &self.max_bytes,
                format!("must be from {MIN_MAX_BYTES} to {MAX_BYTES_LIMIT} (WAV sizes are 32-bit)"),
            );
        }
        if self.max_recordings == 0 {
            return bad("max_recordings", &0, "must be at least 1".into());
        }
        Ok(RecordParams {
            dir: (!self.dir.is_empty()).then(|| PathBuf::from(&self.dir)),
            max_bytes: self.max_bytes,
            max_recordings: self.max_recordings,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limits_are_checked() {
        assert_eq!(RecordParams::default().dir, None);
        for (max_bytes, max_recordings, name) in [
            (1000, 10, "max_bytes"),
            (1 << 33, 10, "max_bytes"),
            (1 << 20, 0, "max_recordings"),
        ] {
            let c = RecordConfig {
                dir: "x".into(),
                max_bytes,
                max_recordings,
            };
            let e = c.check().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }
}
