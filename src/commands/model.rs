//! `gestus model inspect`, and the model every command loads.

use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};

use super::output::ignore_broken_pipe;
use crate::model::Model;

/// The model bundle at `path`, or the built-in model.
pub fn load(path: Option<&Path>) -> Result<Model> {
    Ok(match path {
        Some(path) => Model::load(path)?,
        None => Model::default_model()?,
    })
}

/// A summary of the model file at `path` on stdout, or (`json`) the whole
/// model as its documented JSON form.
pub fn inspect(path: &Path, json: bool) -> Result<()> {
    let model = Model::load(path)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    if json {
        writeln!(out, "{}", model.to_json_string()?)
    } else {
        let bytes = std::fs::metadata(path)
            .with_context(|| format!("{}: cannot read", path.display()))?
            .len();
        write!(out, "{}", model.summary()).and_then(|()| {
            writeln!(
                out,
                "file size: {:.2} MB ({bytes} bytes)",
                bytes as f64 / 1e6
            )
        })
    }
    .and_then(|()| out.flush())
    .or_else(ignore_broken_pipe)
}
