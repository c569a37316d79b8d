//! `gestus train`: a model bundle from a corpus, with each structure's
//! emission weight calibrated on each group held out in turn (see
//! [`gestus_train::eval::calibrate`]); a report of the weights and of the time each
//! step took goes to stderr.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use super::prosody::prosody_config;
use gestus_bench::procfs::peak_memory;
use gestus_core::clock::FPS;
use gestus_core::hsmm::Structure;
use gestus_train::corpus::Corpus;
use gestus_train::eval::calibrate::calibrate_emission_weights;
use gestus_train::train::{prepare, train_prepared, HatAffect, TrainConfig};

/// The options of `gestus train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// The corpus folder (with corpus.toml) or the manifest itself.
    corpus: PathBuf,
    /// Where to write the model bundle.
    #[arg(long)]
    out: PathBuf,
    /// A configuration file (see config/default.toml); its [prosody] table
    /// applies and is stored in the bundle, so serve and synth use it too.
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    model: ModelArgs,
    /// Structures to train, comma-separated (p, a, ap, p|a, p|ahat, p|A, …).
    #[arg(long, value_delimiter = ',', default_value = "p,a,ap,p|a,p|ahat")]
    structures: Vec<Structure>,
}

/// The model's size and training choices, shared by `train` and `eval`.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Gesture classes M.
    #[arg(long, default_value_t = TrainConfig::default().classes)]
    pub classes: usize,
    /// Gaussian components per class K.
    #[arg(long, default_value_t = TrainConfig::default().mixtures)]
    pub mixtures: usize,
    /// Affect the `p|…hat` joint mixture is trained on: annotated or estimated.
    #[arg(long, default_value_t = TrainConfig::default().hat_affect)]
    pub hat_affect: HatAffect,
    #[arg(long, default_value_t = TrainConfig::default().seed)]
    pub seed: u64,
}

impl ModelArgs {
    /// `base` with these choices and the `[prosody]` table of `config_file`
    /// (or the defaults).
    pub fn apply(
        &self,
        base: TrainConfig,
        config_file: Option<&std::path::Path>,
    ) -> Result<TrainConfig> {
        Ok(TrainConfig {
            classes: self.classes,
            mixtures: self.mixtures,
            hat_affect: self.hat_affect,
            seed: self.seed,
            prosody: prosody_config(config_file)?,
            ..base
        })
    }
}

/// Trains on the corpus (its folder or manifest) and writes the bundle.
pub fn run(args: &TrainArgs) -> Result<()> {
    let base = TrainConfig {
        structures: args.structures.clone(),
        progress: true,
        ..TrainConfig::default()
    };
    let config = args.model.apply(base, args.config.as_deref())?;
    let corpus = Corpus::open(&args.corpus)?;
    let out = &args.out;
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
