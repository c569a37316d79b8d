//! Trains one ε-SVR (RBF, C = 10, ε = 0.1) with gestus's solver on a CSV and
//! writes its predictions on another: the Rust half of
//! `svr_vs_sklearn.py` beside it, which runs it.
//!
//! Usage: `cargo run --release --example svr_csv -- TRAIN.csv TEST.csv OUT.csv GAMMA TOLERANCE`
//! (CSV: a header line, then rows of features with the target last; OUT:
//! one prediction per line).

use std::process::ExitCode;

use gestus_core::affect::svr::{fit, SvrSettings};

fn read_csv(path: &str) -> Result<(Vec<f64>, Vec<f64>, usize), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let (mut x, mut y, mut dims) = (Vec::new(), Vec::new(), 0);
    for (i, line) in text.lines().enumerate().skip(1) {
        let row: Vec<f64> = line
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{path}: line {}: {e}", i + 1))?;
        if row.len() < 2 || (dims != 0 && row.len() - 1 != dims) {
            return Err(format!("{path}: line {}: wrong number of columns", i + 1));
        }
        dims = row.len() - 1;
        x.extend_from_slice(&row[..dims]);
        y.push(row[dims]);
    }
    Ok((x, y, dims))
}

fn run(args: &[String]) -> Result<(), String> {
    let [train, test, out, gamma, tolerance] = args else {
        return Err("usage: svr_csv TRAIN.csv TEST.csv OUT.csv GAMMA TOLERANCE".into());
    };
    let number = |s: &str| s.parse::<f64>().map_err(|e| format!("{s}: {e}"));
    let (x, y, dims) = read_csv(train)?;
    let (xt, _, dims_t) = read_csv(test)?;
    if dims != dims_t {
        return Err(format!("{train} has {dims} features, {test} has {dims_t}"));
    }
    let settings = SvrSettings {
        c: 10.0,
        epsilon: 0.1,
        gamma: number(gamma)?,
        tolerance: number(tolerance)?,
        kernel_cache_mb: 200,
        max_iterations: 10_000_000,
    };
    let started = std::time::Instant::now();
    let model = fit(&x, dims, &y, &settings).map_err(|e| e.to_string())?;
    eprintln!(
        "gestus fit: {:.3} s, {} support vectors",
        started.elapsed().as_secs_f64(),
        model.support_vector_count()
    );
    let text: String = xt
        .chunks_exact(dims)
        .map(|row| format!("{:.17e}\n", model.predict(row)))
        .collect();
    std::fs::write(out, text).map_err(|e| format!("{out}: {e}"))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("svr_csv: {e}");
            ExitCode::FAILURE
        }
    }
}
