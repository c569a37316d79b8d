//! `gestus eval`: the leave-one-group-out evaluation; tables (Markdown,
//! CSV) and plots (SVG) written to a folder, the Markdown also to stdout.

use std::path::Path;

use anyhow::{Context, Result};

use super::prosody::prosody_config;
use gestus_bench::procfs::peak_memory;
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

/// Evaluates on the corpus at `corpus` with `config`, whose training
/// prosody is replaced by the `[prosody]` table of `config_file` (or the
/// defaults), and writes the results to the folder `out`.
pub fn run(
    corpus: &Path,
    out: &Path,
    config_file: Option<&Path>,
    config: EvalConfig,
) -> Result<()> {
    let corpus = Corpus::open(corpus)?;
    let mut config = config;
    config.train.prosody = prosody_config(config_file)?;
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
