//! `gestus bench`'s subcommands as clap parses them, and which harness
//! each runs.

use crate::soak::{self, SoakOptions};
use crate::{load, nats_load};

/// `gestus bench`'s subcommands.
#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// N concurrent realtime sessions with a subscriber each against a
    /// `gestus serve` child process: lateness, CPU and memory per session.
    Load(LoadArgs),
    /// A `gestus serve` child under churn for a long time (sessions coming
    /// and going, clients vanishing, subscribers joining, leaving and
    /// stalling, the token on): its memory and descriptors over time, the
    /// errors by code, whether every frame arrived. Fails if memory grows
    /// 5 % or more after the warm-up, or descriptors do not come back.
    Soak(SoakOptions),
}

impl BenchCommand {
    pub fn run(&self) -> anyhow::Result<()> {
        match self {
            BenchCommand::Load(args) => run_load(args),
            BenchCommand::Soak(options) => soak::soak(options),
        }
    }
}

/// The options of `gestus bench load`.
#[derive(clap::Args)]
pub struct LoadArgs {
    /// Session counts to try in order (stops after the first that is
    /// not sustained).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "100,200,300,400,450,500,550,600,650,700,800"
    )]
    pub sessions: Vec<usize>,
    /// Seconds of streaming per run.
    #[arg(long, default_value_t = 8.0)]
    pub seconds: f64,
    /// Runs per session count; a count is sustained when most pass.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Every session also sends its frames as VMC (`serve --vmc`) to a
    /// UDP socket of the benchmark's, which counts them.
    #[arg(long)]
    pub vmc: bool,
    /// 2: a cluster of two `serve --nats` nodes and a local nats-server
    /// (on PATH): streams into one node, a subscriber on each; the NATS
    /// hop's latency and the CPU of publishing, against a single server.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub nodes: u8,
}

/// Runs the benchmark the options ask for: on one server, or (`--nodes
/// 2`) on a cluster of two ([`nats_load`]).
fn run_load(args: &LoadArgs) -> anyhow::Result<()> {
    match (args.nodes, args.vmc) {
        (2, true) => Err(anyhow::anyhow!("bench load: --vmc is for one node")),
        (2, false) => nats_load::load(&args.sessions, args.seconds, args.repeats),
        _ => load::load(&args.sessions, args.seconds, args.repeats, args.vmc),
    }
}
