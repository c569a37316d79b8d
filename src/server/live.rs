//! The live model: what new sessions start on ([`LiveModel`]: the model,
//! its shared tables, its file and hash), and the checks a model passes
//! before the server serves it, at start-up and at a reload (SIGHUP or
//! `POST /v1/admin/reload`, [`Sessions::reload`](super::session::Sessions::reload)).
//! Not a stage (no delay).
//!
//! Every session holds the `Arc<LiveModel>` it started on (its engine, its
//! subscribers' views, its recorder use that one), so a reload changes what
//! the next session gets and nothing a running one does; the old model's
//! memory is freed with its last session. A reload reads, checks and builds
//! the new model completely before it swaps it in, so a file that is bad,
//! incompatible or gone changes nothing.
//!
//! The hash is the SHA-256 of the model file's bytes as read (so
//! `sha256sum model.gmodel` names the same one), of the built-in
//! `models/default.gmodel`, or — for a model handed in-process, which has
//! no file — of its JSON form ([`Model::to_json_string`]), computed when
//! first asked for.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::server::settings::ServerParams;
use gestus_core::model::file::DEFAULT_MODEL_FILE;
use gestus_core::model::{Model, ModelError, SkeletonSpec};
use gestus_core::pipeline::{PipelineError, SharedModel};

/// Hex digits of the hash in log lines (the whole one is in `GET /v1/model`).
const SHORT_HASH_DIGITS: usize = 12;

/// A model as the server serves it.
pub struct LiveModel {
    pub model: Arc<Model>,
    /// The model's read-only tables, one copy for all its sessions.
    pub shared: Arc<SharedModel>,
    /// The file it was read from; `None`: the built-in model, or one handed
    /// in-process.
    pub file: Option<PathBuf>,
    hash: OnceLock<String>,
}

/// What `GET /v1/model` and a reload tell about the live model
/// (`proto/stream-v1/server/model.schema.json`).
#[derive(Clone, Debug, Serialize)]
pub struct ModelInfo {
    pub description: String,
    /// SHA-256, lowercase hex (module doc).
    pub hash: String,
    /// The file it was read from; `null`: the built-in model.
    pub file: Option<String>,
    pub classes: usize,
    /// Every structure it can serve.
    pub structures: Vec<String>,
}

/// Why a model cannot be served.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    #[error("the server runs the built-in model: there is no model file to read again (start it with --model FILE)")]
    NoFile,
    #[error("cannot read: {0}")]
    Read(std::io::Error),
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A valid model this server's configuration cannot serve.
    #[error("incompatible: {0}")]
    Incompatible(String),
    #[error("cannot build its tables: {0}")]
    Tables(#[from] PipelineError),
    #[error("cannot start the thread that fills its bounds: {0}")]
    Warm(std::io::Error),
}

impl LoadError {
    /// The HTTP status of a refused `POST /v1/admin/reload`: 409 when the
    /// server has no file to read, 422 when the file is not servable.
    pub fn http_status(&self) -> u16 {
        match self {
            LoadError::NoFile => 409,
            _ => 422,
        }
    }
}

/// SHA-256 of `bytes`, lowercase hex.
fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl LiveModel {
    /// Reads and parses the model file at `path` (`None`: the built-in
    /// model): the model and its hash. Blocking (a file read and a parse
    /// of megabytes): not on a runtime worker.
    pub fn read(path: Option<&Path>) -> Result<(Model, String), LoadError> {
        let file;
        let bytes = match path {
            Some(p) => {
                file = std::fs::read(p).map_err(LoadError::Read)?;
                &file[..]
            }
            None => DEFAULT_MODEL_FILE,
        };
        Ok((Model::from_file_bytes(bytes)?, sha256_hex(bytes)))
    }

    /// `model` ready to serve: its shared tables built, and a thread started
    /// that fills every class pair's unit-selection bounds, off the first
    /// sessions' frames (a session that needs one meanwhile waits for it).
    /// `hash`: the file's ([`LiveModel::read`]); `None`: of the JSON form.
    pub fn new(
        model: Arc<Model>,
        file: Option<PathBuf>,
        hash: Option<String>,
    ) -> Result<Self, LoadError> {
        let shared = SharedModel::new(&model)?;
        let pool = shared.pool().clone();
        std::thread::Builder::new()
            .name("gestus-warm".into())
            .spawn(move || gestus_core::animation::fill_transition_bounds(&pool))
            .map_err(LoadError::Warm)?;
        let known = OnceLock::new();
        if let Some(h) = hash {
            let _ = known.set(h);
        }
        Ok(LiveModel {
            model,
            shared,
            file,
            hash: known,
        })
    }

    /// SHA-256, lowercase hex (module doc).
    pub fn hash(&self) -> &str {
        self.hash
            .get_or_init(|| sha256_hex(self.model.to_json_string().unwrap_or_default().as_bytes()))
    }

    /// The hash's first digits, for log lines.
    pub fn short_hash(&self) -> &str {
        &self.hash()[..SHORT_HASH_DIGITS]
    }

    /// Its file for log lines: the path, or `built-in`.
    pub fn file_name(&self) -> String {
        self.file
            .as_ref()
            .map_or_else(|| "built-in".into(), |f| f.display().to_string())
    }

    pub fn info(&self) -> ModelInfo {
        ModelInfo {
            description: self.model.description.clone(),
            hash: self.hash().to_string(),
            file: self.file.as_ref().map(|f| f.display().to_string()),
            classes: self.model.classes(),
            structures: self
                .model
                .structures()
                .iter()
                .map(ToString::to_string)
                .collect(),
        }
    }
}

/// Whether this server can serve `model`: the checks of start-up and of
/// every reload. Its configured default structure (`[server] structure`,
/// what a `start` naming none gets) must be one the model can serve; with
/// the server-wide VMC sender on (`vmc_skeleton`: the skeleton its encoder
/// was built for, at start-up) the skeleton must be that one, as the
/// receiver's avatar is bound to the bones it has been sent.
pub fn check_servable(
    model: &Model,
    params: &ServerParams,
    vmc_skeleton: Option<&SkeletonSpec>,
) -> Result<(), LoadError> {
    if let Err(e) = model.emission_model(params.structure) {
        return Err(LoadError::Incompatible(format!(
            "it cannot serve the configured structure {}: {e}",
            params.structure
        )));
    }
    if vmc_skeleton.is_some_and(|s| *s != model.skeleton) {
        return Err(LoadError::Incompatible(
            "its skeleton differs from the one the [vmc] sender was started with (restart the server to change it)".into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hash_is_sha256_in_hex_and_the_built_in_model_is_servable() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        let (model, hash) = LiveModel::read(None).unwrap();
        assert_eq!(hash, sha256_hex(DEFAULT_MODEL_FILE));
        check_servable(&model, &ServerParams::default(), None).unwrap();
    }

    #[test]
    fn a_default_structure_the_model_cannot_serve_is_incompatible() {
        let (model, _) = LiveModel::read(None).unwrap();
        let params = ServerParams::default();
        let mut bare = model.clone();
        bare.emissions.clear();
        let e = check_servable(&bare, &params, None).unwrap_err();
        assert!(
            matches!(&e, LoadError::Incompatible(m) if m.contains("p|ahat")),
            "{e}"
        );
        let mut other = model.skeleton.clone();
        other.units = "m".into();
        check_servable(&model, &params, Some(&model.skeleton)).unwrap();
        let e = check_servable(&model, &params, Some(&other)).unwrap_err();
        assert!(e.to_string().contains("[vmc]"), "{e}");
    }
}
