//! The model file: one gzip stream (RFC 1952, nothing before it) of one
//! UTF-8 JSON object, the [`Model`] with a `"format": "gestus-model"` key
//! in front:
//!
//! ```text
//! {"format":"gestus-model","version":1,"description":"…","fps":40,"prosody":{…},…}
//! ```
//!
//! Why: gzip and JSON are read by every language and by `zcat | jq`; JSON
//! prints every float in its shortest round-trip form, so a model loads
//! bit-identical to what was saved; the gzip CRC catches damaged bytes.
//! `proto/model.schema.json` documents every field.
//!
//! Recognising a file, in order: the gzip magic `1f 8b` (else "not
//! gzip-compressed"); the gzip stream and its CRC; the JSON. Only when the
//! full parse fails is the document read again for its `format` and
//! `version` alone, so that a file from a newer gestus, or some other JSON,
//! is named as such rather than as the field the parse tripped on — and the
//! common case pays nothing for it. A parse error names the JSON path of
//! the bad value (`pool[3].rotations[17][1]: invalid type: null, …`).
//! Loading then runs [`Model::validate`]; saving runs it first, so every
//! file written loads.

use std::io::{Read, Write};
use std::path::Path;

use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use flate2::Compression;
use serde::{Deserialize, Serialize};

use super::bundle::{
    check_version, EmissionWeight, HsmmParameters, Model, PoolSegment, SkeletonSpec,
};
use super::error::ModelError;
use crate::affect::AffectModel;
use crate::hsmm::emission::EmissionParameters;
use crate::prosody::ProsodyConfig;

/// The value of the `format` key.
pub const FORMAT: &str = "gestus-model";

/// The two bytes every gzip stream starts with.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Largest decompressed JSON accepted, bytes: far above any real model, it
/// stops a gzip bomb from exhausting memory.
const MAX_JSON_BYTES: u64 = 1 << 30;

impl ModelError {
    fn in_file(self, path: &Path) -> ModelError {
        match self {
            e @ (ModelError::Read { .. } | ModelError::Write { .. }) => e,
            e => ModelError::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            },
        }
    }
}

/// The file's JSON object, written: the format tag, then the model's fields.
#[derive(Serialize)]
struct Tagged<'a> {
    format: &'static str,
    #[serde(flatten)]
    model: &'a Model,
}

/// The file's JSON object, read. The fields are [`Model`]'s (destructured
/// in [`Stored::into_model`], so a field added there cannot be forgotten
/// here) plus `format`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Stored {
    format: String,
    version: u32,
    description: String,
    fps: u32,
    prosody: ProsodyConfig,
    affect: AffectModel,
    hsmm: HsmmParameters,
    emissions: Vec<EmissionParameters>,
    pool: Vec<PoolSegment>,
    skeleton: SkeletonSpec,
    #[serde(default)]
    emission_weights: Vec<EmissionWeight>,
}

impl Stored {
    fn into_model(self) -> (String, Model) {
        let Stored {
            format,
            version,
            description,
            fps,
            prosody,
            affect,
            hsmm,
            emissions,
            pool,
            skeleton,
            emission_weights,
        } = self;
        let model = Model {
            version,
            description,
            fps,
            prosody,
            affect,
            hsmm,
            emissions,
            pool,
            skeleton,
            emission_weights,
        };
        (format, model)
    }
}

/// Just the header keys; everything else is skipped unparsed.
#[derive(Deserialize)]
struct Header {
    format: Option<serde_json::Value>,
    version: Option<serde_json::Value>,
}

fn check_format(format: &str) -> Result<(), ModelError> {
    if format == FORMAT {
        Ok(())
    } else {
        Err(ModelError::NotAModel(format!(
            "\"format\" is \"{format}\", not \"{FORMAT}\""
        )))
    }
}

