use super::*;
use crate::affect::AffectEstimator;
use crate::hsmm::gmm::tests::{
    assert_close_log, assert_same, random_full_mixture, standard_normal, ReferenceConditional,
    ReferenceGmm,
};
use crate::hsmm::gmm::{Gmm, Mixture};
use crate::hsmm::{AffectSource, Structure, JOINT_DIMS, PROSODY_IN_JOINT};
use crate::prosody::{ProsodyExtractor, ProsodyFrame};
use crate::segment::GestureSegment;
use ndarray::Array2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// M classes whose prosody and affect means differ, with prosody
/// correlated with affect within each class.
fn planted_frames(classes: usize, frames: usize, seed: u64) -> Vec<ClassFrames> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..classes)
        .map(|i| {
            let centre = 3.0 * i as f32;
            let mut out = ClassFrames::default();
            for _ in 0..frames {
                let a: [f32; 3] = std::array::from_fn(|j| {
                    0.2 * i as f32 * (j as f32 - 1.0) + 0.3 * standard_normal(&mut rng) as f32
                });
                let p: [f32; 6] = std::array::from_fn(|j| {
                    centre + a[j % 3] * 2.0 + standard_normal(&mut rng) as f32
                });
                out.prosody.push(p);
                out.affect.push(a);
            }
            out
        })
        .collect()
}

/// `seconds` of a 16 kHz speech-like signal: phrases of 2.4 s separated by
/// 0.6 s pauses, four syllables a second, a harmonic voice whose F0 glides
/// between 100 and 200 Hz.
fn voiced_phrases(seconds: f64) -> Vec<f32> {
    use std::f64::consts::PI;
    const RATE_HZ: f64 = 16_000.0;
    (0..(seconds * RATE_HZ) as usize)
        .map(|n| {
            let t = n as f64 / RATE_HZ;
            if t % 3.0 >= 2.4 {
                return 0.0;
            }
            // F0 = 150 + 50 sin(2π 0.3 t) Hz, integrated into the phase.
            let phase = 2.0 * PI * 150.0 * t - 50.0 / 0.3 * (2.0 * PI * 0.3 * t).cos();
            let envelope = (PI * (t * 4.0).fract()).sin().powi(2);
            let voice: f64 = (1..=8).map(|k| (k as f64 * phase).sin() / k as f64).sum();
            (0.2 * envelope * voice) as f32
        })
        .collect()
}

/// One class's density, one component at a time.
enum Reference {
    Mixture(ReferenceGmm),
    Conditional(ReferenceConditional),
}

#[test]
fn default_model_log_likelihoods_equal_the_reference_bit_for_bit() {
    let model = crate::model::Model::default_model().unwrap();
    // Real inputs: a speech-like signal through the model's own prosody
    // extractor and affect SVRs, then the same frames pushed far out.
    let speech = voiced_phrases(12.0);
    let mut extractor = ProsodyExtractor::new(model.prosody_params().unwrap());
    let mut estimator = AffectEstimator::new(model.affect.clone()).unwrap();
    let mut frames = Vec::new();
    let mut push = |f: &ProsodyFrame| frames.push((f.features, estimator.process(f).unwrap()));
    extractor.process(&speech, &mut push);
    extractor.finish(&mut push);
    assert!(frames.len() > 400, "{} frames", frames.len());
    let far: Vec<_> = frames
        .iter()
        .step_by(10)
        .flat_map(|(p, a)| [1e3f32, 1e6].map(|s| (p.map(|v| v * s + s), a.map(|v| v * s - s))))
        .collect();
    frames.extend(far);
    let target: Vec<usize> = PROSODY_IN_JOINT.collect();
    assert_eq!(model.structures(), Structure::ALL);
    for structure in model.structures() {
        let emission = model.emission_model(structure).unwrap();
        let classes = emission.parameters().classes;
        let mut out = vec![0.0; classes.len()];
        let references: Vec<Reference> = classes
            .iter()
            .map(|mixture| match structure {
                Structure::ProsodyGivenAffect { given, .. } => Reference::Conditional(
                    ReferenceConditional::new(mixture, &given.indices(), &target),
                ),
                _ => Reference::Mixture(ReferenceGmm::new(mixture)),
            })
            .collect();
        for (p, a) in &frames {
            emission.log_likelihoods(p, a, &mut out);
            let x: [f64; JOINT_DIMS] =
                std::array::from_fn(|j| f64::from(if j < 3 { a[j] } else { p[j - 3] }));
            for (i, (value, reference)) in out.iter().zip(&references).enumerate() {
                let expected = match reference {
                    Reference::Conditional(r) => r.log_density(&x),
                    Reference::Mixture(r) => r.log_density(structure.features(&x)),
                };
                assert_same(*value, expected, &format!("`{structure}` class {i}"));
            }
        }
    }
}

