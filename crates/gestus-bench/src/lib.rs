//! The load and soak harness behind `gestus bench load` and `gestus bench
//! soak`: realtime sessions, each with a subscriber, against a `gestus serve`
//! child ([`load`]; two cluster nodes and a `nats-server`: [`nats_load`]),
//! the long mixed run with vanishing clients and stalled subscribers
//! ([`soak`]), and the process figures they read from `/proc` ([`procfs`]).
//! It talks to the server only over its sockets, as a client would, so it
//! imports nothing of the server; it is a crate of its own so that the
//! server's library does not carry it. [`command`] holds the subcommands
//! as the `gestus` binary parses them.

pub mod command;
pub mod load;
pub mod nats_load;
pub mod procfs;
pub mod soak;
