//! The bodies of the `gestus` commands, private to the binary;
//! `src/main.rs` parses the command line and calls one of these (`gestus
//! bench` calls the `gestus-bench` crate). Each returns `anyhow::Result`: errors reach
//! the user as one line ([`output::one_line`]).

pub mod affect;
pub mod corpus;
pub mod eval;
pub mod model;
pub mod motion_stats;
pub mod output;
pub mod prosody;
pub mod serve;
pub mod synth;
pub mod train;
