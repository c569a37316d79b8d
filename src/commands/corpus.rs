//! `gestus corpus synth` (a synthetic corpus with planted gestures) and
//! `gestus corpus import` (a manifest for a public dataset's folder).

use std::path::PathBuf;

use anyhow::{Context, Result};

use gestus_train::corpus::import::{import, Layout};
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::corpus::MANIFEST_FILE;

/// The corpus tools.
#[derive(clap::Subcommand)]
pub enum CorpusCommand {
    /// Writes a synthetic corpus with planted gestures, affect and speech.
    Synth(CorpusSynthArgs),
    /// Writes a corpus.toml for a public dataset folder as distributed.
    Import(ImportArgs),
}

impl CorpusCommand {
    pub fn run(&self) -> Result<()> {
        match self {
            CorpusCommand::Synth(args) => synth(args),
            CorpusCommand::Import(args) => import_manifest(args),
        }
    }
}

/// The options of `gestus corpus synth`.
#[derive(clap::Args)]
pub struct CorpusSynthArgs {
    /// The folder to write (created if missing).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = SynthConfig::default().seed)]
    seed: u64,
    #[arg(long, default_value_t = SynthConfig::default().sessions)]
    sessions: usize,
    /// Minutes per session.
    #[arg(long, default_value_t = SynthConfig::default().minutes_per_session)]
    minutes: f64,
    /// Speaker groups (for leave-one-group-out).
    #[arg(long, default_value_t = SynthConfig::default().groups)]
    groups: usize,
    /// Planted gesture classes (1 to 8).
    #[arg(long, default_value_t = SynthConfig::default().classes)]
    classes: usize,
}

/// The options of `gestus corpus import`.
#[derive(clap::Args)]
pub struct ImportArgs {
    /// The dataset's layout: zeggs, beat, beat2 (SMPL-X .npz + .wav) or
    /// genea (GENEA/Trinity).
    #[arg(long)]
    layout: Layout,
    /// The dataset folder (searched recursively).
    dir: PathBuf,
    /// Where to write the manifest (default: DIR/corpus.toml).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Writes the synthetic corpus the options describe.
fn synth(args: &CorpusSynthArgs) -> Result<()> {
    let config = SynthConfig {
        seed: args.seed,
        sessions: args.sessions,
        minutes_per_session: args.minutes,
        groups: args.groups,
        classes: args.classes,
    };
    let out = &args.out;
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

/// Writes a manifest for the dataset folder in its layout (default:
/// `DIR/corpus.toml`).
fn import_manifest(args: &ImportArgs) -> Result<()> {
    let (layout, dir) = (args.layout, args.dir.as_path());
    let out = args.out.clone().unwrap_or_else(|| dir.join(MANIFEST_FILE));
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
