//! `gestus eval` and the evaluation library on synthetic corpora: the
//! planted truth of the paper's Tables 1–2, the files the command writes,
//! and its errors.

use crate::common::gestus;
use gestus_core::hsmm::Structure;
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::corpus::Corpus;
use gestus_train::eval::calibrate::WEIGHT_GRID;
use gestus_train::eval::{evaluate, EvalConfig};
use gestus_train::train::TrainConfig;

fn corpus(dir: &std::path::Path, config: SynthConfig) -> Corpus {
    write_corpus(dir, &config.check().unwrap()).unwrap();
    Corpus::open(dir).unwrap()
}

/// The synthetic corpus plants prosody that depends on affect, and gesture
/// timing that prosody (a stressed syllable per stroke) carries and affect
/// alone does not. So, as in the paper's Tables 1–2: `p|a` beats `p` on the
/// duration KLD and on the gesture–prosody KLD at every Q, and `a` has the
/// worst duration KLD. The default corpus (8 sessions × 2 min, 4 speakers)
/// at `classes` gesture classes; the SVRs (which none of these structures
/// uses) train on fewer frames to keep the test quick.
///
/// What makes `p|a` win on durations is that its joint mixtures see the
/// annotated affect relative to its running mean, on the same reference as
/// the normalised prosody (`affect::reference`): with absolute affect it
/// tied `p` (M = 40) or lost (M = 8).
fn planted_truth_holds(classes: usize) {
    let dir = tempfile::tempdir().unwrap();
    let corpus = corpus(dir.path(), SynthConfig::default());
    let mut train = TrainConfig {
        classes,
        structures: vec![
            Structure::Prosody,
            Structure::Affect,
            Structure::PROSODY_GIVEN_AFFECT,
        ],
        ..TrainConfig::default()
    };
    train.affect.max_training_frames = Some(300);
    let config = EvalConfig {
        train,
        sweep_classes: Vec::new(),
        ..EvalConfig::default()
    };
    let report = evaluate(&corpus, &config).unwrap();
    let [p, a, pa] = [
        Structure::Prosody,
        Structure::Affect,
        Structure::PROSODY_GIVEN_AFFECT,
    ]
    .map(|s| report.scores(s).unwrap());
    for s in [p, a, pa] {
        println!(
            "M = {classes}, {}: D_KL^d {:.3} (std {:.3}), D_KL^gp {:?}",
            s.structure, s.duration.mean, s.duration.std, s.gesture_prosody
        );
    }
    assert_eq!(report.folds.len(), 4);
    assert_eq!(report.held_out_frames, 8 * 2 * 60 * 40);
    assert!(pa.duration.mean < p.duration.mean);
    assert!(a.duration.mean > p.duration.mean && a.duration.mean > pa.duration.mean);
    for (q, (level, kld)) in pa.gesture_prosody.iter().enumerate() {
        assert!(*kld < p.gesture_prosody[q].1, "Q = {level}");
    }
    // Neither gain is a resampling accident: significant against `p` at
    // the paper's 0.01 level, durations and every Q.
    let against_p: Vec<_> = pa
        .significance
        .iter()
        .filter(|s| s.baseline == Structure::Prosody)
        .collect();
    assert_eq!(against_p.len(), 1 + report.quantisation_levels.len());
    for sig in against_p {
        assert!(
            sig.test.mean_difference < 0.0 && sig.test.p_value < 0.01,
            "{sig:?}"
        );
    }
}

/// At the corpus's planted M = 8.
#[test]
fn the_conditional_structure_beats_prosody_and_affect_is_worst_on_duration() {
    planted_truth_holds(8);
}

/// At the paper's and the default model's M = 40, where each class has a
/// few dozen gestures.
#[test]
fn the_planted_truth_holds_at_the_default_forty_classes() {
    planted_truth_holds(40);
}