/// Explains a failed parse: the header if it is what is wrong, else the
/// JSON path and problem of the first bad value.
fn explain_parse_failure(json: &[u8]) -> ModelError {
    let is_object = json.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if !is_object && serde_json::from_slice::<serde::de::IgnoredAny>(json).is_ok() {
        return ModelError::NotAModel("the JSON is not an object".into());
    }
    // Only for an object: serde would read a struct from an array too.
    let header = is_object
        .then(|| serde_json::from_slice::<Header>(json).ok())
        .flatten();
    if let Some(header) = header {
        match header.format {
            Some(serde_json::Value::String(f)) => {
                if let Err(e) = check_format(&f) {
                    return e;
                }
            }
            Some(other) => {
                return ModelError::NotAModel(format!("\"format\" is {other}, not \"{FORMAT}\""))
            }
            None => {
                return ModelError::NotAModel(format!("no \"format\": \"{FORMAT}\" key"));
            }
        }
        if let Some(version) = header.version.as_ref().and_then(serde_json::Value::as_u64) {
            if let Err(e) = check_version(version) {
                return e;
            }
        }
    }
    let mut de = serde_json::Deserializer::from_slice(json);
    match serde_path_to_error::deserialize::<_, Stored>(&mut de) {
        Err(e) if e.path().iter().next().is_some() => {
            ModelError::Json(format!("at {}: {}", e.path(), e.inner()))
        }
        Err(e) => ModelError::Json(e.into_inner().to_string()),
        Ok(_) => ModelError::Json("trailing characters after the model".into()),
    }
}

impl Model {
    /// The JSON form (uncompressed, compact), as in the file.
    pub fn to_json_string(&self) -> Result<String, ModelError> {
        serde_json::to_string(&Tagged {
            format: FORMAT,
            model: self,
        })
        .map_err(|e| ModelError::Json(e.to_string()))
    }

    /// The model of a JSON form, checked ([`Model::validate`]).
    pub fn from_json_str(json: &str) -> Result<Model, ModelError> {
        Model::from_json_slice(json.as_bytes())
    }

    fn from_json_slice(json: &[u8]) -> Result<Model, ModelError> {
        let (format, model) = serde_json::from_slice::<Stored>(json)
            .map_err(|_| explain_parse_failure(json))?
            .into_model();
        check_format(&format)?;
        model.validate()?;
        Ok(model)
    }

    /// The model file's bytes: the gzip-compressed JSON form. Validates
    /// first, so that what is written can be loaded.
    pub fn to_file_bytes(&self) -> Result<Vec<u8>, ModelError> {
        self.validate()?;
        let json = self.to_json_string()?;
        let mut gz = GzEncoder::new(Vec::with_capacity(json.len() / 3), Compression::default());
        gz.write_all(json.as_bytes())
            .and_then(|()| gz.finish())
            .map_err(ModelError::Compress)
    }

    /// The model in a file's bytes, checked.
    pub fn from_file_bytes(bytes: &[u8]) -> Result<Model, ModelError> {
        if !bytes.starts_with(&GZIP_MAGIC) {
            return Err(ModelError::NotGzip);
        }
        let mut json = Vec::with_capacity(bytes.len() * 4);
        GzDecoder::new(bytes)
            .take(MAX_JSON_BYTES + 1)
            .read_to_end(&mut json)
            .map_err(ModelError::Decompress)?;
        if json.len() as u64 > MAX_JSON_BYTES {
            return Err(ModelError::NotAModel(format!(
                "decompresses to more than {MAX_JSON_BYTES} bytes"
            )));
        }
        Model::from_json_slice(&json)
    }

    /// Writes the model file (validated first; see [`Model::to_file_bytes`]).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        let path = path.as_ref();
        let bytes = self.to_file_bytes().map_err(|e| e.in_file(path))?;
        std::fs::write(path, bytes).map_err(|source| ModelError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads and checks a model file; every error names the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Model::from_file_bytes(&bytes).map_err(|e| e.in_file(path))
    }
}

/// The default model's file, built into the binary so `gestus` works from
/// any folder with no `--model`. It is rebuilt by
/// `gestus corpus synth --out /tmp/synthetic --seed 1 &&
/// gestus train /tmp/synthetic --out models/default.gmodel` (the default
/// synthetic corpus; training is seeded).
pub const DEFAULT_MODEL_FILE: &[u8] = include_bytes!("../../../../models/default.gmodel");

impl Model {
    /// The default model (trained on the default synthetic corpus).
    pub fn default_model() -> Result<Model, ModelError> {
        Model::from_file_bytes(DEFAULT_MODEL_FILE)
    }
}
