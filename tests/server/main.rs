//! The `gestus` binary and its server end to end, in one binary: the
//! commands (`motion-stats` among them), the WebSocket server, its errors,
//! timeouts and hostile clients, model reload, the default model, the
//! browser demo and the usage examples.

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/npz.rs"]
mod npz;
#[path = "../common/server.rs"]
mod server_common;

mod cli;
mod cli_edges;
mod default_model;
mod demo_browser;
mod examples;
mod hostile;
mod motion_stats;
mod nats;
mod record;
mod reload;
mod server;
mod server_errors;
mod server_timeouts;
mod synth;
mod vmc;
