//! The `gestus` command line: parses arguments and hands over to the library.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use gestus::affect::AffectEstimator;
use gestus::animation::Frame;
use gestus::audio::wav::WavSource;
use gestus::config::Config;
use gestus::corpus::import::{import, Layout};
use gestus::corpus::synth::{write_corpus, SynthConfig};
use gestus::corpus::Corpus;
use gestus::eval::{evaluate, plots, report, EvalConfig};
use gestus::hsmm::emission::Structure;
use gestus::mocap::bvh::Bvh;
use gestus::model::Model;
use gestus::pipeline::{Pipeline, PipelineConfig};
use gestus::prosody::{ProsodyConfig, ProsodyExtractor, ProsodyFrame, FEATURE_NAMES};
use gestus::train::{train, HatAffect, TrainConfig};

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
        /// The BVH to write: the model's skeleton, arms animated, the rest at rest.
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
        /// Decoder lag, milliseconds.
        #[arg(long, default_value_t = 1000)]
        lag_ms: u64,
        /// Decode the whole file at once (the offline Viterbi path).
        #[arg(long)]
        offline: bool,
        /// Affect to use instead of the estimate, as A,V,D in [-1, 1].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        affect: Option<Vec<f32>>,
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
    /// The streaming server (WebSocket protocol v1, see proto/stream-v1.md).
    Serve {
        /// A configuration file (see config/default.toml); its [server] table applies.
        #[arg(long)]
        config: Option<PathBuf>,
        /// A model bundle (default: the configured one, else the built-in model).
        #[arg(long)]
        model: Option<PathBuf>,
        /// ADDR:PORT to listen on (port 0 picks a free port).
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
        /// The dataset's layout: zeggs, beat or genea (GENEA/Trinity).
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
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = run(Cli::parse()) {
        // One line: the error and its causes.
        let msg = e
            .chain()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(": ");
        eprintln!("gestus: {msg}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Prosody {
            input,
            config,
            f0_min_hz,
            f0_max_hz,
        } => {
            let mut prosody = prosody_config(config.as_deref())?;
            prosody.f0_min_hz = f0_min_hz.unwrap_or(prosody.f0_min_hz);
            prosody.f0_max_hz = f0_max_hz.unwrap_or(prosody.f0_max_hz);
            prosody_csv(&input, ProsodyExtractor::new(prosody.check()?))
        }
        Command::Synth {
            input,
            out,
            frames,
            labels,
            structure,
            lag_ms,
            offline,
            affect,
            model,
        } => {
            let model = match model {
                Some(path) => Model::load(&path)?,
                None => Model::default_model()?,
            };
            let affect = match affect.as_deref() {
                None => None,
                Some(&[a, v, d]) if [a, v, d].iter().all(|x| (-1.0..=1.0).contains(x)) => {
                    Some([a, v, d])
                }
                Some(_) => anyhow::bail!("--affect takes three values in [-1, 1]"),
            };
            synth(
                &input, &model, structure, lag_ms, offline, affect, &out, frames, labels,
            )
        }
        Command::Affect { input, model } => {
            let model = match model {
                Some(path) => Model::load(&path)?,
                None => Model::default_model()?,
            };
            affect_csv(&input, &model)
        }
        Command::Train {
            corpus,
            out,
            config: config_file,
            classes,
            mixtures,
            structures,
            hat_affect,
            seed,
        } => {
            let prosody = prosody_config(config_file.as_deref())?;
            let corpus = Corpus::open(&corpus)?;
            let config = TrainConfig {
                classes,
                mixtures,
                structures,
                hat_affect,
                seed,
                progress: true,
                prosody,
                ..TrainConfig::default()
            };
            let (model, report) = train(&corpus, &config)?;
            model.save(&out)?;
            eprintln!(
                "trained on {} sessions ({:.1} min, {} gestures) in {:.1} s \
                 (load {:.1} s, clustering {:.1} s, emissions + SVRs {:.1} s); \
                 peak memory {}; wrote {}",
                report.sessions,
                report.frames as f64 / 2400.0,
                report.gestures,
                report.total.as_secs_f64(),
                report.load.as_secs_f64(),
                report.cluster.as_secs_f64(),
                report.emissions_and_affect.as_secs_f64(),
                peak_memory(),
                out.display()
            );
            Ok(())
        }
        Command::Eval {
            corpus,
            out,
            config: config_file,
            folds,
            structures,
            classes,
            mixtures,
            sweep,
            resamples,
            hat_affect,
            seed,
        } => {
            let sweep_classes = if sweep.iter().any(|s| s == "none") {
                Vec::new()
            } else {
                sweep
                    .iter()
                    .map(|s| s.parse::<usize>())
                    .collect::<Result<_, _>>()
                    .with_context(|| format!("--sweep {}: want whole numbers", sweep.join(",")))?
            };
            let corpus = Corpus::open(&corpus)?;
            let defaults = EvalConfig::default();
            let config = EvalConfig {
                train: TrainConfig {
                    classes,
                    mixtures,
                    structures: structures.unwrap_or(defaults.train.structures.clone()),
                    seed,
                    hat_affect,
                    prosody: prosody_config(config_file.as_deref())?,
                    ..defaults.train.clone()
                },
                folds,
                sweep_classes,
                resamples,
                progress: true,
                ..defaults
            };
            std::fs::create_dir_all(&out)
                .with_context(|| format!("{}: cannot create", out.display()))?;
            let result = evaluate(&corpus, &config)?;
            report::write(&result, &out)?;
            plots::write(&result, &out)?;
            print!("{}", report::markdown(&result));
            eprintln!(
                "evaluated in {:.1} s; peak memory {}; wrote {}",
                result.timing.total.as_secs_f64(),
                peak_memory(),
                out.display()
            );
            Ok(())
        }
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
        } => {
            let params = SynthConfig {
                seed,
                sessions,
                minutes_per_session: minutes,
                groups,
                classes,
            }
            .check()?;
            let manifest = write_corpus(&out, &params)?;
            eprintln!(
                "wrote {} sessions ({:.1} minutes) to {}",
                manifest.sessions.len(),
                sessions as f64 * minutes,
                out.join("corpus.toml").display()
            );
            Ok(())
        }
        Command::Corpus {
            command: CorpusCommand::Import { layout, dir, out },
        } => corpus_import(layout, &dir, out),
        Command::Model {
            command: ModelCommand::Inspect { model, json },
        } => model_inspect(&model, json),
        Command::Bench {
            command:
                BenchCommand::Load {
                    sessions,
                    seconds,
                    repeats,
                },
        } => {
            if sessions.is_empty()
                || sessions.contains(&0)
                || seconds.is_nan()
                || seconds < 2.0
                || repeats == 0
            {
                anyhow::bail!(
                    "bench load: --sessions takes counts ≥ 1, --seconds at least 2, --repeats at least 1"
                );
            }
            let exe = std::env::current_exe().context("cannot find the gestus executable")?;
            gestus::server::bench::run_load(&exe, &sessions, seconds, repeats)?;
            Ok(())
        }
        Command::Serve {
            config,
            model,
            listen,
            print_config,
            mic,
            device,
        } => {
            let mut config = match config {
                Some(path) => Config::load(&path)?,
                None => Config::default(),
            };
            config.server.apply_env(|k| std::env::var(k).ok())?;
            if let Some(m) = model {
                config.server.model = m.display().to_string();
            }
            if let Some(l) = listen {
                config.server.listen = l;
            }
            if print_config {
                print!("{}", config.to_toml());
                return Ok(());
            }
            let mic_device = mic.then_some(device);
            serve(config.server.check()?, mic_device)
        }
    }
}

