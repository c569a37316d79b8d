//! `gestus eval`: the leave-one-group-out evaluation; tables (Markdown,
//! CSV) and plots (SVG) written to a folder, the Markdown also to stdout.

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::train::ModelArgs;
use gestus_bench::procfs::peak_memory;
use gestus_core::hsmm::Structure;
use gestus_train::corpus::Corpus;
use gestus_train::eval::{evaluate, plots, report, EvalConfig};

/// The M values of the Fig. 4 sweep as given on the command line: whole
/// numbers, or `none` (anywhere) for no sweep.
pub fn parse_sweep(sweep: &[String]) -> Result<Vec<usize>> {
    if sweep.iter().any(|s| s == "none") {
        return Ok(Vec::new());
    }
    sweep
        .iter()
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--sweep {}: want whole numbers", sweep.join(",")))
}

/// The options of `gestus eval`.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// The corpus folder (with corpus.toml) or the manifest itself.
    corpus: PathBuf,
    /// Folder for the tables (Markdown, CSV) and plots (SVG); created if missing.
    #[arg(long)]
    out: PathBuf,
    /// A configuration file (see config/default.toml); its [prosody] table
    /// applies, as in `gestus train --config`.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Held-out groups to run, comma-separated (default: every group).
    #[arg(long, value_delimiter = ',')]
    folds: Option<Vec<String>>,
    /// Structures to evaluate, comma-separated (default: all seventeen).
    #[arg(long, value_delimiter = ',')]
    structures: Option<Vec<Structure>>,
    #[command(flatten)]
    model: ModelArgs,
    /// The M values of the Fig. 4 sweep, comma-separated (`none` to skip it).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "10,20,30,40,50,60,70,80,90"
    )]
    sweep: Vec<String>,
    /// Resampling iterations of the significance tests.
    #[arg(long, default_value_t = EvalConfig::default().resamples)]
    resamples: usize,
}

/// Evaluates on the corpus and writes the results to the output folder.
pub fn run(args: &EvalArgs) -> Result<()> {
    let sweep_classes = parse_sweep(&args.sweep)?;
    let defaults = EvalConfig::default();
    let mut base = defaults.train.clone();
    if let Some(s) = &args.structures {
        base.structures = s.clone();
    }
    let config = EvalConfig {
        train: args.model.apply(base, args.config.as_deref())?,
        folds: args.folds.clone(),
        sweep_classes,
        resamples: args.resamples,
        progress: true,
        ..defaults
    };
    let corpus = Corpus::open(&args.corpus)?;
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let result = evaluate(&corpus, &config)?;
    report::write(&result, out)?;
    plots::write(&result, out)?;
    print!("{}", report::markdown(&result));
    eprintln!(
        "evaluated in {:.1} s; peak memory {}; wrote {}",
        result.timing.total.as_secs_f64(),
        peak_memory(),
        out.display()
    );
    Ok(())
}
