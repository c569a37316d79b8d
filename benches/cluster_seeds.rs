//! Gesture clustering across synthetic-corpus seeds: for each seed, the
//! corpus of `tests/training/corpus_synth.rs` (4 sessions × 1.5 min, K = 8) is
//! synthesised in memory, its arm features clustered with M = K, and the
//! adjusted Rand index against the planted frame labels printed, with the
//! confusion of planted and found classes and, per planted class, the
//! durations of its gestures against those of the found class matched to it.
//! Run: `cargo bench --bench cluster_seeds -- 1 2 3 4 5 6`.

#[path = "../tests/common/recovery.rs"]
mod recovery;

use gestus_train::cluster::{adjusted_rand_index, ClusterConfig};
use gestus_train::corpus::synth::{SynthConfig, PROTOTYPES};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let seeds: Vec<u64> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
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
        let (features, labels) = recovery::synthetic_arm_features(&params);
        let views: Vec<_> = features.iter().map(|f| f.view()).collect();
        let k = params.classes;
        let started = Instant::now();
        let fit = ClusterConfig {
            n_classes: k,
            seed: 1,
            ..ClusterConfig::default()
        }
        .check()?
        .fit(&views)?;
        let seconds = started.elapsed().as_secs_f64();
        let frames: Vec<usize> = labels.iter().map(Vec::len).collect();
        let planted = labels.concat();
        let found = recovery::frame_classes(&fit.segments, &frames);
        let ari = adjusted_rand_index(&planted, &found)
            .ok_or_else(|| anyhow::anyhow!("seed {seed}: no frames to score"))?;
        aris.push(ari);
        println!(
            "seed {seed}: ARI {ari:.3} (clustering {seconds:.1} s, log-likelihood {:.6e})",
            fit.log_likelihood
        );
        let mut confusion = vec![vec![0usize; k]; k];
        for (&p, &f) in planted.iter().zip(&found) {
            confusion[p][f] += 1;
        }
        println!("  frames per planted (row) and found (column) class:");
        for (p, row) in confusion.iter().enumerate() {
            let cells: Vec<String> = row.iter().map(|n| format!("{n:5}")).collect();
            println!("  {:12}{}", PROTOTYPES[p].name, cells.join(""));
        }
        println!("  gesture durations (frames): planted class → matched found class");
        for check in recovery::duration_checks(&fit.gestures(), &labels, k) {
            println!(
                "  {:12} → {}: planted n {:3} mean {:5.1} median {:5.1}; found n {:3} mean {:5.1} \
                 median {:5.1}; mean {:+5.1} %, KS {:.2}, purity {:.2}, coverage {:.2}",
                PROTOTYPES[check.class].name,
                check.found_class,
                check.planted.len(),
                recovery::mean(&check.planted),
                recovery::quantile(&check.planted, 0.5),
                check.found.len(),
                recovery::mean(&check.found),
                recovery::quantile(&check.found, 0.5),
                100.0 * check.mean_error(),
                check.ks(),
                check.purity,
                check.coverage
            );
        }
    }
    let min = aris.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = aris.iter().sum::<f64>() / aris.len().max(1) as f64;
    println!("ARI min {min:.3}, mean {mean:.3}");
    Ok(())
}
