//! `gestus corpus synth` (a synthetic corpus with planted gestures) and
//! `gestus corpus import` (a manifest for a public dataset's folder).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use gestus_train::corpus::import::{import, Layout};
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::corpus::MANIFEST_FILE;

/// Writes the synthetic corpus `config` describes to the folder `out`.
pub fn synth(out: &Path, config: SynthConfig) -> Result<()> {
    let minutes = config.sessions as f64 * config.minutes_per_session;
    let params = config.check()?;
    let manifest = write_corpus(out, &params)?;
    eprintln!(
        "wrote {} sessions ({:.1} minutes) to {}",
        manifest.sessions.len(),
        minutes,
        out.join(MANIFEST_FILE).display()
    );
    Ok(())
}

/// Writes a manifest for the dataset folder `dir` in `layout` to `out`
/// (default: `dir/corpus.toml`).
pub fn import_manifest(layout: Layout, dir: &Path, out: Option<PathBuf>) -> Result<()> {
    let out = out.unwrap_or_else(|| dir.join(MANIFEST_FILE));
    let out_dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let result = import(layout, dir, &out_dir)?;
    for note in &result.notes {
        eprintln!("gestus: note: {note}");
    }
    std::fs::write(&out, result.manifest.to_toml())
        .with_context(|| format!("{}: cannot write", out.display()))?;
    eprintln!(
        "gestus: wrote {} sessions to {}",
        result.manifest.sessions.len(),
        out.display()
    );
    Ok(())
}
