//! Clustering cost at the paper's M = 40: seconds of fitting per minute of
//! 40 fps, 24-column arm features (the mocap stage's layout), and the peak
//! resident memory of the process. Data: the planted synthetic corpus of the
//! clustering test. Run with `cargo bench --bench cluster`.

#[path = "../tests/common/planted.rs"]
mod planted;

use gestus_train::cluster::ClusterConfig;
use ndarray::ArrayView2;
use std::time::Instant;

const SESSIONS: usize = 10;
const SESSION_SECONDS: f64 = 60.0;

/// Peak resident set size (VmHWM) in KiB, where /proc has it.
fn peak_resident_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    let corpus = planted::planted_corpus(2024, SESSIONS, SESSION_SECONDS);
    let views: Vec<ArrayView2<'_, f32>> = corpus.iter().map(|s| s.features.view()).collect();
    let frames: usize = views.iter().map(|v| v.nrows()).sum();
    let minutes = frames as f64 / 40.0 / 60.0;
    let params = ClusterConfig {
        n_classes: 40,
        progress: true,
        ..ClusterConfig::default()
    }
    .check()
    .unwrap_or_else(|e| panic!("{e}"));

    let started = Instant::now();
    let fit = params.fit(&views).unwrap_or_else(|e| panic!("{e}"));
    let seconds = started.elapsed().as_secs_f64();
    let passes = fit.decoding_passes;

    println!(
        "cluster: M = 40, S = {}, {} sessions, {frames} frames ({minutes:.2} min of 40 fps × 24 features), {} threads",
        params.config().states_per_branch,
        SESSIONS,
        rayon::current_num_threads()
    );
    println!(
        "cluster: {seconds:.2} s total, {passes} decoding passes ({} split–merge moves kept), {} segments, {} classes used",
        fit.moves_accepted,
        fit.segments.len(),
        fit.classes_used()
    );
    println!(
        "cluster: {:.3} s per minute of mocap ({:.4} s per minute per decoding pass)",
        seconds / minutes,
        seconds / minutes / passes as f64
    );
    match peak_resident_kib() {
        Some(kib) => println!(
            "cluster: peak resident memory (VmHWM) {:.1} MiB",
            kib as f64 / 1024.0
        ),
        None => println!("cluster: peak resident memory unavailable (no /proc/self/status)"),
    }
}
