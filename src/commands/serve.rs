//! `gestus serve`: the streaming server, its `[server]` settings merged
//! from the defaults, a configuration file, the environment and the flags
//! (in that order, the later winning); likewise the `[vmc]` table and
//! `--vmc`/`--vmc-session`, the `[record]` table, and the `[nats]` table
//! (formerly `[cluster]`) and `--nats`/`--node`. SIGHUP reloads the
//! model file (`gestus::server::live`).

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};

use gestus::config::Config;
use gestus::server::live::LiveModel;
use gestus::server::settings::{ServerConfig, ServerParams};
use gestus::server::{reload_on_hangup, shutdown_signal, Server};
use gestus_core::pipeline::MAX_LAG_MS;

/// The flags of `gestus serve`.
#[derive(clap::Args)]
pub struct ServeArgs {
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
}

/// The `[server]` defaults, for `serve --help`.
pub fn defaults_help() -> String {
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

/// Serves until SIGINT or SIGTERM, reloading the model on SIGHUP (or prints
/// the configuration).
pub fn run(options: ServeArgs) -> Result<()> {
    let mut config = match &options.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    for warning in &config.warnings {
        eprintln!("gestus: warning: {warning}");
    }
    config.server.apply_env(|k| std::env::var(k).ok())?;
    if let Some(m) = options.model {
        config.server.model = m.display().to_string();
    }
    if let Some(l) = options.listen {
        config.server.listen = l;
    }
    if let Some(v) = options.vmc {
        config.vmc.target = v;
    }
    if let Some(s) = options.vmc_session {
        config.vmc.session = s;
    }
    config.nats.apply_env(|k| std::env::var(k).ok());
    if let Some(n) = options.nats {
        config.nats.nats = n;
    }
    if let Some(n) = options.node {
        config.nats.node = n;
    }
    if options.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    let mut params = config.server.check()?;
    params.vmc = config.vmc.check()?;
    params.vmc_allow = config.vmc.allowed()?;
    params.record = config.record.check()?;
    params.nats = config.nats.check()?;
    serve(params, options.mic.then_some(options.device))
}

fn serve(params: ServerParams, mic_device: Option<Option<String>>) -> Result<()> {
    let file = params.model.clone();
    let (model, hash) = LiveModel::read(file.as_deref()).with_context(|| match &file {
        Some(f) => f.display().to_string(),
        None => "the built-in model".into(),
    })?;
    let live = LiveModel::new(Arc::new(model), file, Some(hash))?;
    let listen = params.listen;
    let vmc = params.vmc.clone();
    let nats = params.nats.clone();
    let mut server = Server::with_model(params, live)?;
    if let Some(v) = vmc {
        let which = v.session.as_deref().unwrap_or("every session");
        eprintln!("gestus: sending VMC to {} ({which})", v.target);
    }
    if let Some(device) = &mic_device {
        server.start_mic(device.as_deref())?;
    }
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .with_context(|| format!("cannot listen on {listen}"))?;
        let addr = listener.local_addr()?;
        let shutdown = shutdown_signal().context("cannot install the signal handlers")?;
        let reload = reload_on_hangup(server.sessions().clone())
            .context("cannot install the SIGHUP handler")?;
        tokio::spawn(reload);
        eprintln!("gestus: listening on {addr} (http://{addr}/)");
        if let Some(c) = &nats {
            eprintln!("gestus: node {} of the cluster at {}", c.node, c.nats_shown);
        }
        server.run(listener, shutdown).await?;
        Ok(())
    })
}
