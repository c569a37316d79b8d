//! The pipeline's cost per frame when N sessions take turns on one core,
//! 20 ms chunks round-robin, as the server's workers run them: what a
//! session costs once its state no longer stays in the caches. CPU time of
//! the thread, so other jobs on the machine change it little.
//! `cargo bench --bench interleaved -- 1 10 100 300`

use gestus_bench::procfs::rss_kib;
use gestus_core::model::Model;
use gestus_core::pipeline::{Pipeline, PipelineConfig, SharedModel};
use gestus_train::corpus::speech::{synthesise, Voice};

#[path = "common/cpu.rs"]
mod cpu;
use cpu::thread_cpu_s;

fn main() {
    let model = Model::default_model().expect("default model");
    let shared = SharedModel::new(&model).expect("model");
    let speech = synthesise(10.0, &Voice::default(), &[], 1).samples;
    let config = PipelineConfig {
        sample_rate_hz: 16_000,
        channels: 1,
        structure: "p|ahat".parse().unwrap(),
        lag_frames: 10,
        affect: None,
        emission_weight: None,
    };
    for arg in std::env::args().skip(1).filter(|a| a != "--bench") {
        let n: usize = arg.parse().expect("a session count");
        let rss0 = rss_kib("self");
        let mut pipelines: Vec<Pipeline> = (0..n)
            .map(|_| Pipeline::with_shared(&model, &shared, &config).unwrap())
            .collect();
        let chunk = 320;
        let chunks = if n == 1 { 5000 } else { 500 };
        let mut frames = 0u64;
        // Warm up the shared caches (unit-selection bounds) on the first second.
        for c in 0..50 {
            for (i, p) in pipelines.iter_mut().enumerate() {
                let at = ((c + i * 37) * chunk) % (speech.len() - chunk);
                p.push_f32(&speech[at..at + chunk], &mut |_| {}).unwrap();
            }
        }
        let rss1 = rss_kib("self");
        let started = thread_cpu_s();
        for c in 50..chunks {
            for (i, p) in pipelines.iter_mut().enumerate() {
                let at = ((c + i * 37) * chunk) % (speech.len() - chunk);
                p.push_f32(&speech[at..at + chunk], &mut |_| frames += 1)
                    .unwrap();
            }
        }
        let us = (thread_cpu_s() - started) * 1e6 / frames as f64;
        let kib = rss1.saturating_sub(rss0) as f64 / n as f64;
        println!(
            "{n:>5} sessions: {us:6.1} µs per frame ({frames} frames), {kib:.0} KiB per session"
        );
    }
}