#[test]
fn structure_names_round_trip() {
    let names: Vec<String> = Structure::ALL.iter().map(|s| s.to_string()).collect();
    assert_eq!(
        names,
        [
            "p", "a", "ap", "p|a", "p|ahat", "p|A", "p|Ahat", "p|V", "p|Vhat", "p|D", "p|Dhat",
            "p|AV", "p|AVhat", "p|AD", "p|ADhat", "p|VD", "p|VDhat"
        ]
    );
    for s in Structure::ALL {
        assert_eq!(s.to_string().parse::<Structure>().unwrap(), s);
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(json, format!("\"{s}\""));
        assert_eq!(serde_json::from_str::<Structure>(&json).unwrap(), s);
    }
    assert_eq!(
        "p|AVD".parse::<Structure>().unwrap(),
        Structure::PROSODY_GIVEN_AFFECT
    );
    assert_eq!(
        "p|â".parse::<Structure>().unwrap(),
        Structure::PROSODY_GIVEN_ESTIMATED_AFFECT
    );
    for bad in [
        "", "P", "pa", "p|", "p|hat", "p|VA", "p|AA", "p|X", "p|ahatt", "a|p",
    ] {
        assert!(
            matches!(
                bad.parse::<Structure>(),
                Err(EmissionError::UnknownStructure(_))
            ),
            "{bad}"
        );
    }
    assert_eq!(Structure::Prosody.affect_source(), None);
    assert_eq!(
        "p|VDhat".parse::<Structure>().unwrap().affect_source(),
        Some(AffectSource::Estimated)
    );
}

#[test]
fn frames_are_gathered_by_class() {
    let prosody = Array2::from_shape_fn((10, 6), |(t, j)| (t * 10 + j) as f32);
    let affect = Array2::from_shape_fn((10, 3), |(t, j)| -((t * 10 + j) as f32));
    let segments = [
        GestureSegment {
            session: 0,
            start_frame: 0,
            end_frame: 4,
            class: 1,
        },
        GestureSegment {
            session: 0,
            start_frame: 4,
            end_frame: 7,
            class: 0,
        },
        GestureSegment {
            session: 0,
            start_frame: 7,
            end_frame: 10,
            class: 1,
        },
    ];
    let frames = frames_by_class(&segments, &[prosody.view()], &[affect.view()], 3).unwrap();
    assert_eq!(
        frames.iter().map(ClassFrames::len).collect::<Vec<_>>(),
        [3, 7, 0]
    );
    assert_eq!(frames[0].prosody[0], [40.0, 41.0, 42.0, 43.0, 44.0, 45.0]);
    assert_eq!(frames[1].affect[4], [-70.0, -71.0, -72.0]);
    let past_end = [GestureSegment {
        session: 0,
        start_frame: 8,
        end_frame: 11,
        class: 0,
    }];
    assert!(frames_by_class(&past_end, &[prosody.view()], &[affect.view()], 3).is_err());
    assert!(frames_by_class(&segments, &[prosody.view()], &[affect.view()], 1).is_err());
    assert!(frames_by_class(&segments, &[affect.view()], &[affect.view()], 3).is_err());
}

#[test]
fn fitted_prosody_model_prefers_the_true_class() {
    let frames = planted_frames(4, 300, 1);
    for structure in [Structure::Prosody, Structure::Joint] {
        let fit = EmissionModel::fit(structure, &frames, 2, 7).unwrap();
        assert!(fit.classes.iter().all(|c| !c.fallback));
        let mut out = [0.0; 4];
        let mut correct = 0;
        for (i, class) in frames.iter().enumerate() {
            for (p, a) in class.prosody.iter().zip(&class.affect).take(100) {
                fit.model.log_likelihoods(p, a, &mut out);
                let best = (0..4).max_by(|&x, &y| out[x].total_cmp(&out[y])).unwrap();
                correct += usize::from(best == i);
            }
        }
        assert!(correct > 380, "{structure}: {correct} of 400");
    }
}

