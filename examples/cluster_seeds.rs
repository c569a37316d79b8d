//! Gesture clustering across synthetic-corpus seeds: for each seed, the
//! corpus of `tests/corpus_synth.rs` (4 sessions × 1.5 min, K = 8) is
//! synthesised in memory, its arm features clustered with M = K, and the
//! adjusted Rand index against the planted frame labels printed with the
//! confusion of planted and found classes.
//! Run: `cargo run --release --example cluster_seeds -- 1 2 3 4 5 6`.

use gestus::cluster::{adjusted_rand_index, ClusterConfig};
use gestus::corpus::synth::{synthesise_session, SynthConfig, PROTOTYPES};
use gestus::mocap::{ArmFeatures, JointMap};
use ndarray::{s, Array2};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let seeds: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let seeds = if seeds.is_empty() {
        (1..=6).collect()
    } else {
        seeds
    };
    let mut aris = Vec::new();
    for seed in seeds {
        let params = SynthConfig {
            seed,
            sessions: 4,
            minutes_per_session: 1.5,
            groups: 2,
            ..SynthConfig::default()
        }
        .check()?;
        let started = Instant::now();
        let mut features: Vec<Array2<f32>> = Vec::new();
        let mut planted: Vec<usize> = Vec::new();
        for index in 0..params.sessions {
            let session = synthesise_session(&params, index)?;
            let map = JointMap::detect(session.bvh.skeleton())?;
            let arm = ArmFeatures::extract(&session.bvh, &map);
            let frames = session.labels.len().min(arm.frames());
            features.push(arm.features().slice(s![..frames, ..]).to_owned());
            planted.extend(session.labels[..frames].iter().map(|&c| usize::from(c)));
        }
        let synthesised = started.elapsed();
        let views: Vec<_> = features.iter().map(|f| f.view()).collect();
        let k = params.classes;
        let started = Instant::now();
        let fit = ClusterConfig {
            n_classes: k,
            seed: 1,
            states_per_branch: std::env::var("S")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(ClusterConfig::default().states_per_branch),
            split_merge_rounds: std::env::var("SM")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(ClusterConfig::default().split_merge_rounds),
            ..ClusterConfig::default()
        }
        .check()?
        .fit(&views)?;
        let fitted = started.elapsed();
        let mut found = Vec::with_capacity(planted.len());
        for segment in &fit.segments {
            found.extend(std::iter::repeat_n(
                segment.class,
                segment.duration_frames(),
            ));
        }
        let ari = adjusted_rand_index(&planted, &found)
            .ok_or_else(|| anyhow::anyhow!("seed {seed}: no frames to score"))?;
        aris.push(ari);
        println!(
            "seed {seed}: ARI {ari:.3} (synthesis {:.1} s, clustering {:.1} s, {} passes, ll {:.6e})",
            synthesised.as_secs_f64(),
            fitted.as_secs_f64(),
            fit.log_likelihoods.len(),
            fit.log_likelihood
        );
        let mut confusion = vec![vec![0usize; k]; k];
        for (&p, &f) in planted.iter().zip(&found) {
            confusion[p][f] += 1;
        }
        for (p, row) in confusion.iter().enumerate() {
            let cells: Vec<String> = row.iter().map(|n| format!("{n:5}")).collect();
            println!("  {:12}{}", PROTOTYPES[p].name, cells.join(""));
        }
    }
    let min = aris.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = aris.iter().sum::<f64>() / aris.len() as f64;
    println!("ARI min {min:.3}, mean {mean:.3}");
    Ok(())
}