#[test]
fn the_command_writes_tables_and_plots_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let corpus_dir = dir.path().join("corpus");
    corpus(
        &corpus_dir,
        SynthConfig {
            seed: 5,
            sessions: 4,
            minutes_per_session: 0.5,
            groups: 2,
            classes: 4,
        },
    );
    let out = dir.path().join("out");
    let c = corpus_dir.to_str().unwrap();
    let o = out.to_str().unwrap();
    let (code, stdout, stderr) = gestus(&[
        "eval",
        c,
        "--out",
        o,
        "--classes",
        "4",
        "--sweep",
        "3,4",
        "--structures",
        "p,a,p|a,p|Ahat",
        "--resamples",
        "10",
    ]);
    assert_eq!(code, 0, "{stderr}");
    for title in [
        "Table 1",
        "Table 2",
        "Table 4",
        "Fig. 4",
        "Affect estimation",
        "Decoded durations: eq. (2) against the calibrated emission weight",
        "Arm motion of the held-out sessions",
    ] {
        assert!(stdout.contains(title), "no {title} in\n{stdout}");
    }
    assert!(
        !stdout.contains("Table 3"),
        "no annotated subset was asked for"
    );
    for file in [
        "report.md",
        "table1_duration_kld.csv",
        "table2_gesture_prosody_kld.csv",
        "table4_estimated_subsets.csv",
        "significance.csv",
        "affect_estimation.csv",
        "fig4_cca.csv",
        "animator_proxies.csv",
        "duration_calibration.csv",
        "motion.csv",
        "fig4_cca.svg",
        "durations.svg",
        "gesture_prosody.svg",
    ] {
        let text = std::fs::read_to_string(out.join(file)).unwrap_or_default();
        assert!(!text.is_empty(), "{file} missing or empty");
        if file.ends_with(".svg") {
            assert!(text.contains("<svg") && text.contains("<text"), "{file}");
        }
    }
    let table1 = std::fs::read_to_string(out.join("table1_duration_kld.csv")).unwrap();
    assert!(table1.starts_with(",p,a,p|a\n"), "{table1}");
    assert_eq!(table1.lines().count(), 7);
    // The motion figures: ten rows, the original's and each structure's,
    // all finite and the speeds positive (the corpus's arms move).
    let motion = std::fs::read_to_string(out.join("motion.csv")).unwrap();
    let mut lines = motion.lines();
    assert_eq!(
        lines.next(),
        Some("figure,original,p,a,p|a,p|Ahat"),
        "{motion}"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 10, "{motion}");
    for row in rows {
        let original: f64 = row.split(',').nth(1).unwrap().parse().unwrap();
        assert!(original > 0.0, "{row}");
    }
    // Eq. (2) beside the calibrated weight for the paper's structures asked
    // for (`p|Ahat` is a subset, served with `p|ahat`'s weight): each of the
    // two folds' weight chosen on the other fold.
    let calibration = std::fs::read_to_string(out.join("duration_calibration.csv")).unwrap();
    let rows: Vec<Vec<&str>> = calibration
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let names: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(names, ["p", "a", "p|a"], "{calibration}");
    for r in &rows {
        let weights: Vec<&str> = r[5].split("; ").collect();
        assert_eq!(weights.len(), 2, "{calibration}");
        for w in weights {
            let w: f64 = w.rsplit(' ').next().unwrap().parse().unwrap();
            assert!(WEIGHT_GRID.contains(&w), "{calibration}");
        }
    }

    // Bad input: one line naming the problem, exit 1.
    let missing = dir.path().join("nowhere");
    let one_line = |args: &[&str], needle: &str| {
        let (code, _, stderr) = gestus(args);
        assert_eq!(code, 1, "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    };
    one_line(&["eval", missing.to_str().unwrap(), "--out", o], "nowhere");
    one_line(
        &[
            "eval", c, "--out", o, "--folds", "nobody", "--sweep", "none",
        ],
        "no group `nobody`",
    );
    one_line(&["eval", c, "--out", o, "--sweep", "ten"], "--sweep");
    let config = dir.path().join("fast.toml");
    std::fs::write(&config, "[prosody]\nnormaliser_time_constant_s = 0.1\n").unwrap();
    one_line(
        &["eval", c, "--out", o, "--config", config.to_str().unwrap()],
        "normaliser_time_constant_s",
    );
    one_line(
        &["eval", c, "--out", o, "--config", missing.to_str().unwrap()],
        "nowhere",
    );
    let single = dir.path().join("single");
    corpus(
        &single,
        SynthConfig {
            seed: 5,
            sessions: 2,
            minutes_per_session: 0.3,
            groups: 1,
            classes: 4,
        },
    );
    one_line(
        &["eval", single.to_str().unwrap(), "--out", o],
        "at least 2 groups",
    );
}
