//! `gestus prosody`: a speech file's prosody as CSV on stdout, one row per
//! frame; and the `[prosody]` table `train` and `eval` read.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Result;

use super::output::{ignore_broken_pipe, too_short};
use gestus::config::Config;
use gestus_core::audio::wav::WavSource;
use gestus_core::clock::FPS;
use gestus_core::prosody::{ProsodyConfig, ProsodyExtractor, ProsodyFrame, FEATURE_NAMES};

/// The `[prosody]` table of a configuration file, or the defaults.
pub fn prosody_config(path: Option<&Path>) -> Result<ProsodyConfig> {
    Ok(match path {
        Some(path) => Config::load(path)?.prosody,
        None => Config::default().prosody,
    })
}

/// The options of `gestus prosody`.
#[derive(clap::Args)]
pub struct ProsodyArgs {
    /// The speech file (WAV: 8/16/24/32-bit PCM or 32-bit float, 8–192 kHz).
    input: PathBuf,
    /// A configuration file (see config/default.toml); its [prosody] table applies.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Lowest F0 searched, Hz (overrides the configuration).
    #[arg(long)]
    f0_min_hz: Option<f32>,
    /// Highest F0 searched, Hz (overrides the configuration).
    #[arg(long)]
    f0_max_hz: Option<f32>,
}

/// Writes the prosody of the input as CSV to stdout, with the configuration
/// file's `[prosody]` table and the F0 range overridden where given.
pub fn run(args: &ProsodyArgs) -> Result<()> {
    let input = &args.input;
    let mut prosody = prosody_config(args.config.as_deref())?;
    prosody.f0_min_hz = args.f0_min_hz.unwrap_or(prosody.f0_min_hz);
    prosody.f0_max_hz = args.f0_max_hz.unwrap_or(prosody.f0_max_hz);
    let mut extractor = ProsodyExtractor::new(prosody.check()?);
    let mut source = WavSource::open(input)?;
    let mut audio = source.audio_input()?;
    let mut frames: Vec<ProsodyFrame> =
        Vec::with_capacity((source.duration_s() * FPS as f64) as usize + 1);
    source.stream_into(&mut audio, &mut |s| {
        extractor.process(s, &mut |f| frames.push(*f))
    })?;
    extractor.finish(&mut |f| frames.push(*f));
    if frames.is_empty() {
        return Err(too_short(input));
    }
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    write_rows(&mut out, &frames).or_else(ignore_broken_pipe)
}

fn write_rows(out: &mut impl Write, frames: &[ProsodyFrame]) -> std::io::Result<()> {
    writeln!(
        out,
        "t,f0_hz,confidence,intensity_db,{}",
        FEATURE_NAMES.join(",")
    )?;
    for f in frames {
        write!(
            out,
            "{:.3},{:.2},{:.4},{:.2}",
            f.t_s(),
            f.f0_hz,
            f.confidence,
            f.intensity_db
        )?;
        for v in f.features {
            write!(out, ",{v:.4}")?;
        }
        writeln!(out)?;
    }
    out.flush()
}
