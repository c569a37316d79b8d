//! How much of a corpus's affect reaches the normalised prosody `f^p`, for
//! several time constants of the online normaliser: the measurements in
//! `crates/gestus-core/src/prosody/normalise.rs` come from here.
//!
//! Usage: `cargo bench --bench prosody_affect -- CORPUS [TAU_S …]`
//! (default time constants 10 30 60 120 3600 s; 3600 s outlasts any session,
//! so it is a cumulative mean from the session's start). The corpus needs
//! labels CSVs (`gestus corpus synth` writes them): the planted gesture
//! classes are the classes here, so the figures do not depend on clustering.
//! Pitch is tracked once; each time constant re-normalises the tracked
//! frames with [`Normaliser`], exactly as the extractor does.
//!
//! Per time constant it prints two rows, the affect as annotated and
//! relative to its running mean over the same window
//! ([`gestus_core::affect::reference`], "rel"); the last row ("speaker")
//! normalises each speaker's prosody offline by the statistics of all of
//! its sessions (not a streaming option: an upper bound). Each row has
//! - **R²**: for each `f^p` component, the fraction of its within-class
//!   variance a linear fit on [A V D] (one fit per class) explains, pooled
//!   over all classes' frames;
//! - **held-out log b**: leave-one-group-out, the emissions trained on the
//!   other groups' frames of each planted class (K = 4), and the mean
//!   log-density of the held-out frames under their own class, in nats per
//!   frame, for `p`, the f^p marginal of the joint mixture `p|a` derives
//!   from (affect ignored), `p|a`, and `p|a` given the affect played
//!   backwards (the same values, out of step) — what the conditional knows
//!   about a new speaker's prosody beyond the class.

use std::process::ExitCode;

use gestus_core::affect::reference::relative_affect;
use gestus_core::clock::FPS;
use gestus_core::hsmm::emission::{frames_by_class, EmissionModel};
use gestus_core::hsmm::gmm::Gmm;
use gestus_core::hsmm::Structure;
use gestus_core::prosody::normalise::{with_deltas, Normaliser, UNVOICED_PITCH_DECAY};
use gestus_core::prosody::{ProsodyConfig, ProsodyParams, FEATURE_NAMES};
use gestus_core::segment::GestureSegment;
use gestus_train::corpus::{Corpus, SessionData};
use nalgebra::{Matrix4, Vector4};
use ndarray::{Array2, ArrayView2};

const COMPONENTS: usize = 4;
const SEED: u64 = 1;

/// `T × 6` features of a session's tracked frames, normalised afresh.
fn renormalise(session: &SessionData, normaliser: &mut Normaliser) -> Array2<f32> {
    normaliser.reset();
    let mut out = Array2::zeros((session.frames(), 6));
    for (k, f) in session.prosody.iter().enumerate() {
        let z = normaliser.features(f.intensity_db, f.f0_hz, f.confidence);
        out.row_mut(k).assign(&ndarray::aview1(&z));
    }
    out
}

/// `T × 6` features of every session normalised by its speaker's (group's)
/// statistics over all of the group's sessions: offline, for comparison.
/// Unvoiced pitch holds and decays as in [`Normaliser`].
fn speaker_normalised(sessions: &[SessionData]) -> Vec<Array2<f32>> {
    let raw = |f: &gestus_core::prosody::ProsodyFrame| {
        [
            f.intensity_db as f64,
            if f.f0_hz > 0.0 {
                (f.f0_hz as f64).ln()
            } else {
                f64::NAN
            },
            f.confidence as f64,
        ]
    };
    sessions
        .iter()
        .map(|session| {
            let mut stats = [(0.0, 0.0, 0.0); 3];
            for other in sessions.iter().filter(|o| o.group == session.group) {
                for f in &other.prosody {
                    for (j, x) in raw(f).into_iter().enumerate() {
                        if x.is_finite() {
                            stats[j].0 += 1.0;
                            stats[j].1 += x;
                            stats[j].2 += x * x;
                        }
                    }
                }
            }
            let moments = stats.map(|(n, s, ss): (f64, f64, f64)| {
                let mean = s / n;
                (mean, (ss / n - mean * mean).max(1e-12).sqrt())
            });
            let mut out = Array2::zeros((session.frames(), 6));
            let mut last = [0.0f32; 3];
            for (k, f) in session.prosody.iter().enumerate() {
                let x = raw(f);
                let mut z = [0.0f32; 3];
                for j in 0..3 {
                    z[j] = if x[j].is_finite() {
                        ((x[j] - moments[j].0) / moments[j].1) as f32
                    } else {
                        last[j] * UNVOICED_PITCH_DECAY
                    };
                }
                let row = with_deltas(z, if k == 0 { z } else { last });
                out.row_mut(k).assign(&ndarray::aview1(&row));
                last = z;
            }
            out
        })
        .collect()
}

