//! The affect estimator end to end: trained on a synthetic corpus whose
//! voice follows planted affect, tested on a held-out group; streaming equals
//! batch; the model survives serde and `validate` catches corruption; bad
//! input is refused with an error, never a panic.

use gestus_core::affect::metrics::{mse, pearson};
use gestus_core::affect::{
    AffectConfig, AffectError, AffectEstimator, AffectModel, Context, ATTRIBUTES,
};
use gestus_core::prosody::{ProsodyFrame, ProsodyParams};
use gestus_core::rng::SeededRng;
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::corpus::{Corpus, SessionData};
use ndarray::Array2;

/// A session of random features whose first feature's slow level is the
/// activation (fast to build; no audio).
fn fake_session(id: &str, frames: usize, seed: u64) -> SessionData {
    let mut rng = SeededRng::new(seed);
    let mut affect = Array2::zeros((frames, 3));
    let prosody = (0..frames)
        .map(|k| {
            let a = (k as f64 / 300.0).sin() * 0.8;
            affect[[k, 0]] = a as f32;
            affect[[k, 1]] = (0.5 * a) as f32;
            affect[[k, 2]] = -a as f32;
            let mut features = [0f32; 6];
            for (c, f) in features.iter_mut().enumerate() {
                *f = (rng.normal() + if c == 0 { 2.0 * a } else { 0.0 }) as f32;
            }
            ProsodyFrame {
                index: k as u64,
                features,
                ..ProsodyFrame::default()
            }
        })
        .collect();
    SessionData {
        id: id.into(),
        group: "g".into(),
        gesture: Array2::zeros((frames, 24)),
        prosody,
        affect,
        labels: None,
        f0_hz: None,
    }
}

fn small_params() -> gestus_core::affect::AffectParams {
    AffectConfig {
        max_training_frames: Some(400),
        context: Context::CausalStats { frames: 40 },
        ..AffectConfig::default()
    }
    .check()
    .unwrap()
}

#[test]
fn activation_is_recovered_on_a_held_out_group_of_the_synthetic_corpus() {
    let dir = tempfile::tempdir().unwrap();
    let synth = SynthConfig {
        seed: 1,
        sessions: 6,
        minutes_per_session: 2.0,
        groups: 3,
        ..SynthConfig::default()
    };
    write_corpus(dir.path(), &synth.check().unwrap()).unwrap();
    let sessions = Corpus::open(dir.path())
        .and_then(|c| c.load(&ProsodyParams::default()))
        .unwrap_or_else(|e| panic!("{e}"));
    let held_out = "speaker3";
    let train: Vec<SessionData> = sessions
        .iter()
        .filter(|s| s.group != held_out)
        .cloned()
        .collect();
    let test: Vec<&SessionData> = sessions.iter().filter(|s| s.group == held_out).collect();
    assert!(train.len() == 4 && test.len() == 2);
    let params = AffectConfig::default().check().unwrap();
    let model = gestus_train::train::affect::train(&train, &params, 1).unwrap();
    let (mut truth, mut estimate) = (vec![Vec::new(); 3], vec![Vec::new(); 3]);
    for s in test {
        let avd = model.predict(&s.prosody).unwrap();
        assert!(avd.iter().all(|v| (-1.0..=1.0).contains(v)));
        for d in 0..3 {
            truth[d].extend(s.affect.column(d).iter().copied());
            estimate[d].extend(avd.column(d).iter().copied());
        }
    }
    let r: Vec<f64> = (0..3).map(|d| pearson(&estimate[d], &truth[d])).collect();
    for d in 0..3 {
        println!(
            "{}: MSE {:.3}, Pearson {:+.2}, {} support vectors",
            ATTRIBUTES[d],
            mse(&estimate[d], &truth[d]),
            r[d],
            model.svrs()[d].support_vector_count()
        );
    }
    assert!(r[0] >= 0.6, "activation Pearson {:.3} < 0.6", r[0]);
}

#[test]
fn streaming_equals_batch_and_training_is_deterministic() {
    let sessions = [fake_session("a", 1500, 1), fake_session("b", 1500, 2)];
    let params = small_params();
    let model = gestus_train::train::affect::train(&sessions, &params, 9).unwrap();
    assert_eq!(
        model,
        gestus_train::train::affect::train(&sessions, &params, 9).unwrap()
    );
    let probe = fake_session("c", 600, 3);
    let batch = model.predict(&probe.prosody).unwrap();
    let mut live = AffectEstimator::new(model.clone()).unwrap();
    for (k, frame) in probe.prosody.iter().enumerate() {
        let avd = live.process(frame).unwrap();
        assert_eq!(
            avd.as_slice(),
            batch.row(k).as_slice().unwrap(),
            "frame {k}"
        );
    }
    // After reset the stream starts over.
    live.reset();
    assert_eq!(
        live.process(&probe.prosody[0]).unwrap().as_slice(),
        batch.row(0).as_slice().unwrap()
    );
    // Window centre (39 / 2), the hold between SVR evaluations (3 / 2) and
    // the 0.5 s smoother (19.5 frames).
    assert!(
        (live.delay_frames() - 40.5).abs() < 0.01,
        "{}",
        live.delay_frames()
    );
    // The planted activation is learnt.
    let r = pearson(&batch.column(0).to_vec(), &probe.affect.column(0).to_vec());
    assert!(r > 0.8, "{r}");
}

