//! Training end to end on a small synthetic corpus: every part of the model
//! is there, consistent, and valid.

use gestus_core::hsmm::emission::EmissionModel;
use gestus_core::hsmm::Hsmm;
use gestus_core::hsmm::Structure;
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::corpus::Corpus;
use gestus_train::train::{train, HatAffect, TrainConfig};
use ndarray::{Array1, Array2};

#[test]
fn a_small_corpus_trains_a_complete_model() {
    let dir = tempfile::tempdir().unwrap();
    let params = SynthConfig {
        seed: 2,
        sessions: 4,
        minutes_per_session: 1.0,
        groups: 2,
        classes: 6,
    }
    .check()
    .unwrap();
    write_corpus(dir.path(), &params).unwrap();
    let corpus = Corpus::open(dir.path()).unwrap();
    let config = TrainConfig {
        classes: 6,
        mixtures: 2,
        ..TrainConfig::default()
    };
    let (model, report) = train(&corpus, &config).unwrap();
    assert_eq!(report.sessions, 4);
    let m = 6;
    // Π, A, D: valid probabilities (Hsmm::new checks sums and the diagonal).
    let initial = Array1::from(model.hsmm.initial.clone());
    let to2 = |rows: &Vec<Vec<f64>>| {
        Array2::from_shape_vec((rows.len(), rows[0].len()), rows.concat()).unwrap()
    };
    let hsmm = Hsmm::new(
        initial.view(),
        to2(&model.hsmm.transition).view(),
        to2(&model.hsmm.duration).view(),
    )
    .unwrap();
    assert_eq!(hsmm.states(), m);
    assert_eq!(hsmm.max_duration_frames(), 200);
    // The trained structures: p, a, ap and (trained on estimated affect,
    // the default) p|ahat; p|a and the subsets derive from ap.
    let names: Vec<String> = model
        .emissions
        .iter()
        .map(|e| e.structure.to_string())
        .collect();
    assert_eq!(names, ["p", "a", "ap", "p|ahat"]);
    let ap = EmissionModel::from_parameters(model.emissions[2].clone()).unwrap();
    for s in ["p|a", "p|ahat", "p|AV"] {
        let derived = ap.derive(s.parse::<Structure>().unwrap()).unwrap();
        let mut out = vec![0.0; m];
        derived.log_likelihoods(&[0.0; 6], &[0.1, 0.0, -0.1], &mut out);
        assert!(out.iter().all(|v| v.is_finite()), "{s}: {out:?}");
    }
    // The pool tiles the corpus: one segment per gesture, every frame.
    assert_eq!(model.pool.len(), report.gestures);
    let pooled: usize = model.pool.iter().map(|p| p.duration_frames()).sum();
    assert_eq!(pooled, report.frames);
    let bones = model.skeleton.arm_bones.len();
    assert!(bones >= 4);
    for p in &model.pool {
        assert!(p.class < m);
        for frame in &p.rotations {
            assert_eq!(frame.len(), bones);
            for q in frame {
                let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
                assert!((n - 1.0).abs() < 1e-4);
            }
        }
        assert!(p.mean_affect.iter().all(|a| (-1.0..=1.0).contains(a)));
    }
    assert_eq!(model.skeleton.units, "cm");
    assert_eq!(model.skeleton.up_axis, "y");
    model.affect.validate().unwrap();
}

/// `HatAffect::Estimated`: the `p|…hat` structures get a joint mixture of
/// their own (stored as `p|ahat`, trained on cross-fitted SVR estimates),
/// and every `p|…hat` subset derives from it, not from `ap`.
#[test]
fn estimated_affect_training_stores_its_own_joint_for_the_hat_structures() {
    let dir = tempfile::tempdir().unwrap();
    let params = SynthConfig {
        seed: 4,
        sessions: 4,
        minutes_per_session: 0.5,
        groups: 2,
        classes: 4,
    }
    .check()
    .unwrap();
    write_corpus(dir.path(), &params).unwrap();
    let corpus = Corpus::open(dir.path()).unwrap();
    let mut config = TrainConfig {
        classes: 4,
        mixtures: 2,
        structures: vec![
            Structure::Joint,
            Structure::PROSODY_GIVEN_AFFECT,
            Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
            "p|Dhat".parse().unwrap(),
        ],
        hat_affect: HatAffect::Estimated,
        ..TrainConfig::default()
    };
    config.affect.max_training_frames = Some(300);
    let (model, _) = train(&corpus, &config).unwrap();
    let stored: Vec<String> = model
        .emissions
        .iter()
        .map(|e| e.structure.to_string())
        .collect();
    assert_eq!(stored, ["ap", "p|ahat"]);
    let joint = |s: &str| {
        model
            .emission_model(s.parse().unwrap())
            .unwrap()
            .parameters()
            .classes
    };
    assert_eq!(joint("p|Dhat"), joint("p|ahat"));
    assert_eq!(joint("p|D"), joint("ap"));
    assert_ne!(joint("p|ahat"), joint("ap"));
}