/// The planted segments of every session (runs of one label).
fn planted_segments(sessions: &[SessionData]) -> Result<(Vec<GestureSegment>, usize), String> {
    let mut segments = Vec::new();
    let mut classes = 0;
    for (s, data) in sessions.iter().enumerate() {
        let labels = data
            .labels
            .as_ref()
            .ok_or_else(|| format!("session {}: no labels CSV", data.id))?;
        let frames = labels.len().min(data.frames()).min(data.affect.nrows());
        let mut start = 0;
        for t in 1..=frames {
            if t == frames || labels[t] != labels[start] {
                let class = labels[start] as usize;
                classes = classes.max(class + 1);
                segments.push(GestureSegment {
                    session: s,
                    start_frame: start,
                    end_frame: t,
                    class,
                });
                start = t;
            }
        }
    }
    Ok((segments, classes))
}

/// Within-class R² of each `f^p` component on [1 A V D].
fn r_squared(
    segments: &[GestureSegment],
    prosody: &[ArrayView2<'_, f32>],
    affect: &[ArrayView2<'_, f32>],
    classes: usize,
) -> [f64; 6] {
    let (mut residual, mut total) = ([0.0; 6], [0.0; 6]);
    for class in 0..classes {
        let rows: Vec<(Vector4<f64>, [f64; 6])> = segments
            .iter()
            .filter(|s| s.class == class)
            .flat_map(|s| (s.start_frame..s.end_frame).map(move |t| (s.session, t)))
            .map(|(s, t)| {
                let a = affect[s].row(t);
                let x = Vector4::new(1.0, a[0] as f64, a[1] as f64, a[2] as f64);
                (x, std::array::from_fn(|j| prosody[s][[t, j]] as f64))
            })
            .collect();
        if rows.len() < 8 {
            continue;
        }
        let xtx: Matrix4<f64> = rows.iter().map(|(x, _)| x * x.transpose()).sum();
        let Some(inverse) = (xtx + Matrix4::identity() * 1e-9).try_inverse() else {
            continue;
        };
        for j in 0..6 {
            let xty: Vector4<f64> = rows.iter().map(|(x, y)| x * y[j]).sum();
            let beta = inverse * xty;
            let mean = rows.iter().map(|(_, y)| y[j]).sum::<f64>() / rows.len() as f64;
            for (x, y) in &rows {
                residual[j] += (y[j] - beta.dot(x)).powi(2);
                total[j] += (y[j] - mean).powi(2);
            }
        }
    }
    std::array::from_fn(|j| 1.0 - residual[j] / total[j].max(f64::MIN_POSITIVE))
}

/// Leave-one-group-out mean held-out log b_i of the true class under `p`,
/// the prosody marginal of the joint mixture `p|a` is derived from (affect
/// ignored), `p|a`, and `p|a` given the held-out session's affect played
/// backwards (the same values, out of step with the prosody).
fn held_out_log_b(
    sessions: &[SessionData],
    segments: &[GestureSegment],
    prosody: &[ArrayView2<'_, f32>],
    affect: &[ArrayView2<'_, f32>],
    classes: usize,
) -> Result<[f64; 4], String> {
    let mut groups: Vec<&str> = sessions.iter().map(|s| s.group.as_str()).collect();
    groups.sort();
    groups.dedup();
    let (mut sums, mut frames) = ([0.0; 4], 0usize);
    let mut out = vec![0.0; classes];
    let conditional: Structure = "p|a".parse().map_err(|e| format!("{e}"))?;
    let err = |e: &dyn std::fmt::Display| e.to_string();
    for held_out in groups {
        let train: Vec<GestureSegment> = segments
            .iter()
            .filter(|s| sessions[s.session].group != held_out)
            .copied()
            .collect();
        let by_class = frames_by_class(&train, prosody, affect, classes).map_err(|e| err(&e))?;
        let p = EmissionModel::fit(Structure::Prosody, &by_class, COMPONENTS, SEED)
            .map_err(|e| err(&e))?
            .model;
        let pa = EmissionModel::fit(conditional, &by_class, COMPONENTS, SEED)
            .map_err(|e| err(&e))?
            .model;
        let marginals: Vec<Gmm> = pa
            .parameters()
            .classes
            .iter()
            .map(|m| m.select(&[3, 4, 5, 6, 7, 8]).and_then(Gmm::new))
            .collect::<Result<_, _>>()
            .map_err(|e| err(&e))?;
        for s in segments
            .iter()
            .filter(|s| sessions[s.session].group == held_out)
        {
            let rows = affect[s.session].nrows();
            for t in s.start_frame..s.end_frame {
                let fp: [f32; 6] = std::array::from_fn(|j| prosody[s.session][[t, j]]);
                let fa: [f32; 3] = std::array::from_fn(|j| affect[s.session][[t, j]]);
                let backwards: [f32; 3] =
                    std::array::from_fn(|j| affect[s.session][[rows - 1 - t, j]]);
                p.log_likelihoods(&fp, &fa, &mut out);
                sums[0] += out[s.class];
                let x: Vec<f64> = fp.iter().map(|&v| f64::from(v)).collect();
                sums[1] += marginals[s.class].log_density(&x);
                pa.log_likelihoods(&fp, &fa, &mut out);
                sums[2] += out[s.class];
                pa.log_likelihoods(&fp, &backwards, &mut out);
                sums[3] += out[s.class];
                frames += 1;
            }
        }
    }
    Ok(sums.map(|s| s / frames.max(1) as f64))
}

fn run(args: &[String]) -> Result<(), String> {
    let path = args
        .first()
        .ok_or("usage: prosody_affect CORPUS [TAU_S …]")?;
    let taus: Vec<f32> = if args.len() > 1 {
        args[1..]
            .iter()
            .map(|s| s.parse().map_err(|e| format!("{s}: {e}")))
            .collect::<Result<_, _>>()?
    } else {
        vec![10.0, 30.0, 60.0, 120.0, 3600.0]
    };
    let defaults = ProsodyConfig::default()
        .check()
        .map_err(|e| e.to_string())?;
    let sessions = Corpus::open(path)
        .and_then(|c| c.load(&defaults))
        .map_err(|e| e.to_string())?;
    let (segments, classes) = planted_segments(&sessions)?;
    let affect: Vec<ArrayView2<'_, f32>> = sessions.iter().map(|s| s.affect.view()).collect();
    println!(
        "{} sessions, {} planted classes, {} segments",
        sessions.len(),
        classes,
        segments.len()
    );
    println!(
        "{:>7}  R² on affect within class: {}   held-out log b: p  marginal  p|a  p|a(backwards)",
        "tau s",
        FEATURE_NAMES.map(|n| format!("{n:>8}")).join(" ")
    );
    let rows: Vec<(String, Option<ProsodyParams>, Vec<Array2<f32>>)> = taus
        .iter()
        .map(|&tau| {
            let params = ProsodyConfig {
                normaliser_time_constant_s: tau,
                ..ProsodyConfig::default()
            }
            .check()
            .map_err(|e| e.to_string())?;
            let mut normaliser = Normaliser::new(&params, FPS as f32);
            let features = sessions
                .iter()
                .map(|s| renormalise(s, &mut normaliser))
                .collect();
            Ok((format!("{tau}"), Some(params), features))
        })
        .chain(std::iter::once(Ok((
            "speaker".to_string(),
            None,
            speaker_normalised(&sessions),
        ))))
        .collect::<Result<_, String>>()?;
    for (tau, params, features) in rows {
        let prosody: Vec<ArrayView2<'_, f32>> = features.iter().map(|f| f.view()).collect();
        if let Some(params) = &params {
            let relative: Vec<Array2<f32>> = sessions
                .iter()
                .map(|s| relative_affect(s.affect.view(), params, FPS as f32))
                .collect();
            let views: Vec<ArrayView2<'_, f32>> = relative.iter().map(|f| f.view()).collect();
            print_row(
                &format!("{tau} rel"),
                &sessions,
                &segments,
                &prosody,
                &views,
                classes,
            )?;
        }
        print_row(&tau, &sessions, &segments, &prosody, &affect, classes)?;
    }
    Ok(())
}

/// One row of the table: R² per f^p component and the held-out log b.
fn print_row(
    label: &str,
    sessions: &[SessionData],
    segments: &[GestureSegment],
    prosody: &[ArrayView2<'_, f32>],
    affect: &[ArrayView2<'_, f32>],
    classes: usize,
) -> Result<(), String> {
    let r2 = r_squared(segments, prosody, affect, classes);
    let [p, marginal, pa, backwards] =
        held_out_log_b(sessions, segments, prosody, affect, classes)?;
    println!(
        "{label:>9}  {}   {p:.3} {marginal:.3} {pa:.3} {backwards:.3}",
        r2.map(|r| format!("{r:>8.3}")).join(" "),
    );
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
            eprintln!("prosody_affect: {e}");
            ExitCode::FAILURE
        }
    }
}