/// `mic_device`: `Some(device)` runs the `mic` session (`device` `None`: the
/// default input).
fn serve(params: gestus::config::ServerParams, mic_device: Option<Option<String>>) -> Result<()> {
    let model = match &params.model {
        Some(path) => Model::load(path)?,
        None => Model::default_model()?,
    };
    let listen = params.listen;
    let mut server = gestus::server::Server::new(params, std::sync::Arc::new(model))?;
    if let Some(device) = &mic_device {
        server.start_mic(device.as_deref())?;
    }
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .with_context(|| format!("cannot listen on {listen}"))?;
        let addr = listener.local_addr()?;
        eprintln!("gestus: listening on {addr} (http://{addr}/)");
        server
            .run(listener, gestus::server::shutdown_signal())
            .await?;
        Ok(())
    })
}

fn model_inspect(path: &std::path::Path, json: bool) -> Result<()> {
    let model = Model::load(path)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    if json {
        writeln!(out, "{}", model.to_json_string()?)
    } else {
        let bytes = std::fs::metadata(path)
            .with_context(|| format!("{}: cannot read", path.display()))?
            .len();
        write!(out, "{}", model.summary()).and_then(|()| {
            writeln!(
                out,
                "file size: {:.2} MB ({bytes} bytes)",
                bytes as f64 / 1e6
            )
        })
    }
    .and_then(|()| out.flush())
    .or_else(ignore_broken_pipe)
}

/// One frame's arm joints: BVH joint name and `[x, y, z, w]`.
type BonePoses = Vec<(String, [f32; 4])>;

