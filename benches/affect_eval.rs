//! Accuracy of the affect estimator on the synthetic corpus, leave-one-
//! group-out: the figures in `crates/gestus-core/src/affect/mod.rs` come from here.
//!
//! Usage: `cargo bench --bench affect_eval -- [contexts|caps|smoothing] [SESSIONS MINUTES GROUPS]`
//! (default `contexts 6 2 3`). Each row trains on all groups but one, tests
//! on that one, for every group, and prints MSE and Pearson per attribute
//! over the pooled held-out frames, the support vectors per attribute, the
//! training time and the prediction cost per frame.

use std::process::ExitCode;
use std::time::Instant;

use gestus_core::affect::metrics::{mse, pearson};
use gestus_core::affect::{AffectConfig, AffectModel, Context};
use gestus_core::prosody::ProsodyParams;
use gestus_train::corpus::synth::{write_corpus, SynthConfig};
use gestus_train::corpus::{Corpus, SessionData};

fn evaluate(sessions: &[SessionData], config: AffectConfig) -> Result<String, String> {
    let params = config.check().map_err(|e| e.to_string())?;
    let mut groups: Vec<&str> = sessions.iter().map(|s| s.group.as_str()).collect();
    groups.sort();
    groups.dedup();
    let (mut truth, mut estimate) = (vec![Vec::new(); 3], vec![Vec::new(); 3]);
    let (mut train_s, mut predict_s, mut frames, mut svs) = (0.0, 0.0, 0usize, 0usize);
    for held_out in &groups {
        let train: Vec<SessionData> = sessions
            .iter()
            .filter(|s| s.group != *held_out)
            .cloned()
            .collect();
        let started = Instant::now();
        let model = AffectModel::train(&train, &params, 1).map_err(|e| e.to_string())?;
        train_s += started.elapsed().as_secs_f64();
        svs += model
            .svrs()
            .iter()
            .map(|m| m.support_vector_count())
            .sum::<usize>();
        for s in sessions.iter().filter(|s| s.group == *held_out) {
            let started = Instant::now();
            let avd = model.predict(&s.prosody).map_err(|e| e.to_string())?;
            predict_s += started.elapsed().as_secs_f64();
            frames += s.frames();
            for d in 0..3 {
                truth[d].extend(s.affect.column(d).iter().copied());
                estimate[d].extend(avd.column(d).iter().copied());
            }
        }
    }
    let scores: Vec<String> = (0..3)
        .map(|d| {
            format!(
                "{:.3} {:+.2}",
                mse(&estimate[d], &truth[d]),
                pearson(&estimate[d], &truth[d])
            )
        })
        .collect();
    Ok(format!(
        "{}  SV/attr {:>5}  train {:>6.1} s  predict {:>6.1} µs/frame",
        scores.join("   "),
        svs / (3 * groups.len()),
        train_s / groups.len() as f64,
        predict_s * 1e6 / frames as f64
    ))
}

fn run(args: &[String]) -> Result<(), String> {
    let table = args.first().map(String::as_str).unwrap_or("contexts");
    let number = |i: usize, default: f64| {
        args.get(i)
            .map(|s| s.parse::<f64>().map_err(|e| format!("{s}: {e}")))
            .unwrap_or(Ok(default))
    };
    let synth = SynthConfig {
        sessions: number(1, 6.0)? as usize,
        minutes_per_session: number(2, 2.0)?,
        groups: number(3, 3.0)? as usize,
        ..SynthConfig::default()
    };
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    write_corpus(dir.path(), &synth.check().map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())?;
    let sessions = Corpus::open(dir.path())
        .and_then(|c| c.load(&ProsodyParams::default()))
        .map_err(|e| e.to_string())?;
    println!(
        "{:<34} {:<12} {:<12} {:<12}",
        table, "A mse r", "V mse r", "D mse r"
    );
    let base = AffectConfig::default();
    let rows: Vec<(String, AffectConfig)> = match table {
        "contexts" => [
            Context::Frame,
            Context::CausalMean { frames: 40 },
            Context::CausalMean { frames: 200 },
            Context::CausalStats { frames: 40 },
            Context::CausalStats { frames: 200 },
            Context::CausalStats { frames: 400 },
        ]
        .into_iter()
        .map(|context| {
            (
                format!("{context:?}"),
                AffectConfig {
                    context,
                    ..base.clone()
                },
            )
        })
        .collect(),
        "caps" => [Some(500), Some(1000), Some(2000), Some(4000), None]
            .into_iter()
            .map(|cap| {
                (
                    format!("cap {cap:?}"),
                    AffectConfig {
                        max_training_frames: cap,
                        ..base.clone()
                    },
                )
            })
            .collect(),
        "smoothing" => [0.0, 0.5, 1.0, 2.0, 4.0]
            .into_iter()
            .map(|tau| {
                (
                    format!("tau {tau} s"),
                    AffectConfig {
                        smoothing_time_constant_s: tau,
                        ..base.clone()
                    },
                )
            })
            .collect(),
        other => {
            return Err(format!(
                "unknown table {other}: contexts, caps or smoothing"
            ))
        }
    };
    for (name, config) in rows {
        println!("{name:<34} {}", evaluate(&sessions, config)?);
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("affect_eval: {e}");
            ExitCode::FAILURE
        }
    }
}
