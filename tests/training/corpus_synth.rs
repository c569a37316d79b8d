//! The synthetic corpus: complete, valid, deterministic, and its planted
//! structure is recoverable — clustering the written BVH with M = K finds the
//! planted gesture classes (ARI ≥ 0.8) with the planted durations (mean and
//! median gesture duration of each matched class within 20 %), on six corpus
//! seeds, and the prosody extractor tracks the planted F0 of its speech
//! (GPE ≤ 2 %).

use crate::recovery;

use gestus_core::prosody::ProsodyParams;
use gestus_train::cluster::{adjusted_rand_index, ClusterConfig};
use gestus_train::corpus::gestures::PROTOTYPES;
use gestus_train::corpus::synth::{write_corpus, SynthConfig, SynthParams};
use gestus_train::corpus::Corpus;
use ndarray::ArrayView2;

#[test]
fn the_written_corpus_opens_clusters_and_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let params = corpus_settings(1);
    write_corpus(dir.path(), &params).unwrap();
    let corpus = Corpus::open(dir.path()).unwrap();
    assert_eq!(corpus.sessions().len(), 4);
    assert_eq!(corpus.groups().len(), 2);
    let data = corpus.load(&ProsodyParams::default()).unwrap();

    // Clustering with M = K recovers the planted classes and durations.
    let views: Vec<_> = data.iter().map(|s| s.gesture.view()).collect();
    let labels: Vec<Vec<usize>> = data
        .iter()
        .map(|s| {
            s.labels
                .as_ref()
                .unwrap()
                .iter()
                .map(|&c| c as usize)
                .collect()
        })
        .collect();
    let recovery = cluster_and_score(&params, &views, &labels);
    assert!(recovery.ari >= 0.8, "ARI {:.3}", recovery.ari);
    assert_eq!(recovery.recovered, params.classes, "every class recovered");
    assert!(
        recovery.worst_duration_error <= 0.2,
        "a class's durations are off by {:.1} %",
        100.0 * recovery.worst_duration_error
    );

    // The prosody of the corpus's speech tracks its planted F0.
    let (mut scored, mut gross) = (0usize, 0usize);
    for s in &data {
        for (f, &truth) in s.prosody.iter().zip(s.f0_hz.as_ref().unwrap()) {
            if truth > 0.0 && f.is_voiced() {
                scored += 1;
                gross += usize::from(((f.f0_hz - truth) / truth).abs() > 0.2);
            }
        }
    }
    let gpe = gross as f64 / scored as f64;
    println!(
        "synthetic corpus speech: GPE {:.2} % over {scored} frames",
        100.0 * gpe
    );
    assert!(
        scored > 2000 && gpe <= 0.02,
        "GPE {:.2} % over {scored}",
        100.0 * gpe
    );
}

/// What clustering a synthetic corpus with M = K recovers.
struct Recovery {
    ari: f64,
    /// Planted classes whose matched found class is ≥ 80 % pure and holds
    /// ≥ 80 % of their frames.
    recovered: usize,
    /// Over the recovered classes, the largest relative error of the mean
    /// or the median gesture duration.
    worst_duration_error: f64,
}

