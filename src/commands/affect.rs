//! `gestus affect`: activation, valence and dominance estimated from a
//! speech file, as CSV on stdout, one row per frame.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};

use super::output::{ignore_broken_pipe, too_short};
use gestus_core::affect::AffectEstimator;
use gestus_core::audio::wav::WavSource;
use gestus_core::prosody::{ProsodyExtractor, ProsodyFrame};

/// The options of `gestus affect`.
#[derive(clap::Args)]
pub struct AffectArgs {
    /// The speech file (WAV).
    input: PathBuf,
    /// A model bundle (default: the built-in model).
    #[arg(long)]
    model: Option<PathBuf>,
}

/// Writes the affect the model estimates from the input to stdout.
pub fn run(args: &AffectArgs) -> Result<()> {
    let model = super::model::load(args.model.as_deref())?;
    let input = &args.input;
    let mut extractor = ProsodyExtractor::new(model.prosody_params()?);
    let mut estimator = AffectEstimator::new(model.affect.clone())?;
    let mut source = WavSource::open(input)?;
    let mut audio = source.audio_input()?;
    let mut rows: Vec<(f64, [f32; 3])> = Vec::new();
    let mut failure = None;
    let mut on_frame = |f: &ProsodyFrame| match estimator.process(f) {
        Ok(avd) => rows.push((f.t_s(), avd)),
        Err(e) => failure = Some(e),
    };
    source.stream_into(&mut audio, &mut |s| extractor.process(s, &mut on_frame))?;
    extractor.finish(&mut on_frame);
    if let Some(e) = failure {
        return Err(e).with_context(|| format!("{}: affect", input.display()));
    }
    if rows.is_empty() {
        return Err(too_short(input));
    }
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut write = || -> std::io::Result<()> {
        writeln!(out, "t,activation,valence,dominance")?;
        for (t, [a, v, d]) in &rows {
            writeln!(out, "{t:.3},{a:.4},{v:.4},{d:.4}")?;
        }
        out.flush()
    };
    write().or_else(ignore_broken_pipe)
}
