//! `corpus.toml`, the corpus manifest (`proto/corpus.md`): a list of sessions, each a
//! BVH take, its WAV, the group it belongs to (for leave-one-group-out) and
//! its affect — a CSV of `t,activation,valence,dominance` or a categorical
//! emotion label. Paths are relative to the manifest's folder.
//!
//! ```toml
//! version = 1
//! name = "synthetic"
//! [joint_map]                 # optional; else detected from joint names
//! left_upper_arm = "LeftArm"
//! # … (see mocap::JointMapSpec)
//! [[session]]
//! id = "s01"
//! group = "speaker1"
//! bvh = "s01.bvh"
//! wav = "s01.wav"
//! offset_s = 0.0              # audio time = mocap time + offset_s
//! affect_csv = "s01.affect.csv"   # or: emotion = "happy"
//! labels_csv = "s01.labels.csv"   # optional ground truth: frame,t,class
//! f0_csv = "s01.f0.csv"           # optional ground truth: frame,t,f0_hz
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use gestus_core::mocap::JointMapSpec;
use gestus_core::settings::TomlError;

/// The manifest format version this build reads and writes.
pub const MANIFEST_VERSION: u32 = 1;

/// A whole `corpus.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub version: u32,
    #[serde(default)]
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_map: Option<JointMapSpec>,
    #[serde(rename = "session", default)]
    pub sessions: Vec<SessionEntry>,
}

/// One session of the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionEntry {
    pub id: String,
    pub group: String,
    pub bvh: PathBuf,
    pub wav: PathBuf,
    /// Audio time minus mocap time, seconds.
    #[serde(default)]
    pub offset_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub affect_csv: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emotion: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels_csv: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f0_csv: Option<PathBuf>,
}

impl Manifest {
    /// The manifest as TOML text.
    pub fn to_toml(&self) -> String {
        // Serialising plain strings, numbers and paths cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses TOML text (the syntax and the fields; the files it names are
    /// checked by validation).
    pub fn parse(text: &str) -> Result<Manifest, TomlError> {
        gestus_core::settings::from_toml(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_example_parses_and_round_trips() {
        let text = r#"
version = 1
name = "synthetic"
[[session]]
id = "s01"
group = "speaker1"
bvh = "s01.bvh"
wav = "s01.wav"
offset_s = 0.5
affect_csv = "s01.affect.csv"
[[session]]
id = "s02"
group = "speaker2"
bvh = "s02.bvh"
wav = "s02.wav"
emotion = "happy"
"#;
        let m = Manifest::parse(text).unwrap();
        assert_eq!(m.sessions.len(), 2);
        assert_eq!(m.sessions[0].offset_s, 0.5);
        assert_eq!(m.sessions[1].emotion.as_deref(), Some("happy"));
        assert_eq!(Manifest::parse(&m.to_toml()).unwrap(), m);
    }
}