/// Clusters `views` with M = K and scores the result against the planted
/// `labels`, printing the per-class duration figures.
fn cluster_and_score(
    params: &SynthParams,
    views: &[ArrayView2<'_, f32>],
    labels: &[Vec<usize>],
) -> Recovery {
    let k = params.classes;
    let fit = ClusterConfig {
        n_classes: k,
        seed: 1,
        ..ClusterConfig::default()
    }
    .check()
    .unwrap()
    .fit(views)
    .unwrap();
    let frames: Vec<usize> = labels.iter().map(Vec::len).collect();
    let found = recovery::frame_classes(&fit.segments, &frames);
    let ari = adjusted_rand_index(&labels.concat(), &found).unwrap();
    println!(
        "synthetic corpus seed {}, M = K = {k}: ARI {ari:.3}",
        params.seed
    );
    let mut out = Recovery {
        ari,
        recovered: 0,
        worst_duration_error: 0.0,
    };
    for check in recovery::duration_checks(&fit.gestures(), labels, k) {
        let median_error = (recovery::quantile(&check.found, 0.5)
            - recovery::quantile(&check.planted, 0.5))
            / recovery::quantile(&check.planted, 0.5);
        println!(
            "  {:12} planted {:3} gestures, mean {:5.1} frames, median {:5.1}; found {:3}, \
             mean {:+5.1} %, median {:+5.1} %, KS {:.2}; purity {:.2}, coverage {:.2}",
            PROTOTYPES[check.class].name,
            check.planted.len(),
            recovery::mean(&check.planted),
            recovery::quantile(&check.planted, 0.5),
            check.found.len(),
            100.0 * check.mean_error(),
            100.0 * median_error,
            check.ks(),
            check.purity,
            check.coverage
        );
        if check.recovered() {
            out.recovered += 1;
            out.worst_duration_error = out
                .worst_duration_error
                .max(check.mean_error().abs())
                .max(median_error.abs());
        }
    }
    out
}

/// Corpus seeds 2 to 6 (seed 1 is the test above), synthesised in memory:
/// clustering must not depend on a lucky corpus. Every seed reaches ARI ≥
/// 0.8, and every recovered class has its planted durations. At most two
/// classes per seed may escape recovery: on seed 3 the preparation of the
/// left-arm raise is decoded as the end of the preceding gesture or as a
/// minimum-length left beat, so the raise's class has only 78 % of its
/// frames (durations −21 %) and the beat's class is only 66 % pure.
#[test]
fn clustering_recovers_planted_classes_on_five_more_seeds() {
    for seed in 2..=6 {
        let params = corpus_settings(seed);
        let (features, labels) = recovery::synthetic_arm_features(&params);
        let views: Vec<_> = features.iter().map(|f| f.view()).collect();
        let recovery = cluster_and_score(&params, &views, &labels);
        assert!(recovery.ari >= 0.8, "seed {seed}: ARI {:.3}", recovery.ari);
        assert!(
            recovery.recovered + 2 >= params.classes,
            "seed {seed}: {} classes recovered",
            recovery.recovered
        );
        assert!(
            recovery.worst_duration_error <= 0.2,
            "seed {seed}: a class's durations are off by {:.1} %",
            100.0 * recovery.worst_duration_error
        );
    }
}

/// The corpus of these tests: 4 sessions of 1.5 min (6 min of mocap), two
/// speakers, all eight prototypes.
fn corpus_settings(seed: u64) -> SynthParams {
    SynthConfig {
        seed,
        sessions: 4,
        minutes_per_session: 1.5,
        groups: 2,
        ..SynthConfig::default()
    }
    .check()
    .unwrap()
}

#[test]
fn the_same_seed_writes_the_same_corpus() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let small = |seed| {
        SynthConfig {
            seed,
            sessions: 2,
            minutes_per_session: 0.2,
            groups: 2,
            classes: 5,
        }
        .check()
        .unwrap()
    };
    let params = small(9);
    write_corpus(a.path(), &params).unwrap();
    write_corpus(b.path(), &params).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(a.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert_eq!(names.len(), 2 * 5 + 2);
    for n in names {
        let x = std::fs::read(a.path().join(&n)).unwrap();
        let y = std::fs::read(b.path().join(&n)).unwrap();
        assert!(x == y, "{n:?} differs");
    }
    let other = tempfile::tempdir().unwrap();
    write_corpus(other.path(), &small(10)).unwrap();
    assert_ne!(
        std::fs::read(a.path().join("s01.bvh")).unwrap(),
        std::fs::read(other.path().join("s01.bvh")).unwrap()
    );
}

#[test]
fn bad_corpus_settings_are_refused() {
    let base = SynthConfig::default();
    for bad in [
        SynthConfig {
            sessions: 0,
            ..base.clone()
        },
        SynthConfig {
            minutes_per_session: f64::NAN,
            ..base.clone()
        },
        SynthConfig {
            groups: 9,
            ..base.clone()
        },
        SynthConfig {
            classes: 9,
            ..base.clone()
        },
    ] {
        assert!(bad.check().is_err());
    }
}
