//! What the commands write for people: errors as one line, tables on
//! stdout that a closed pipe (`gestus prosody x.wav | head`) ends quietly.

use std::path::Path;

use anyhow::{Context, Result};

/// The error and its causes on one line, `: `-separated, each cause's
/// whitespace (line breaks included) collapsed to single spaces. A cause
/// whose text the line already holds (an error whose message includes its
/// source) is not repeated.
pub fn one_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// A write to stdout that ended at a closed pipe is not an error.
pub fn ignore_broken_pipe(e: std::io::Error) -> Result<()> {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        Ok(())
    } else {
        Err(e).context("writing stdout")
    }
}

/// The error for an input with no whole frame.
pub fn too_short(input: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: too short: less than one {} ms frame of audio",
        input.display(),
        gestus_core::clock::HOP_MS
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("x.wav: cannot open: {source}")]
    struct Open {
        source: std::io::Error,
    }

    #[test]
    fn a_multi_line_cause_is_one_line_and_not_repeated_when_flattened_above_it() {
        let toml_error = toml::from_str::<gestus::config::Config>("[prosody]\nf0_mx_hz = 1\n")
            .map_err(gestus_core::settings::TomlError)
            .unwrap_err();
        let e = anyhow::Error::new(toml_error).context("a.toml");
        let line = one_line(&e);
        assert!(!line.contains('\n'), "{line}");
        assert_eq!(
            line.matches("f0_mx_hz").count(),
            2,
            "the excerpt and the message, once each: {line}"
        );
    }

    #[test]
    fn a_cause_the_message_already_states_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Open { source: io });
        assert_eq!(one_line(&e), "x.wav: cannot open: no such file");
    }

    #[test]
    fn causes_the_message_does_not_state_are_joined() {
        let e = anyhow::anyhow!("inner").context("middle").context("outer");
        assert_eq!(one_line(&e), "outer: middle: inner");
    }
}
