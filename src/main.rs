//! The `gestus` command line: parses arguments and hands over to
//! [`commands`].

use std::io::IsTerminal;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod commands;

use commands::output::one_line;

#[derive(Parser)]
#[command(
    name = "gestus",
    version,
    about = "Live speech to arm-gesture animation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Prosody of a speech file as CSV on stdout, one row per 25 ms frame.
    Prosody(commands::prosody::ProsodyArgs),
    /// Speech file → arm animation, through the streaming pipeline the server runs.
    Synth(commands::synth::SynthArgs),
    /// Affect (activation, valence, dominance) estimated from a speech file, as CSV.
    Affect(commands::affect::AffectArgs),
    /// Trains a model (every structure, the SVRs, the gesture pool) from a corpus.
    Train(commands::train::TrainArgs),
    /// Leave-one-group-out evaluation: the paper's metrics for every structure (Tables 1–4, Fig. 4).
    Eval(commands::eval::EvalArgs),
    /// Arm-motion figures of a BVH or SMPL-X .npz (angular and hand speeds,
    /// movement peaks), as a Markdown table; with --against, a second motion
    /// and the ratios.
    MotionStats(commands::motion_stats::MotionStatsArgs),
    /// Corpus tools: write a synthetic corpus, import a public dataset.
    #[command(subcommand)]
    Corpus(commands::corpus::CorpusCommand),
    /// Model bundle tools.
    #[command(subcommand)]
    Model(commands::model::ModelCommand),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(gestus_bench::command::BenchCommand),
    /// The streaming server (WebSocket protocol v1, see proto/stream-v1.md);
    /// SIGHUP reloads its model file.
    #[command(after_help = commands::serve::defaults_help())]
    Serve(commands::serve::ServeArgs),
}

fn main() {
    // Without RUST_LOG: errors, and the server's sessions and shutdown.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error,gestus::server=info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("gestus: {}", one_line(&e));
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Prosody(args) => commands::prosody::run(&args),
        Command::Synth(args) => commands::synth::run(&args),
        Command::Affect(args) => commands::affect::run(&args),
        Command::Train(args) => commands::train::run(&args),
        Command::Eval(args) => commands::eval::run(&args),
        Command::MotionStats(args) => commands::motion_stats::run(&args),
        Command::Corpus(command) => command.run(),
        Command::Model(command) => command.run(),
        Command::Bench(command) => command.run(),
        Command::Serve(args) => commands::serve::run(args),
    }
}
