//! The bodies of the `gestus` commands; `src/main.rs` parses the command
//! line and calls one of these. Each returns `anyhow::Result`: errors reach
//! the user as one line ([`output::one_line`]).

pub mod affect;
pub mod bench;
pub mod cluster_load;
pub mod corpus;
pub mod eval;
pub mod model;
pub mod motion_stats;
pub mod output;
pub mod prosody;
pub mod serve;
pub mod soak;
pub mod synth;
pub mod train;
