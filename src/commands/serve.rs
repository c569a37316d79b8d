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
use gestus::server::settings::ServerParams;
use gestus::server::{reload_on_hangup, shutdown_signal, Server};

/// The flags of `gestus serve`.
pub struct ServeOptions {
    pub config: Option<PathBuf>,
    pub model: Option<PathBuf>,
    pub listen: Option<String>,
    /// Print the merged configuration as TOML instead of serving.
    pub print_config: bool,
    /// `Some(device)` also runs the `mic` session (`device` `None`: the
    /// default input).
    pub mic_device: Option<Option<String>>,
    /// `--vmc HOST:PORT`: also send frames to this VMC receiver.
    pub vmc: Option<String>,
    /// `--vmc-session ID`: only that session's frames.
    pub vmc_session: Option<String>,
    /// `--nats URL`: join the cluster of this NATS server.
    pub nats: Option<String>,
    /// `--node NAME`: this node's name in it.
    pub node: Option<String>,
}

/// Serves until SIGINT or SIGTERM, reloading the model on SIGHUP (or prints
/// the configuration).
pub fn run(options: ServeOptions) -> Result<()> {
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
    serve(params, options.mic_device)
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
