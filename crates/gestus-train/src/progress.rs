//! Progress bars for the long offline jobs (training, clustering,
//! evaluation): indicatif's, drawn on stderr only when the caller asks and
//! stderr is a terminal, so logs and pipes stay clean.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Whether bars are drawn: asked for, and stderr is a terminal.
pub(crate) fn drawn(enabled: bool) -> bool {
    enabled && std::io::stderr().is_terminal()
}

/// Where bars draw: stderr when [`drawn`], nowhere otherwise.
pub(crate) fn target(enabled: bool) -> ProgressDrawTarget {
    if drawn(enabled) {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    }
}

/// A bar of `len` steps (a spinner when `None`) in indicatif's `template`.
pub(crate) fn bar(enabled: bool, len: Option<u64>, template: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(len, target(enabled));
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}
