//! gestus: live speech in, arm-gesture animation out — the framework of
//! Bozkurt, Yemez & Erzin, *Affective Synthesis and Animation of Arm Gestures
//! from Speech Prosody*, as a streaming service. This crate is the service:
//! the server and its settings; the stages themselves are the streaming
//! core's (`gestus-core`), training and evaluation the training side's
//! (`gestus-train`), and the `gestus` binary's commands (`src/commands/`)
//! call all three. No stage runs here, so nothing here adds a delay but the
//! pacing of `realtime` streams (`latency_ms`).
//!
//! [`server`] (axum + tokio) serves the WebSocket protocol v1
//! (`proto/stream-v1.md`): each stream's `gestus_core::pipeline::Pipeline`
//! runs on a pool of worker threads, one per core, in turns of at most
//! 0.1 s of audio (off the async threads, so no stream holds up another),
//! all sharing one `gestus_core::pipeline::SharedModel`; frames go to the
//! client (paced to `latency_ms` after audio time in `realtime`) and to any
//! number of subscribers, on this server or, with nodes joined through NATS
//! ([`server::nats`], one NATS hop more), on any other. [`config`]
//! assembles the settings file from each table's owner.
//!
//! Layering: the core knows nothing of this crate or the training side (it
//! cannot: it does not depend on them); the server names nothing of the
//! training side or the load harness, which only the binary's commands use
//! (`tests/core/layering.rs` checks this, and that no two files of any
//! crate import each other).

pub mod config;
pub mod server;