#[allow(clippy::too_many_arguments)]
fn synth(
    input: &PathBuf,
    model: &Model,
    structure: Structure,
    lag_ms: u64,
    offline: bool,
    affect: Option<[f32; 3]>,
    out: &PathBuf,
    frames_path: Option<PathBuf>,
    labels_path: Option<PathBuf>,
) -> Result<()> {
    let mut source = WavSource::open(input)?;
    let total_frames = gestus::clock::frames_in(source.duration_s()) as usize;
    let lag_frames = if offline {
        total_frames + 1
    } else {
        (lag_ms as usize).div_ceil(25)
    };
    let config = PipelineConfig {
        sample_rate_hz: source.sample_rate_hz(),
        channels: source.channels(),
        structure,
        lag_frames,
        affect,
    };
    let mut pipeline = Pipeline::new(model, &config)?;
    let mut jsonl = Vec::new();
    let mut poses: Vec<(usize, BonePoses)> = Vec::with_capacity(total_frames);
    let mut on_frame = |f: &Frame| {
        if frames_path.is_some() {
            jsonl.push(serde_json::to_string(f).unwrap_or_default());
        }
        poses.push((
            f.class,
            f.bones
                .iter()
                .map(|b| (b.joint.clone(), b.rotation_xyzw))
                .collect(),
        ));
    };
    let mut failure = None;
    source.stream_pcm(&mut |pcm| {
        if failure.is_none() {
            failure = pipeline.push_f32(pcm, &mut on_frame).err();
        }
    })?;
    if let Some(e) = failure {
        return Err(e).with_context(|| input.display().to_string());
    }
    pipeline
        .finish(&mut on_frame)
        .with_context(|| input.display().to_string())?;
    if poses.is_empty() {
        anyhow::bail!(
            "{}: too short: less than one 25 ms frame of audio",
            input.display()
        );
    }
    let skeleton = model.skeleton.to_skeleton()?;
    let mut bvh = Bvh::rest(skeleton, 1.0 / gestus::clock::FPS as f64, poses.len())?;
    for (k, (_, bones)) in poses.iter().enumerate() {
        for (joint, [x, y, z, w]) in bones {
            if let Some(j) = bvh.skeleton().index_of(joint) {
                let q = nalgebra::Quaternion::new(*w as f64, *x as f64, *y as f64, *z as f64);
                bvh.rotations_mut(k)[j] = nalgebra::UnitQuaternion::from_quaternion(q);
            }
        }
    }
    bvh.write_file(out)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    if let Some(path) = &frames_path {
        std::fs::write(path, jsonl.join("\n") + "\n")
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if let Some(path) = &labels_path {
        let mut csv = String::from("frame,t,class\n");
        for (k, (class, _)) in poses.iter().enumerate() {
            csv.push_str(&format!(
                "{k},{:.3},{class}\n",
                gestus::clock::frame_centre_s(k as u64)
            ));
        }
        std::fs::write(path, csv).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    eprintln!(
        "gestus: {} frames ({:.2} s), structure {structure}, lag {} frames{}; wrote {}",
        poses.len(),
        poses.len() as f64 / 40.0,
        lag_frames,
        if offline { " (offline)" } else { "" },
        out.display()
    );
    Ok(())
}

fn affect_csv(input: &PathBuf, model: &Model) -> Result<()> {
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
        anyhow::bail!(
            "{}: too short: less than one 25 ms frame of audio",
            input.display()
        );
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

/// Peak resident memory of this process (Linux), for people.
fn peak_memory() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(|l| l[6..].trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

fn corpus_import(layout: Layout, dir: &std::path::Path, out: Option<PathBuf>) -> Result<()> {
    let out = out.unwrap_or_else(|| dir.join(gestus::corpus::load::MANIFEST_FILE));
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

/// The `[prosody]` table of a configuration file, or the defaults.
fn prosody_config(path: Option<&Path>) -> Result<ProsodyConfig> {
    Ok(match path {
        Some(path) => Config::load(path)?.prosody,
        None => Config::default().prosody,
    })
}

fn prosody_csv(input: &PathBuf, mut extractor: ProsodyExtractor) -> Result<()> {
    let mut source = WavSource::open(input)?;
    let mut audio = source.audio_input()?;
    let mut frames: Vec<ProsodyFrame> =
        Vec::with_capacity((source.duration_s() * 40.0) as usize + 1);
    source.stream_into(&mut audio, &mut |s| {
        extractor.process(s, &mut |f| frames.push(*f))
    })?;
    extractor.finish(&mut |f| frames.push(*f));
    if frames.is_empty() {
        anyhow::bail!(
            "{}: too short: less than one 25 ms frame of audio",
            input.display()
        );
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

/// `gestus prosody x.wav | head` is not an error.
fn ignore_broken_pipe(e: std::io::Error) -> Result<()> {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        Ok(())
    } else {
        Err(e).context("writing stdout")
    }
}