#[test]
fn conditional_emissions_are_joint_over_affect_marginal() {
    let frames = planted_frames(3, 400, 2);
    let joint = EmissionModel::fit(Structure::Joint, &frames, 3, 1)
        .unwrap()
        .model;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for structure in Structure::ALL
        .into_iter()
        .filter(|s| s.uses_joint() && *s != Structure::Joint)
    {
        let Structure::ProsodyGivenAffect { given, .. } = structure else {
            unreachable!()
        };
        let model = joint.derive(structure).unwrap();
        let given = given.indices();
        let both: Vec<usize> = given.iter().copied().chain(PROSODY_IN_JOINT).collect();
        let mut out = [0.0; 3];
        for _ in 0..20 {
            let p: [f32; 6] = std::array::from_fn(|_| 4.0 * standard_normal(&mut rng) as f32);
            let a: [f32; 3] = std::array::from_fn(|_| rng.random::<f32>() * 2.0 - 1.0);
            model.log_likelihoods(&p, &a, &mut out);
            let x: Vec<f64> = a.iter().chain(&p).map(|&v| f64::from(v)).collect();
            for (i, mixture) in joint.parameters().classes.iter().enumerate() {
                let joint_density = Gmm::new(mixture.select(&both).unwrap()).unwrap();
                let affect_density = Gmm::new(mixture.select(&given).unwrap()).unwrap();
                let xb: Vec<f64> = both.iter().map(|&j| x[j]).collect();
                let xg: Vec<f64> = given.iter().map(|&j| x[j]).collect();
                let expected = joint_density.log_density(&xb) - affect_density.log_density(&xg);
                assert_close_log(out[i], expected);
            }
        }
    }
    // p|a and p|ahat are one model; fitting p|a directly gives it too.
    let direct = EmissionModel::fit(Structure::PROSODY_GIVEN_AFFECT, &frames, 3, 1)
        .unwrap()
        .model;
    assert_eq!(direct.parameters().classes, joint.parameters().classes);
    assert!(Structure::PAPER[..2]
        .iter()
        .all(|&s| joint.derive(s).is_err()));
}

#[test]
fn fit_is_deterministic_on_any_thread_count() {
    let frames = planted_frames(5, 200, 3);
    let fit = || {
        EmissionModel::fit(Structure::Joint, &frames, 3, 42)
            .unwrap()
            .model
    };
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(fit);
    assert_eq!(fit(), single);
}

#[test]
fn tiny_classes_fall_back_to_the_broad_model() {
    let mut frames = planted_frames(3, 200, 4);
    frames[1] = ClassFrames::default();
    frames[2].prosody.truncate(5);
    frames[2].affect.truncate(5);
    let fit = EmissionModel::fit(Structure::PROSODY_GIVEN_AFFECT, &frames, 4, 0).unwrap();
    let fallback: Vec<bool> = fit.classes.iter().map(|c| c.fallback).collect();
    assert_eq!(fallback, [false, true, true]);
    let classes = fit.model.parameters().classes;
    assert_eq!(classes[1], classes[2]);
    assert_eq!(classes[1].components(), 1);
    let mut out = [0.0; 3];
    fit.model.log_likelihoods(&[0.0; 6], &[0.0; 3], &mut out);
    assert!(out.iter().all(|v| v.is_finite()));
    let empty = vec![ClassFrames::default(); 2];
    assert!(EmissionModel::fit(Structure::Prosody, &empty, 2, 0).is_err());
    let mut nan = planted_frames(2, 50, 4);
    nan[1].affect[3][2] = f32::NAN;
    let error = EmissionModel::fit(Structure::Joint, &nan, 2, 0).unwrap_err();
    assert!(error.to_string().contains("class 1, frame 3"), "{error}");
}

#[test]
fn far_inputs_give_finite_log_likelihoods() {
    let frames = planted_frames(2, 200, 5);
    let joint = EmissionModel::fit(Structure::Joint, &frames, 2, 0)
        .unwrap()
        .model;
    for structure in Structure::ALL {
        let model = if structure.uses_joint() {
            joint.derive(structure).unwrap()
        } else {
            EmissionModel::fit(structure, &frames, 2, 0).unwrap().model
        };
        let mut out = [0.0; 2];
        model.log_likelihoods(&[1e6; 6], &[-1e6; 3], &mut out);
        assert!(out.iter().all(|v| v.is_finite()), "{structure}: {out:?}");
    }
}

