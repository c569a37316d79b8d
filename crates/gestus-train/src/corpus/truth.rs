//! Optional ground truth of a session, one row per 40 fps frame: the gesture
//! class of each frame (`labels_csv`: `frame,t,class`) and the F0 of each
//! frame (`f0_csv`: `frame,t,f0_hz`). Synthetic corpora plant them; they
//! score clustering (§3.1: are the planted classes recovered?) and the pitch
//! tracker. Not from the paper.
//!
//! Rules: the header is exact; `frame` counts 0, 1, 2, … with no gaps (the
//! `t` column is informative and not checked against the clock); `class` is
//! a non-negative integer; `f0_hz` is finite and either ≥ 0 (0 = unvoiced)
//! or −1 (a frame not to be scored).

use std::path::Path;

/// The labels CSV header.
pub const LABELS_HEADER: &str = "frame,t,class";
/// The F0 CSV header.
pub const F0_HEADER: &str = "frame,t,f0_hz";

/// Why a ground-truth CSV was refused; `line` is 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{message}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
pub struct TruthCsvError {
    pub line: Option<usize>,
    pub message: String,
}

fn err(line: Option<usize>, message: impl Into<String>) -> TruthCsvError {
    TruthCsvError {
        line,
        message: message.into(),
    }
}

/// Rows of `frame,t,<value>` with `value` parsed by `parse`.
fn read_rows<T>(
    text: &str,
    header: &str,
    parse: impl Fn(&str) -> Result<T, String>,
) -> Result<Vec<T>, TruthCsvError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let found = lines.next().map(|(_, l)| l.trim()).unwrap_or_default();
    let fields: Vec<&str> = found.split(',').map(str::trim).collect();
    if fields != header.split(',').collect::<Vec<_>>() {
        return Err(err(
            Some(1),
            format!("header must be `{header}`, found `{found}`"),
        ));
    }
    let mut out = Vec::new();
    for (i, raw) in lines {
        let line = Some(i + 1);
        let fields: Vec<&str> = raw.split(',').map(str::trim).collect();
        if fields.len() != 3 {
            return Err(err(
                line,
                format!("expected 3 fields, found {}", fields.len()),
            ));
        }
        let frame: usize = fields[0]
            .parse()
            .map_err(|_| err(line, format!("frame `{}` is not a whole number", fields[0])))?;
        if frame != out.len() {
            return Err(err(
                line,
                format!("frame {frame} where frame {} was expected", out.len()),
            ));
        }
        out.push(parse(fields[2]).map_err(|m| err(line, m))?);
    }
    if out.is_empty() {
        return Err(err(None, "no rows after the header"));
    }
    Ok(out)
}

/// Parses a labels CSV: the class of frames 0, 1, 2, …
pub fn parse_labels(text: &str) -> Result<Vec<u32>, TruthCsvError> {
    read_rows(text, LABELS_HEADER, |s| {
        s.parse::<u32>()
            .map_err(|_| format!("class `{s}` is not a non-negative whole number"))
    })
}

/// Parses an F0 CSV: the F0 (Hz; 0 unvoiced, −1 not scored) of frames 0, 1, 2, …
pub fn parse_f0(text: &str) -> Result<Vec<f32>, TruthCsvError> {
    read_rows(text, F0_HEADER, |s| match s.parse::<f32>() {
        Ok(v) if v.is_finite() && (v >= 0.0 || v == -1.0) => Ok(v),
        _ => Err(format!("f0_hz `{s}` must be a finite number ≥ 0, or −1")),
    })
}

/// Reads a file for one of the parsers.
pub fn read(path: &Path) -> Result<String, TruthCsvError> {
    std::fs::read_to_string(path).map_err(|e| err(None, format!("cannot read: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_and_f0_parse_and_check_their_rows() {
        assert_eq!(
            parse_labels("frame,t,class\n0,0.025,3\n1,0.05,3\n2,0.075,1\n"),
            Ok(vec![3, 3, 1])
        );
        assert_eq!(
            parse_f0("frame,t,f0_hz\n0,0.025,0\n1,0.05,-1\n2,0.075,120.5\n"),
            Ok(vec![0.0, -1.0, 120.5])
        );
        let e = parse_labels("frame,t,class\n0,0.025,3\n2,0.05,3\n").expect_err("gap");
        assert_eq!(e.line, Some(3));
        assert!(parse_f0("frame,t,f0_hz\n0,0.025,-3\n").is_err());
        assert!(parse_labels("frame,time,class\n0,0,0\n").is_err());
        assert!(parse_labels("frame,t,class\n").is_err());
    }
}
