//! The synthetic corpus: complete, deterministic, and its planted structure
//! is recoverable — clustering the written BVH with M = K finds the planted
//! gesture classes (ARI ≥ 0.8) with the planted durations.

use gestus::cluster::{adjusted_rand_index, ClusterConfig};
use gestus::corpus::manifest::Manifest;
use gestus::corpus::synth::{write_corpus, SynthConfig, PROTOTYPES};
use gestus::mocap::bvh::Bvh;
use gestus::mocap::features::ArmFeatures;
use gestus::mocap::joints::JointMap;

fn read_labels(path: &std::path::Path) -> Vec<usize> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn clustering_recovers_the_planted_gestures() {
    let dir = tempfile::tempdir().unwrap();
    let params = SynthConfig {
        seed: 3,
        sessions: 4,
        minutes_per_session: 1.5,
        groups: 2,
        ..SynthConfig::default()
    }
    .check()
    .unwrap();
    let manifest = write_corpus(dir.path(), &params).unwrap();
    let mut features = Vec::new();
    let mut truth = Vec::new();
    for s in &manifest.sessions {
        let bvh = Bvh::from_file(dir.path().join(&s.bvh)).unwrap();
        let map = JointMap::detect(bvh.skeleton()).unwrap();
        let f = ArmFeatures::extract(&bvh, &map);
        let labels = read_labels(&dir.path().join(s.labels_csv.as_ref().unwrap()));
        assert_eq!(f.frames(), labels.len(), "{}: mocap and label frames", s.id);
        features.push(f.features().clone());
        truth.push(labels);
    }
    let k = params.classes;
    let fit = ClusterConfig {
        n_classes: k,
        seed: 1,
        ..ClusterConfig::default()
    }
    .check()
    .unwrap()
    .fit(&features.iter().map(|f| f.view()).collect::<Vec<_>>())
    .unwrap();
    let mut found = vec![0usize; truth.iter().map(Vec::len).sum()];
    let mut offsets = vec![0];
    for t in &truth {
        offsets.push(offsets.last().unwrap() + t.len());
    }
    for seg in &fit.segments {
        for f in seg.start_frame..seg.end_frame {
            found[offsets[seg.session] + f] = seg.class;
        }
    }
    let planted: Vec<usize> = truth.concat();
    let ari = adjusted_rand_index(&planted, &found).unwrap();
    println!("synthetic corpus, M = K = {k}: ARI {ari:.3}");
    let mut conf = vec![vec![0usize; k]; k];
    for (&p, &f) in planted.iter().zip(&found) {
        conf[p][f] += 1;
    }
    for (i, row) in conf.iter().enumerate() {
        println!("{:12} {:?}", PROTOTYPES[i].name, row);
    }
    assert!(ari >= 0.8, "ARI {ari:.3}");
}

#[test]
fn the_same_seed_writes_the_same_corpus() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let params = SynthConfig {
        seed: 9,
        sessions: 2,
        minutes_per_session: 0.2,
        groups: 2,
        classes: 5,
    }
    .check()
    .unwrap();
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
    let m =
        Manifest::parse(&std::fs::read_to_string(a.path().join("corpus.toml")).unwrap()).unwrap();
    assert_eq!(m.sessions.len(), 2);
    assert_eq!(PROTOTYPES.len(), 8);
}