#[test]
fn parameters_validate_and_round_trip() {
    let frames = planted_frames(2, 200, 6);
    let model = EmissionModel::fit(Structure::PROSODY_GIVEN_ESTIMATED_AFFECT, &frames, 2, 0)
        .unwrap()
        .model;
    let json = serde_json::to_string(&model).unwrap();
    assert!(json.contains("\"structure\":\"p|ahat\""));
    let back: EmissionModel = serde_json::from_str(&json).unwrap();
    assert_eq!(back, model);
    let good = model.parameters();
    good.validate().unwrap();

    let mut wrong_structure = good.clone();
    wrong_structure.structure = Structure::Prosody;
    assert!(matches!(
        wrong_structure.validate(),
        Err(EmissionError::Invalid(_))
    ));
    let mut no_classes = good.clone();
    no_classes.classes.clear();
    assert!(no_classes.validate().is_err());
    let mut corrupt = good.clone();
    corrupt.classes[1].weights[0] += 0.1;
    assert!(matches!(
        corrupt.validate(),
        Err(EmissionError::Class { class: 1, .. })
    ));
    let mut not_pd = good.clone();
    not_pd.classes[0].covariances[..81]
        .iter_mut()
        .for_each(|v| *v = 1.0);
    assert!(not_pd.validate().is_err());

    let mut value: serde_json::Value = serde_json::from_str(&json).unwrap();
    value["classes"][0]["dims"] = serde_json::json!(6);
    assert!(serde_json::from_value::<EmissionModel>(value).is_err());
    assert!(
        serde_json::from_str::<EmissionModel>("{\"structure\":\"p|Q\",\"classes\":[]}").is_err()
    );
}

#[test]
fn random_joint_mixtures_give_exact_subset_conditionals() {
    // Independent of any fit: hand-made joint mixtures with strong
    // affect–prosody correlations.
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let classes: Vec<Mixture> = (0..3)
        .map(|_| random_full_mixture(9, 4, &mut rng))
        .collect();
    let joint = EmissionModel::from_parameters(EmissionParameters {
        structure: Structure::Joint,
        classes: classes.clone(),
        relative_affect: false,
    })
    .unwrap();
    let model = joint.derive("p|AD".parse().unwrap()).unwrap();
    let mut out = [0.0; 3];
    let p = [0.5, -1.0, 2.0, 0.0, 0.3, -0.7];
    let a = [0.2, 0.9, -0.4];
    model.log_likelihoods(&p, &a, &mut out);
    for (i, mixture) in classes.iter().enumerate() {
        let both = [0, 2, 3, 4, 5, 6, 7, 8];
        let xb: Vec<f64> = [a[0], a[2]]
            .iter()
            .chain(&p)
            .map(|&v| f64::from(v))
            .collect();
        let expected = Gmm::new(mixture.select(&both).unwrap())
            .unwrap()
            .log_density(&xb)
            - Gmm::new(mixture.select(&[0, 2]).unwrap())
                .unwrap()
                .log_density(&[f64::from(a[0]), f64::from(a[2])]);
        assert_close_log(out[i], expected);
    }
}

#[test]
fn relative_affect_survives_the_file_and_derivation_and_only_joints_take_it() {
    let frames = planted_frames(2, 200, 5);
    let mut joint = EmissionModel::fit(Structure::Joint, &frames, 2, 1)
        .unwrap()
        .model
        .parameters();
    let json = serde_json::to_string(&joint).unwrap();
    assert!(!json.contains("relative_affect"), "written only when true");
    joint.relative_affect = true;
    let model = EmissionModel::from_parameters(joint.clone()).unwrap();
    assert!(model.relative_affect());
    let back: EmissionModel =
        serde_json::from_str(&serde_json::to_string(&model).unwrap()).unwrap();
    assert!(back.relative_affect());
    assert!(model
        .derive(Structure::PROSODY_GIVEN_AFFECT)
        .unwrap()
        .relative_affect());
    let mut p = EmissionModel::fit(Structure::Prosody, &frames, 2, 1)
        .unwrap()
        .model
        .parameters();
    p.relative_affect = true;
    let err = EmissionModel::from_parameters(p).unwrap_err().to_string();
    assert!(
        err.contains("`p`") && err.contains("relative affect"),
        "{err}"
    );
}
