//! gestus: live speech in, arm-gesture animation out — the framework of
//! Bozkurt, Yemez & Erzin, *Affective Synthesis and Animation of Arm Gestures
//! from Speech Prosody*, as a streaming service. This crate is the service:
//! the server and its settings; the stages themselves are the streaming
//! core's (`gestus-core`), training and evaluation the training side's
//! (`gestus-train`), and the `gestus` binary's commands (`src/commands/`)
//! call all three. No stage runs here, so nothing here adds a delay but the
//! pacing of `realtime` streams (`latency_ms`).
//!
//! The shells: [`server`] (axum + tokio) serves the WebSocket protocol v1
//! (`proto/stream-v1.md`): each stream's `gestus_core::pipeline` runs on a pool of
//! worker threads, one per core, in turns of at most 0.1 s of audio (off
//! the async threads, so no stream holds up another), all sharing one
//! `gestus_core::pipeline::SharedModel`; frames go to the client (paced to
//! `latency_ms` after audio time in `realtime`) and to any number of
//! subscribers, on this server or, in a cluster joined through NATS
//! (`server::cluster`, one NATS hop more), on any other. [`config`] assembles the settings
//! file from each table's owner.
//!
//! Layering: the streaming core and the shared modules import nothing from
//! the training side or the shells, the server nothing from the training
//! side, and no file imports from a file that imports from it; the test
//! `tests/core/layering.rs` holds the tree to this.
//!

pub mod config;
pub mod server;
