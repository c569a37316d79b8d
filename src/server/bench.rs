//! The old path of [`rss_kib`], which `examples/interleaved.rs` uses; the
//! load bench itself is `crate::commands::bench`.

pub use crate::procfs::rss_kib;
