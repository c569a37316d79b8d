//! The `gestus` command line: parses arguments and hands over to
//! [`commands`].

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod commands;

use commands::{
    motion_stats::MotionStatsOptions, output::one_line, serve::ServeOptions, synth::SynthOptions,
};
use gestus::server::settings::{ServerConfig, MAX_LAG_MS};
use gestus_core::hsmm::Structure;
use gestus_core::retarget::Profile;
use gestus_train::corpus::import::Layout;
use gestus_train::corpus::synth::SynthConfig;
use gestus_train::eval::motion::Units;
use gestus_train::eval::EvalConfig;
use gestus_train::train::{HatAffect, TrainConfig};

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
    Prosody {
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
    },
    /// Speech file → arm animation, through the streaming pipeline the server runs.
    Synth {
        /// The speech file (WAV).
        input: PathBuf,
        /// The BVH to write: the --skeleton profile's skeleton (default the
        /// model's own), arms animated, the rest at rest.
        #[arg(long)]
        out: PathBuf,
        /// Also write every frame as JSON lines (the wire protocol's `frame`).
        #[arg(long)]
        frames: Option<PathBuf>,
        /// Also write the gesture class per frame as CSV (`frame,t,class`).
        #[arg(long)]
        labels: Option<PathBuf>,
        /// Emission structure: p, a, ap, p|a, p|ahat, p|A, …
        #[arg(long, default_value = "p|ahat")]
        structure: Structure,
        /// Decoder lag, milliseconds (0 to 10000).
        #[arg(
            long,
            default_value_t = 1000,
            allow_negative_numbers = true,
            value_parser = commands::synth::parse_lag_ms
        )]
        lag_ms: u64,
        /// Decode the whole file at once (the offline Viterbi path).
        #[arg(long)]
        offline: bool,
        /// Affect to use instead of the estimate, as A,V,D in [-1, 1].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        affect: Option<Vec<f32>>,
        /// The decoder's emission weight in (0, 1]: 1 is the paper's eq. (2)
        /// (default: the model's calibrated weight for the structure).
        #[arg(long, value_parser = commands::synth::parse_emission_weight)]
        emission_weight: Option<f64>,
        /// The skeleton to write on: model (the model's own), vrm, vrm0,
        /// unity, mixamo or ue5 (docs/retargeting.md).
        #[arg(long, default_value = "model")]
        skeleton: Profile,
        /// A model bundle (default: the built-in model).
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Affect (activation, valence, dominance) estimated from a speech file, as CSV.
    Affect {
        /// The speech file (WAV).
        input: PathBuf,
        /// A model bundle (default: the built-in model).
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Trains a model (every structure, the SVRs, the gesture pool) from a corpus.
    Train {
        /// The corpus folder (with corpus.toml) or the manifest itself.
        corpus: PathBuf,
        /// Where to write the model bundle.
        #[arg(long)]
        out: PathBuf,
        /// A configuration file (see config/default.toml); its [prosody] table
        /// applies and is stored in the bundle, so serve and synth use it too.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Gesture classes M.
        #[arg(long, default_value_t = TrainConfig::default().classes)]
        classes: usize,
        /// Gaussian components per class K.
        #[arg(long, default_value_t = TrainConfig::default().mixtures)]
        mixtures: usize,
        /// Structures to train, comma-separated (p, a, ap, p|a, p|ahat, p|A, …).
        #[arg(long, value_delimiter = ',', default_value = "p,a,ap,p|a,p|ahat")]
        structures: Vec<Structure>,
        /// Affect the `p|…hat` joint mixture is trained on: annotated or estimated.
        #[arg(long, default_value_t = TrainConfig::default().hat_affect)]
        hat_affect: HatAffect,
        #[arg(long, default_value_t = TrainConfig::default().seed)]
        seed: u64,
    },
    /// Leave-one-group-out evaluation: the paper's metrics for every structure (Tables 1–4, Fig. 4).
    Eval {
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
        /// Gesture classes M.
        #[arg(long, default_value_t = TrainConfig::default().classes)]
        classes: usize,
        /// Gaussian components per class K.
        #[arg(long, default_value_t = TrainConfig::default().mixtures)]
        mixtures: usize,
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
        /// Affect the `p|…hat` joint mixture is trained on: annotated or estimated.
        #[arg(long, default_value_t = TrainConfig::default().hat_affect)]
        hat_affect: HatAffect,
        #[arg(long, default_value_t = TrainConfig::default().seed)]
        seed: u64,
    },
    /// Arm-motion figures of a BVH or SMPL-X .npz (angular and hand speeds,
    /// movement peaks), as a Markdown table; with --against, a second motion
    /// and the ratios.
    MotionStats {
        /// The motion: BVH (the arm joints are found by name) or SMPL-X .npz
        /// (BEAT2; on gestus's SMPL-X template skeleton), by extension.
        input: PathBuf,
        /// A second motion to compare with: adds its column and the ratios A/B.
        #[arg(long)]
        against: Option<PathBuf>,
        /// Also write an SVG: the speed distributions side by side and the
        /// wrists' height and forward position over the first 10 s.
        #[arg(long)]
        svg: Option<PathBuf>,
        /// The BVH's length unit, cm or m [default: inferred from each skeleton:
        /// an upper arm plus forearm longer than 5 units is in cm]
        #[arg(long)]
        units: Option<Units>,
    },
    /// Corpus tools: write a synthetic corpus, import a public dataset.
    Corpus {
        #[command(subcommand)]
        command: CorpusCommand,
    },
    /// Model bundle tools.
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
    /// The streaming server (WebSocket protocol v1, see proto/stream-v1.md);
    /// SIGHUP reloads its model file.
    #[command(after_help = serve_defaults())]
    Serve {
        /// A configuration file (see config/default.toml); its [server] table
        /// applies [default: none, the built-in defaults below]
        #[arg(long)]
        config: Option<PathBuf>,
        /// A model bundle [default: the configured one, else the built-in model]
        #[arg(long)]
        model: Option<PathBuf>,
        /// ADDR:PORT to listen on; port 0 picks a free port [default: the
        /// configured one, see below]
        #[arg(long)]
        listen: Option<String>,
        /// Print the configuration (file, environment and flags merged) as TOML and exit.
        #[arg(long)]
        print_config: bool,
        /// Also run a live session `mic` fed by the microphone (needs the `mic` feature).
        #[arg(long)]
        mic: bool,
        /// The input device for --mic (default: the system's default input).
        #[arg(long, requires = "mic")]
        device: Option<String>,
        /// Also send every frame to a VMC receiver (VSeeFace, VMagicMirror,
        /// Warudo, EVMC4U) over UDP at HOST:PORT, usually port 39539 (see docs/vmc.md)
        #[arg(long, value_name = "HOST:PORT")]
        vmc: Option<String>,
        /// With --vmc: only this session id's frames (e.g. `mic`) [default: every session's]
        #[arg(long, value_name = "ID")]
        vmc_session: Option<String>,
        /// Join a cluster through this NATS server (JetStream on), e.g.
        /// nats://127.0.0.1:4222: subscribers on any node, one session list
        /// (see docs/deploy.md) [default: the configured one, else none]
        #[arg(long, value_name = "URL")]
        nats: Option<String>,
        /// This node's name in the cluster, unique [default: the host name]
        #[arg(long, value_name = "NAME", requires = "nats")]
        node: Option<String>,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// N concurrent realtime sessions with a subscriber each against a
    /// `gestus serve` child process: lateness, CPU and memory per session.
    Load {
        /// Session counts to try in order (stops after the first that is
        /// not sustained).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "100,200,300,400,450,500,550,600,650,700,800"
        )]
        sessions: Vec<usize>,
        /// Seconds of streaming per run.
        #[arg(long, default_value_t = 8.0)]
        seconds: f64,
        /// Runs per session count; a count is sustained when most pass.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Every session also sends its frames as VMC (`serve --vmc`) to a
        /// UDP socket of the benchmark's, which counts them.
        #[arg(long)]
        vmc: bool,
        /// 2: a cluster of two `serve --nats` nodes and a local nats-server
        /// (on PATH): streams into one node, a subscriber on each; the NATS
        /// hop's latency and the CPU of publishing, against a single server.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
        nodes: u8,
    },
    /// A `gestus serve` child under churn for a long time (sessions coming
    /// and going, clients vanishing, subscribers joining, leaving and
    /// stalling, the token on): its memory and descriptors over time, the
    /// errors by code, whether every frame arrived. Fails if memory grows
    /// 5 % or more after the warm-up, or descriptors do not come back.
    Soak {
        /// Minutes of churn.
        #[arg(long, default_value_t = 30.0)]
        minutes: f64,
        /// Sessions live at once (one slot each, sessions back to back).
        #[arg(long, default_value_t = 100)]
        sessions: usize,
        /// Seconds between samples of the server.
        #[arg(long, default_value_t = 10.0)]
        sample_s: f64,
        /// Draw the curves into this SVG.
        #[arg(long)]
        svg: Option<PathBuf>,
        /// Seed of the churn.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(Subcommand)]
enum ModelCommand {
    /// A summary of a model file, or (--json) the whole model as JSON.
    Inspect {
        /// The model file (gzip-compressed JSON, see proto/model.schema.json).
        model: PathBuf,
        /// Print the whole model as its documented JSON form instead.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum CorpusCommand {
    /// Writes a synthetic corpus with planted gestures, affect and speech.
    Synth {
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
    },
    /// Writes a corpus.toml for a public dataset folder as distributed.
    Import {
        /// The dataset's layout: zeggs, beat, beat2 (SMPL-X .npz + .wav) or
        /// genea (GENEA/Trinity).
        #[arg(long)]
        layout: Layout,
        /// The dataset folder (searched recursively).
        dir: PathBuf,
        /// Where to write the manifest (default: DIR/corpus.toml).
        #[arg(long)]
        out: Option<PathBuf>,
    },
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

/// The `[server]` defaults, for `serve --help`.
fn serve_defaults() -> String {
    let d = ServerConfig::default();
    format!(
        "Defaults of the [server] settings (a configuration file, then the GESTUS_* \
         environment variables, then the flags override them; --print-config shows \
         the result): listen {}, model {}, lag_ms {} (at most {MAX_LAG_MS}), structure {}, \
         max_sessions {}, shutdown_deadline_s {}.",
        d.listen,
        if d.model.is_empty() {
            "built-in"
        } else {
            &d.model
        },
        d.lag_ms,
        d.structure,
        d.max_sessions,
        d.shutdown_deadline_s,
    )
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Prosody {
            input,
            config,
            f0_min_hz,
            f0_max_hz,
        } => commands::prosody::run(&input, config.as_deref(), f0_min_hz, f0_max_hz),
        Command::Synth {
            input,
            out,
            frames,
            labels,
            structure,
            lag_ms,
            offline,
            affect,
            emission_weight,
            skeleton,
            model,
        } => {
            let model = commands::model::load(model.as_deref())?;
            let affect = commands::synth::check_affect(affect.as_deref())?;
            let options = SynthOptions {
                input,
                out,
                frames,
                labels,
                structure,
                lag_ms,
                offline,
                affect,
                emission_weight,
                skeleton,
            };
            commands::synth::run(&model, &options)
        }
        Command::Affect { input, model } => {
            let model = commands::model::load(model.as_deref())?;
            commands::affect::run(&input, &model)
        }
        Command::Train {
            corpus,
            out,
            config,
            classes,
            mixtures,
            structures,
            hat_affect,
            seed,
        } => {
            let train = TrainConfig {
                classes,
                mixtures,
                structures,
                hat_affect,
                seed,
                progress: true,
                ..TrainConfig::default()
            };
            commands::train::run(&corpus, &out, config.as_deref(), train)
        }
        Command::Eval {
            corpus,
            out,
            config,
            folds,
            structures,
            classes,
            mixtures,
            sweep,
            resamples,
            hat_affect,
            seed,
        } => {
            let sweep_classes = commands::eval::parse_sweep(&sweep)?;
            let defaults = EvalConfig::default();
            let eval = EvalConfig {
                train: TrainConfig {
                    classes,
                    mixtures,
                    structures: structures.unwrap_or(defaults.train.structures.clone()),
                    seed,
                    hat_affect,
                    ..defaults.train.clone()
                },
                folds,
                sweep_classes,
                resamples,
                progress: true,
                ..defaults
            };
            commands::eval::run(&corpus, &out, config.as_deref(), eval)
        }
        Command::MotionStats {
            input,
            against,
            svg,
            units,
        } => commands::motion_stats::run(&MotionStatsOptions {
            input,
            against,
            svg,
            units,
        }),
        Command::Corpus {
            command:
                CorpusCommand::Synth {
                    out,
                    seed,
                    sessions,
                    minutes,
                    groups,
                    classes,
                },
        } => commands::corpus::synth(
            &out,
            SynthConfig {
                seed,
                sessions,
                minutes_per_session: minutes,
                groups,
                classes,
            },
        ),
        Command::Corpus {
            command: CorpusCommand::Import { layout, dir, out },
        } => commands::corpus::import_manifest(layout, &dir, out),
        Command::Model {
            command: ModelCommand::Inspect { model, json },
        } => commands::model::inspect(&model, json),
        Command::Bench {
            command:
                BenchCommand::Load {
                    sessions,
                    seconds,
                    repeats,
                    vmc,
                    nodes,
                },
        } => match (nodes, vmc) {
            (2, true) => Err(anyhow::anyhow!("bench load: --vmc is for one node")),
            (2, false) => gestus_bench::nats_load::load(&sessions, seconds, repeats),
            _ => gestus_bench::load::load(&sessions, seconds, repeats, vmc),
        },
        Command::Bench {
            command:
                BenchCommand::Soak {
                    minutes,
                    sessions,
                    sample_s,
                    svg,
                    seed,
                },
        } => gestus_bench::soak::soak(&gestus_bench::soak::SoakOptions {
            minutes,
            sessions,
            sample_s,
            svg,
            seed,
        }),
        Command::Serve {
            config,
            model,
            listen,
            print_config,
            mic,
            device,
            vmc,
            vmc_session,
            nats,
            node,
        } => commands::serve::run(ServeOptions {
            config,
            model,
            listen,
            print_config,
            mic_device: mic.then_some(device),
            vmc,
            vmc_session,
            nats,
            node,
        }),
    }
}
