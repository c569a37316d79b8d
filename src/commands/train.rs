//! `gestus train`: a model bundle from a corpus, with each structure's
//! emission weight calibrated on each group held out in turn (see
//! [`gestus_train::eval::calibrate`]); a report of the weights and of the time each
//! step took goes to stderr.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use super::prosody::prosody_config;
use gestus_bench::procfs::peak_memory;
use gestus_core::clock::FPS;
use gestus_train::corpus::Corpus;
use gestus_train::eval::calibrate::calibrate_emission_weights;
use gestus_train::train::{prepare, train_prepared, TrainConfig};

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
    let start = Instant::now();
    let prepared = prepare(&corpus, &config)?;
    let all: Vec<usize> = (0..prepared.data.len()).collect();
    let (mut model, report) = train_prepared(&corpus, &prepared, &all, &config)?;
    let calibration = Instant::now();
    if corpus.groups().len() >= 2 {
        model.emission_weights = calibrate_emission_weights(&corpus, &prepared, &config)?;
        let weights: Vec<String> = model
            .emission_weights
            .iter()
            .map(|w| format!("{} {}", w.structure, w.weight))
            .collect();
        eprintln!(
            "emission weights (calibrated on each of the {} groups held out): {}",
            corpus.groups().len(),
            weights.join(", ")
        );
    } else {
        eprintln!("one group only: no held-out speaker to calibrate on, so every structure decodes with eq. (2)");
    }
    let calibration = calibration.elapsed();
    model.save(out)?;
    eprintln!(
        "trained on {} sessions ({:.1} min, {} gestures) in {:.1} s \
         (load {:.1} s, clustering {:.1} s, emissions + SVRs {:.1} s, \
         emission weights {:.1} s); peak memory {}; wrote {}",
        report.sessions,
        report.frames as f64 / (FPS as f64 * 60.0),
        report.gestures,
        start.elapsed().as_secs_f64(),
        report.load.as_secs_f64(),
        report.cluster.as_secs_f64(),
        report.emissions_and_affect.as_secs_f64(),
        calibration.as_secs_f64(),
        peak_memory(),
        out.display()
    );
    Ok(())
}
