//! Known-answer test of gesture clustering: sessions with planted gesture
//! prototypes must be recovered (per-frame adjusted Rand index ≥ 0.8, and
//! per-class mean gesture durations within 20 % of the planted ones).

use crate::planted::{planted_corpus, PlantedSession, PROTOTYPES};
use crate::recovery::{best_matching, frame_classes, mean, planted_durations};
use gestus_train::cluster::{adjusted_rand_index, ClusterConfig, ClusterFit};
use ndarray::ArrayView2;

/// 0.3 s: shorter than any planted gesture, longer than a transition.
const MIN_SEGMENT_FRAMES: usize = 12;

fn fit(corpus: &[PlantedSession], seed: u64) -> ClusterFit {
    let views: Vec<ArrayView2<'_, f32>> = corpus.iter().map(|s| s.features.view()).collect();
    let params = ClusterConfig {
        n_classes: PROTOTYPES,
        min_segment_frames: MIN_SEGMENT_FRAMES,
        seed,
        ..ClusterConfig::default()
    }
    .check()
    .unwrap_or_else(|e| panic!("{e}"));
    params.fit(&views).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn planted_gestures_are_recovered() {
    let corpus = planted_corpus(11, 4, 90.0);
    let fit = fit(&corpus, 0);
    let total_frames: usize = corpus.iter().map(|s| s.labels.len()).sum();

    // Segments tile every session and respect the minimum length.
    for (session, s) in corpus.iter().enumerate() {
        let own: Vec<_> = fit
            .segments
            .iter()
            .filter(|g| g.session == session)
            .collect();
        assert_eq!(own.first().map(|g| g.start_frame), Some(0));
        assert_eq!(own.last().map(|g| g.end_frame), Some(s.labels.len()));
        assert!(own.windows(2).all(|w| w[0].end_frame == w[1].start_frame));
    }
    assert!(fit
        .segments
        .iter()
        .all(|g| g.duration_frames() >= MIN_SEGMENT_FRAMES));
    assert_eq!(fit.classes_used(), PROTOTYPES);

    let planted: Vec<usize> = corpus
        .iter()
        .flat_map(|s| s.labels.iter().copied())
        .collect();
    let frames: Vec<usize> = corpus.iter().map(|s| s.labels.len()).collect();
    let recovered = frame_classes(&fit.segments, &frames);
    let ari = adjusted_rand_index(&planted, &recovered).unwrap_or(f64::NAN);
    println!(
        "planted corpus: {} sessions, {:.1} min, {} planted / {} recovered segments, \
         {} decoding passes (converged: {}), log-likelihoods {:?}",
        corpus.len(),
        total_frames as f64 / 40.0 / 60.0,
        corpus.iter().map(|s| s.segments.len()).sum::<usize>(),
        fit.segments.len(),
        fit.log_likelihoods.len(),
        fit.converged,
        fit.log_likelihoods
    );
    println!("adjusted Rand index (per frame, M = K = {PROTOTYPES}): {ari:.4}");
    assert!(ari >= 0.8, "ARI {ari} < 0.8");

    let matching = best_matching(&planted, &recovered, PROTOTYPES);
    let labels: Vec<Vec<usize>> = corpus.iter().map(|s| s.labels.clone()).collect();
    for (prototype, &class) in matching.iter().enumerate() {
        // Gestures: runs of one class, planted and found (a branch may
        // re-enter itself, and the planted chain may repeat a prototype).
        let planted_durations = planted_durations(&labels, prototype);
        let recovered_durations: Vec<usize> = fit
            .gestures()
            .iter()
            .filter(|g| g.class == class)
            .map(|g| g.duration_frames())
            .collect();
        let (p, r) = (mean(&planted_durations), mean(&recovered_durations));
        let error = (r - p).abs() / p;
        println!(
            "prototype {prototype} → class {class}: planted {} gestures, mean {p:.1} frames; \
             recovered {} gestures, mean {r:.1} frames ({:+.1} %)",
            planted_durations.len(),
            recovered_durations.len(),
            100.0 * (r - p) / p
        );
        assert!(
            error <= 0.2,
            "prototype {prototype}: mean duration off by {:.1} %",
            100.0 * error
        );
    }
}

#[test]
fn clustering_is_deterministic_across_thread_counts() {
    let corpus = planted_corpus(5, 3, 30.0);
    let parallel = fit(&corpus, 3);
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map(|pool| pool.install(|| fit(&corpus, 3)))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(parallel, single);
}