#[test]
fn model_round_trips_through_json_and_validate_catches_corruption() {
    let sessions = [fake_session("a", 800, 1)];
    let model = gestus_train::train::affect::train(&sessions, &small_params(), 1).unwrap();
    let json = serde_json::to_string(&model).unwrap();
    let back: AffectModel = serde_json::from_str(&json).unwrap();
    assert!(back == model, "the JSON round trip changed the model");
    assert!(back.validate().is_ok());

    let mut bad = model.clone();
    bad.valence.dual_coef.push(1.0);
    assert!(matches!(
        bad.validate(),
        Err(AffectError::InvalidModel {
            what: "valence",
            ..
        })
    ));
    let mut bad = model.clone();
    bad.context = Context::CausalMean { frames: 40 };
    assert!(matches!(
        bad.validate(),
        Err(AffectError::InvalidModel { .. })
    ));
    let mut bad = model.clone();
    bad.dominance.bias = f64::INFINITY;
    assert!(AffectEstimator::new(bad).is_err());
    let mut bad = model;
    bad.smoothing_time_constant_s = f64::NAN;
    assert!(bad.validate().is_err());
}

#[test]
fn bad_input_is_refused_with_an_error() {
    let params = small_params();
    assert_eq!(
        gestus_train::train::affect::train(&[], &params, 1),
        Err(AffectError::EmptyTrainingSet)
    );
    assert_eq!(
        gestus_train::train::affect::train(&[fake_session("e", 0, 1)], &params, 1),
        Err(AffectError::EmptyTrainingSet)
    );
    let mut nan = fake_session("n", 100, 1);
    nan.prosody[7].features[2] = f32::NAN;
    let err = gestus_train::train::affect::train(&[nan], &params, 1).unwrap_err();
    assert!(
        matches!(
            err,
            AffectError::NonFinite {
                frame: 7,
                column: 2,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("session n"));
    let mut nan_affect = fake_session("m", 100, 1);
    nan_affect.affect[[3, 1]] = f32::NAN;
    assert!(matches!(
        gestus_train::train::affect::train(&[nan_affect], &params, 1),
        Err(AffectError::NonFinite { what: "affect", .. })
    ));
    let mut short = fake_session("s", 100, 1);
    short.affect = Array2::zeros((100, 2));
    assert!(matches!(
        gestus_train::train::affect::train(&[short], &params, 1),
        Err(AffectError::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    let mut short = fake_session("t", 100, 1);
    short.affect = Array2::zeros((90, 3));
    assert!(matches!(
        gestus_train::train::affect::train(&[short], &params, 1),
        Err(AffectError::DimensionMismatch { .. })
    ));
    for config in [
        AffectConfig {
            c: 0.0,
            ..AffectConfig::default()
        },
        AffectConfig {
            epsilon: f64::NAN,
            ..AffectConfig::default()
        },
        AffectConfig {
            gamma: Some(-1.0),
            ..AffectConfig::default()
        },
        AffectConfig {
            context: Context::CausalStats { frames: 0 },
            ..AffectConfig::default()
        },
        AffectConfig {
            max_training_frames: Some(0),
            ..AffectConfig::default()
        },
        AffectConfig {
            smoothing_time_constant_s: -1.0,
            ..AffectConfig::default()
        },
    ] {
        assert!(matches!(
            config.check(),
            Err(AffectError::InvalidParameter { .. })
        ));
    }
    // A NaN frame in a live stream is refused and changes nothing.
    let model =
        gestus_train::train::affect::train(&[fake_session("a", 400, 1)], &params, 1).unwrap();
    let mut live = AffectEstimator::new(model.clone()).unwrap();
    let mut frame = ProsodyFrame::default();
    frame.features[4] = f32::INFINITY;
    assert_eq!(
        live.process(&frame),
        Err(AffectError::NonFiniteInput {
            frame: 0,
            column: 4
        })
    );
    let good = ProsodyFrame::default();
    let mut fresh = AffectEstimator::new(model).unwrap();
    assert_eq!(live.process(&good), fresh.process(&good));
}
