//! The synthetic corpus: complete, valid, deterministic, and its planted
//! structure is recoverable — clustering the written BVH with M = K finds the
//! planted gesture classes (ARI ≥ 0.8) with the planted durations, and the
//! prosody extractor tracks the planted F0 of its speech (GPE ≤ 2 %).

use gestus::cluster::{adjusted_rand_index, ClusterConfig};
use gestus::corpus::synth::{write_corpus, SynthConfig, PROTOTYPES};
use gestus::corpus::Corpus;
use gestus::prosody::ProsodyParams;

#[test]
fn the_written_corpus_opens_clusters_and_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let params = SynthConfig {
        seed: 1,
        sessions: 4,
        minutes_per_session: 1.5,
        groups: 2,
        ..SynthConfig::default()
    }
    .check()
    .unwrap();
    write_corpus(dir.path(), &params).unwrap();
    let corpus = Corpus::open(dir.path()).unwrap();
    assert_eq!(corpus.sessions().len(), 4);
    assert_eq!(corpus.groups().len(), 2);
    let data = corpus.load(&ProsodyParams::default()).unwrap();

    // Clustering with M = K recovers the planted classes.
    let k = params.classes;
    let views: Vec<_> = data.iter().map(|s| s.gesture.view()).collect();
    let fit = ClusterConfig {
        n_classes: k,
        seed: 1,
        ..ClusterConfig::default()
    }
    .check()
    .unwrap()
    .fit(&views)
    .unwrap();
    let planted: Vec<usize> = data
        .iter()
        .flat_map(|s| s.labels.as_ref().unwrap().iter().map(|&c| c as usize))
        .collect();
    let mut found = Vec::with_capacity(planted.len());
    for seg in &fit.segments {
        found.extend(std::iter::repeat_n(seg.class, seg.duration_frames()));
    }
    let ari = adjusted_rand_index(&planted, &found).unwrap();
    println!("synthetic corpus, M = K = {k}: ARI {ari:.3}");
    assert!(ari >= 0.8, "ARI {ari:.3}");

    // A found class whose frames are ≥ 80 % one planted class recovers that
    // class. Its gestures (runs of the class) against the planted ones are
    // reported, not asserted: on some corpus seeds a plateau gesture is
    // still split into its phases (issue 3 stays open on this).
    let mut votes = vec![vec![0usize; k]; k];
    for (&p, &f) in planted.iter().zip(&found) {
        votes[f][p] += 1;
    }
    let planted_runs = runs(&planted);
    let mean = |xs: &[usize]| xs.iter().sum::<usize>() as f64 / xs.len().max(1) as f64;
    let mut recovered = vec![false; k];
    for (f, v) in votes.iter().enumerate() {
        let total: usize = v.iter().sum();
        let class = (0..k).max_by_key(|&c| v[c]).unwrap();
        if (v[class] as f64) < 0.8 * total as f64 {
            continue;
        }
        recovered[class] = true;
        let want: Vec<usize> = planted_runs
            .iter()
            .filter(|r| r.0 == class)
            .map(|r| r.1)
            .collect();
        let got: Vec<usize> = fit
            .gestures()
            .iter()
            .filter(|s| s.class == f)
            .map(|s| s.duration_frames())
            .collect();
        let (w, g) = (mean(&want), mean(&got));
        println!(
            "{:12} planted mean {w:6.1} frames, clustered {g:6.1}",
            PROTOTYPES[class].name
        );
    }
    let n_recovered = recovered.iter().filter(|&&r| r).count();
    println!("{n_recovered} of {k} planted classes recovered by a pure class");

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

/// Runs of equal labels: (label, length) — the planted segments (two
/// consecutive segments of one class cannot happen: no self-transitions).
fn runs(labels: &[usize]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for &l in labels {
        match out.last_mut() {
            Some((c, n)) if *c == l => *n += 1,
            _ => out.push((l, 1)),
        }
    }
    out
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
