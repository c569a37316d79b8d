//! `gestus train`: a model bundle from a corpus; a one-line report of the
//! time each step took goes to stderr.

use std::path::Path;

use anyhow::Result;

use super::prosody::prosody_config;
use crate::clock::FPS;
use crate::corpus::Corpus;
use crate::procfs::peak_memory;
use crate::train::{train, TrainConfig};

/// Trains on the corpus at `corpus` (its folder or manifest) with
/// `config`, whose prosody is replaced by the `[prosody]` table of
/// `config_file` (or the defaults), and writes the bundle to `out`.
pub fn run(
    corpus: &Path,
    out: &Path,
    config_file: Option<&Path>,
    config: TrainConfig,
) -> Result<()> {
    let prosody = prosody_config(config_file)?;
    let corpus = Corpus::open(corpus)?;
    let config = TrainConfig { prosody, ..config };
    let (model, report) = train(&corpus, &config)?;
    model.save(out)?;
    eprintln!(
        "trained on {} sessions ({:.1} min, {} gestures) in {:.1} s \
         (load {:.1} s, clustering {:.1} s, emissions + SVRs {:.1} s); \
         peak memory {}; wrote {}",
        report.sessions,
        report.frames as f64 / (FPS as f64 * 60.0),
        report.gestures,
        report.total.as_secs_f64(),
        report.load.as_secs_f64(),
        report.cluster.as_secs_f64(),
        report.emissions_and_affect.as_secs_f64(),
        peak_memory(),
        out.display()
    );
    Ok(())
}
