//! The shipped default model loads with the current code, and the commands
//! built on models work end to end: `gestus train` writes a model that loads,
//! `gestus affect` estimates affect with the default model or a given one.

use crate::common::{gestus, SPEECH_WAV};

use gestus_core::hsmm::Structure;
use gestus_core::model::Model;
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::eval::calibrate::WEIGHT_GRID;

#[test]
fn the_shipped_default_model_loads() {
    let m = Model::default_model().unwrap();
    assert_eq!(m.classes(), 40);
    assert!(m.structures().len() >= 5);
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/models/default.gmodel");
    assert_eq!(Model::load(file).unwrap(), m);
    // Trained by the current trainer: the joint mixtures learnt annotated
    // affect relative to its running mean, `p|ahat`'s the estimate as is.
    for e in &m.emissions {
        let relative =
            e.structure == Structure::Joint || e.structure == Structure::PROSODY_GIVEN_AFFECT;
        assert_eq!(e.relative_affect, relative, "{}", e.structure);
    }
}

#[test]
fn train_writes_a_model_that_affect_uses() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = dir.path().join("corpus");
    let params = SynthConfig {
        seed: 4,
        sessions: 2,
        minutes_per_session: 0.5,
        groups: 2,
        classes: 4,
    }
    .check()
    .unwrap();
    write_corpus(&corpus, &params).unwrap();
    let model = dir.path().join("m.gmodel");
    let config = dir.path().join("slow.toml");
    std::fs::write(&config, "[prosody]\nnormaliser_time_constant_s = 30.0\n").unwrap();
    let (code, _, stderr) = gestus(&[
        "train",
        corpus.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--classes",
        "4",
        "--mixtures",
        "2",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("peak memory"), "{stderr}");
    let loaded = Model::load(&model).unwrap();
    assert_eq!(loaded.classes(), 4);
    // Two groups: each trained structure's emission weight is calibrated
    // on the held-out one, stored, said on stderr and shown by inspect.
    assert!(
        stderr.contains("emission weights (calibrated on each of the 2 groups held out)"),
        "{stderr}"
    );
    let stored: Vec<String> = loaded
        .emission_weights
        .iter()
        .map(|w| w.structure.to_string())
        .collect();
    assert_eq!(stored, ["p", "a", "ap", "p|a", "p|ahat"]);
    for w in &loaded.emission_weights {
        assert!(WEIGHT_GRID.contains(&w.weight), "{w:?}");
    }
    let (code, summary, stderr) = gestus(&["model", "inspect", model.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    let line = summary
        .lines()
        .find(|l| l.starts_with("emission weights: "))
        .unwrap_or_else(|| panic!("no weights in\n{summary}"));
    let first = &loaded.emission_weights[0];
    assert!(
        line.contains(&format!("{} {}", first.structure, first.weight)),
        "{line}"
    );
    // The configuration's [prosody] table is what the model extracts with.
    assert_eq!(loaded.prosody.normaliser_time_constant_s, 30.0);

    let wav = corpus.join("s01.wav");
    for args in [
        vec!["affect", wav.to_str().unwrap()],
        vec![
            "affect",
            wav.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
        ],
    ] {
        let (code, stdout, stderr) = gestus(&args);
        assert_eq!(code, 0, "{stderr}");
        let mut lines = stdout.lines();
        assert_eq!(lines.next(), Some("t,activation,valence,dominance"));
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 1200, "30 s at 40 fps");
        assert!(rows
            .iter()
            .all(|r| r[1..].iter().all(|v| (-1.0..=1.0).contains(v))));
    }
}

#[test]
fn model_commands_give_one_line_errors_on_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.gmodel");
    std::fs::write(&bad, b"not a model").unwrap();
    let wav = SPEECH_WAV;
    let typo = dir.path().join("typo.toml");
    std::fs::write(&typo, "[prosody]\nnormaliser_time_constant = 30.0\n").unwrap();
    for args in [
        vec!["affect", wav, "--model", bad.to_str().unwrap()],
        vec![
            "train",
            dir.path().to_str().unwrap(),
            "--out",
            bad.to_str().unwrap(),
            "--config",
            typo.to_str().unwrap(),
        ],
        vec![
            "train",
            dir.path().to_str().unwrap(),
            "--out",
            bad.to_str().unwrap(),
        ],
    ] {
        let (code, _, stderr) = gestus(&args);
        assert_eq!(code, 1, "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        if args.contains(&"--config") {
            assert!(stderr.contains("typo.toml"), "{stderr}");
        }
    }
}
