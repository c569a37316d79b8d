//! The HSMM decoders: offline Viterbi against brute-force enumeration of
//! every segmentation, the fixed-lag decoder against offline, its commit
//! order and agreement at a few lags, provisional decisions and bad input.

use gestus_core::hsmm::decode::{viterbi, Committed, DecodeError, FixedLagDecoder, ViterbiPath};
use gestus_core::hsmm::Hsmm;
use ndarray::{Array1, Array2};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A pmf from random weights, each zero with probability `zero`, never all
/// zero (entry `keep` stays positive).
fn random_pmf(rng: &mut ChaCha8Rng, n: usize, zero: f64, keep: usize) -> Vec<f64> {
    let mut w: Vec<f64> = (0..n)
        .map(|k| {
            if k != keep && rng.random::<f64>() < zero {
                0.0
            } else {
                0.05 + rng.random::<f64>()
            }
        })
        .collect();
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|p| *p /= sum);
    w
}

/// A valid random HSMM: some zero probabilities in Π, A and D; zero
/// diagonal in A.
fn random_hsmm(rng: &mut ChaCha8Rng, m: usize, d: usize, zero: f64) -> Hsmm {
    let keep = rng.random_range(0..m);
    let initial = Array1::from(random_pmf(rng, m, zero, keep));
    let mut transition = Array2::zeros((m, m));
    if m > 1 {
        for i in 0..m {
            let keep = (i + rng.random_range(1..m)) % m;
            let row = random_pmf(rng, m, zero, keep);
            let off: f64 = (0..m).filter(|&j| j != i).map(|j| row[j]).sum();
            for j in (0..m).filter(|&j| j != i) {
                transition[[i, j]] = row[j] / off;
            }
        }
    }
    let mut duration = Array2::zeros((m, d));
    for i in 0..m {
        let keep = rng.random_range(0..d);
        for (c, p) in random_pmf(rng, d, zero, keep).into_iter().enumerate() {
            duration[[i, c]] = p;
        }
    }
    Hsmm::new(initial.view(), transition.view(), duration.view()).unwrap()
}

/// T × M log emissions, each −∞ with probability `impossible`.
fn random_emissions(rng: &mut ChaCha8Rng, t: usize, m: usize, impossible: f64) -> Array2<f64> {
    Array2::from_shape_fn((t, m), |_| {
        if rng.random::<f64>() < impossible {
            f64::NEG_INFINITY
        } else {
            -5.0 * rng.random::<f64>()
        }
    })
}

/// The best segmentation by enumerating all of them: the first segment
/// enters with log π, the others with log a (−∞ diagonal included), every
/// segment but the last scores log d(τ), the last log S(τ).
fn brute_force(hsmm: &Hsmm, e: &Array2<f64>) -> (f64, Vec<usize>) {
    fn go(
        hsmm: &Hsmm,
        e: &Array2<f64>,
        start: usize,
        prev: Option<usize>,
        score: f64,
        path: &mut Vec<(usize, usize)>,
        best: &mut (f64, Vec<(usize, usize)>),
    ) {
        let t = e.nrows();
        for i in 0..hsmm.states() {
            let enter = match prev {
                None => hsmm.log_initial()[i],
                Some(j) => hsmm.log_transition()[[j, i]],
            };
            for tau in 1..=hsmm.max_duration_frames().min(t - start) {
                let emit: f64 = (start..start + tau).map(|k| e[[k, i]]).sum();
                let last = start + tau == t;
                let dur = if last {
                    hsmm.log_survival()[[i, tau - 1]]
                } else {
                    hsmm.log_duration()[[i, tau - 1]]
                };
                let s = score + enter + dur + emit;
                path.push((i, tau));
                if last {
                    if s > best.0 {
                        *best = (s, path.clone());
                    }
                } else {
                    go(hsmm, e, start + tau, Some(i), s, path, best);
                }
                path.pop();
            }
        }
    }
    if e.nrows() == 0 {
        return (0.0, Vec::new());
    }
    let mut best = (f64::NEG_INFINITY, Vec::new());
    go(hsmm, e, 0, None, 0.0, &mut Vec::new(), &mut best);
    let labels = best
        .1
        .iter()
        .flat_map(|&(i, tau)| std::iter::repeat_n(i, tau))
        .collect();
    (best.0, labels)
}

fn assert_segments_match_labels(path: &ViterbiPath) {
    let mut frame = 0;
    for (k, s) in path.segments.iter().enumerate() {
        assert_eq!(s.start_frame, frame);
        assert!(s.duration_frames >= 1);
        if k > 0 {
            assert_ne!(path.segments[k - 1].class, s.class, "self-transition");
        }
        assert!(path.labels[frame..frame + s.duration_frames]
            .iter()
            .all(|&c| c == s.class));
        frame += s.duration_frames;
    }
    assert_eq!(frame, path.labels.len());
}

#[test]
fn offline_matches_brute_force_on_tiny_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut finite, mut impossible) = (0, 0);
    for case in 0..400 {
        let m = rng.random_range(2..=3);
        let d = rng.random_range(3..=5);
        let t = rng.random_range(0..=8);
        let hsmm = random_hsmm(&mut rng, m, d, 0.3);
        let e = random_emissions(&mut rng, t, m, if case % 2 == 0 { 0.0 } else { 0.15 });
        let (score, labels) = brute_force(&hsmm, &e);
        match viterbi(&hsmm, e.view()) {
            Ok(path) => {
                assert!(score.is_finite(), "case {case}: brute force finds no path");
                assert_eq!(path.labels, labels, "case {case}");
                assert!(
                    (path.log_score - score).abs() <= 1e-9 * (1.0 + score.abs()),
                    "case {case}: {} vs {score}",
                    path.log_score
                );
                assert_segments_match_labels(&path);
                finite += 1;
            }
            Err(err) => {
                assert_eq!(err, DecodeError::NoPath, "case {case}");
                assert_eq!(score, f64::NEG_INFINITY, "case {case}");
                impossible += 1;
            }
        }
    }
    println!("{finite} cases with a path, {impossible} without");
    assert!(finite > 300 && impossible > 5);
}

#[test]
fn offline_right_censors_the_last_segment() {
    // Class 0 lasts exactly 3 frames, class 1 exactly 1. Two frames in class
    // 0 are only a path if the last segment may still be going on.
    let hsmm = Hsmm::new(
        ndarray::array![1.0, 0.0].view(),
        ndarray::array![[0.0, 1.0], [1.0, 0.0]].view(),
        ndarray::array![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]].view(),
    )
    .unwrap();
    let e = ndarray::array![[-1.0, -0.5], [-2.0, -0.5]];
    let path = viterbi(&hsmm, e.view()).unwrap();
    assert_eq!(path.labels, vec![0, 0]);
    assert_eq!(path.log_score, -3.0);
    // Five frames: 0 0 0 1 0 (the last 0 open after one frame).
    let e = Array2::from_elem((5, 2), -1.0);
    let path = viterbi(&hsmm, e.view()).unwrap();
    assert_eq!(path.labels, vec![0, 0, 0, 1, 0]);
    assert_eq!(path.segments.len(), 3);
    assert_eq!(path.log_score, -5.0);
}

#[test]
fn empty_and_single_state_sequences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let hsmm = random_hsmm(&mut rng, 3, 4, 0.0);
    let path = viterbi(&hsmm, Array2::zeros((0, 3)).view()).unwrap();
    assert!(path.labels.is_empty() && path.segments.is_empty());
    assert_eq!(path.log_score, 0.0);
    let mut dec = FixedLagDecoder::new(&hsmm, 2);
    assert_eq!(dec.finish(|_| panic!("no frames")), 0.0);

    // One state: a single segment, impossible beyond D frames.
    let one = Hsmm::new(
        ndarray::array![1.0].view(),
        ndarray::array![[0.0]].view(),
        ndarray::array![[0.5, 0.5]].view(),
    )
    .unwrap();
    let path = viterbi(&one, Array2::zeros((2, 1)).view()).unwrap();
    assert_eq!(path.labels, vec![0, 0]);
    assert!((path.log_score - 0.5f64.ln()).abs() < 1e-12);
    assert_eq!(
        viterbi(&one, Array2::zeros((3, 1)).view()),
        Err(DecodeError::NoPath)
    );
    let mut dec = FixedLagDecoder::new(&one, 0);
    dec.push(&[0.0]).unwrap();
    dec.push(&[0.0]).unwrap();
    assert_eq!(
        dec.push(&[0.0]),
        Err(DecodeError::ImpossibleFrame { frame: 2 })
    );
}

/// Runs the fixed-lag decoder over `e`, checking commits come one per frame
/// in order; the labels, and the final score, or the frame it refused.
fn run_fixed_lag(hsmm: &Hsmm, e: &Array2<f64>, lag: usize) -> Result<(Vec<usize>, f64), usize> {
    let mut dec = FixedLagDecoder::new(hsmm, lag);
    assert_eq!(dec.lag_frames(), lag);
    let mut labels = Vec::new();
    for (t, row) in e.rows().into_iter().enumerate() {
        match dec.push(row.as_slice().unwrap()) {
            Ok(Some(Committed { frame, class })) => {
                assert_eq!(frame, labels.len());
                assert_eq!(frame + lag, t);
                labels.push(class);
            }
            Ok(None) => assert!(t < lag, "no commit at frame {t}"),
            Err(DecodeError::ImpossibleFrame { frame }) => {
                assert_eq!(frame, t);
                return Err(t);
            }
            Err(other) => panic!("{other}"),
        }
    }
    let score = dec.finish(|c| {
        assert_eq!(c.frame, labels.len());
        labels.push(c.class);
    });
    assert_eq!(labels.len(), e.nrows());
    assert_eq!(dec.frames(), 0, "finish resets");
    Ok((labels, score))
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 200,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]
    #[test]
    fn fixed_lag_with_lag_covering_the_stream_equals_offline(
        seed in any::<u64>(),
        m in 1usize..=6,
        d in 1usize..=25,
        t in 0usize..=60,
        extra_lag in 0usize..=5,
        impossible in prop_oneof![Just(0.0), Just(0.05)],
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let hsmm = random_hsmm(&mut rng, m, d, 0.3);
        let e = random_emissions(&mut rng, t, m, impossible);
        let offline = viterbi(&hsmm, e.view());
        match (run_fixed_lag(&hsmm, &e, t + extra_lag), offline) {
            (Ok((labels, score)), Ok(path)) => {
                prop_assert_eq!(labels, path.labels);
                prop_assert_eq!(score.to_bits(), path.log_score.to_bits());
            }
            (Err(_), Err(DecodeError::NoPath)) => {}
            (streaming, offline) => prop_assert!(false, "{:?} vs {:?}", streaming, offline),
        }
    }
}

#[test]
fn commits_one_label_per_frame_in_order_on_long_streams() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let hsmm = random_hsmm(&mut rng, 4, 20, 0.2);
    let e = random_emissions(&mut rng, 2000, 4, 0.0);
    let offline = viterbi(&hsmm, e.view()).unwrap();
    for lag in [0, 1, 10] {
        let (labels, score) = run_fixed_lag(&hsmm, &e, lag).unwrap();
        assert_eq!(labels.len(), 2000);
        assert!(labels.iter().all(|&c| c < 4));
        // finish ends on the best complete path, whatever the lag.
        assert_eq!(score.to_bits(), offline.log_score.to_bits());
        assert_eq!(labels[2000 - lag..], offline.labels[2000 - lag..]);
    }
}

/// A state sequence sampled from `hsmm` (as labels per frame).
fn sample_labels(rng: &mut ChaCha8Rng, hsmm: &Hsmm, frames: usize) -> Vec<usize> {
    let draw = |rng: &mut ChaCha8Rng, log_p: ndarray::ArrayView1<'_, f64>| {
        let u = rng.random::<f64>();
        let mut acc = 0.0;
        for (k, lp) in log_p.iter().enumerate() {
            acc += lp.exp();
            if u < acc {
                return k;
            }
        }
        log_p.len() - 1
    };
    let mut labels = Vec::with_capacity(frames);
    let mut state = draw(rng, hsmm.log_initial());
    while labels.len() < frames {
        let tau = draw(rng, hsmm.log_duration().row(state)) + 1;
        labels.extend(std::iter::repeat_n(state, tau));
        state = draw(rng, hsmm.log_transition().row(state));
    }
    labels.truncate(frames);
    labels
}

#[test]
fn fixed_lag_agreement_with_offline_on_data_from_the_model() {
    let (m, d, frames) = (5, 20, 6000);
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    // Durations spread over 4..=20 frames, no zero transitions.
    let hsmm = {
        let model = random_hsmm(&mut rng, m, d, 0.0);
        let mut duration = model.log_duration().mapv(f64::exp);
        duration.slice_mut(ndarray::s![.., ..3]).fill(0.0);
        duration.rows_mut().into_iter().for_each(|mut r| {
            let s = r.sum();
            r /= s
        });
        Hsmm::new(
            model.log_initial().mapv(f64::exp).view(),
            model.log_transition().mapv(f64::exp).view(),
            duration.view(),
        )
        .unwrap()
    };
    let truth = sample_labels(&mut rng, &hsmm, frames);
    // One-dimensional observations, class means 2 standard deviations apart.
    let mean = |i: usize| 2.0 * i as f64;
    let e = Array2::from_shape_fn((frames, m), {
        let x: Vec<f64> = truth
            .iter()
            .map(|&c| {
                let (u1, u2): (f64, f64) = (rng.random(), rng.random());
                mean(c) + (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect();
        move |(t, i)| {
            let z = x[t] - mean(i);
            -0.5 * z * z - 0.5 * std::f64::consts::TAU.ln()
        }
    });
    let offline = viterbi(&hsmm, e.view()).unwrap();
    let agree = |a: &[usize], b: &[usize]| {
        a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64 * 100.0
    };
    let offline_with_truth = agree(&offline.labels, &truth);
    println!(
        "M = {m}, D = {d}, T = {frames}: offline agrees with the sampled truth on {offline_with_truth:.1} % of frames"
    );
    // Means 2 standard deviations apart and durations of at least 3 frames:
    // the offline path finds the sampled classes (98 % with this seed).
    assert!(offline_with_truth >= 95.0, "{offline_with_truth:.1} %");
    let mut at = Vec::new();
    for lag in [0, 2, 5, 10, 20, 40, 80] {
        let (labels, _) = run_fixed_lag(&hsmm, &e, lag).unwrap();
        let (with_offline, with_truth) = (agree(&labels, &offline.labels), agree(&labels, &truth));
        println!("L = {lag:>2} frames: {with_offline:.1} % agreement with offline, {with_truth:.1} % with truth");
        at.push((lag, with_offline));
    }
    let at_lag = |l: usize| at.iter().find(|(lag, _)| *lag == l).unwrap().1;
    assert!(at_lag(20) >= 95.0, "{at:?}");
    assert!(at_lag(80) >= 99.0, "{at:?}");
    assert!(at_lag(0) < at_lag(80));
}

#[test]
fn provisional_reports_elapsed_and_expected_remaining_duration() {
    // Class 0: exactly 5 frames; class 1: 1 or 3 frames, equally likely.
    let hsmm = Hsmm::new(
        ndarray::array![0.2, 0.8].view(),
        ndarray::array![[0.0, 1.0], [1.0, 0.0]].view(),
        ndarray::array![[0.0, 0.0, 0.0, 0.0, 1.0], [0.5, 0.0, 0.5, 0.0, 0.0]].view(),
    )
    .unwrap();
    let mut dec = FixedLagDecoder::new(&hsmm, 3);
    let p = dec.provisional();
    assert_eq!((p.class, p.elapsed_frames), (1, 0));
    assert!((p.expected_remaining_frames - 2.0).abs() < 1e-12, "{p:?}");
    // Frames that class 0 explains far better.
    for t in 0..2 {
        dec.push(&[0.0, -20.0]).unwrap();
        let p = dec.provisional();
        assert_eq!((p.class, p.elapsed_frames), (0, t + 1));
        assert!((p.expected_remaining_frames - (4 - t) as f64).abs() < 1e-12);
    }
    // Class 1 for two frames: its segment must be 3 long, so 1 remains.
    dec.reset();
    for t in 0..2 {
        dec.push(&[-20.0, 0.0]).unwrap();
        let p = dec.provisional();
        assert_eq!((p.class, p.elapsed_frames), (1, t + 1));
    }
    assert!((dec.provisional().expected_remaining_frames - 1.0).abs() < 1e-12);
}

#[test]
fn bad_input_is_an_error_and_loses_nothing() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let hsmm = random_hsmm(&mut rng, 3, 6, 0.0);
    let mut e = random_emissions(&mut rng, 10, 3, 0.0);
    e[[4, 1]] = f64::NAN;
    assert!(matches!(
        viterbi(&hsmm, e.view()),
        Err(DecodeError::BadEmission {
            frame: 4,
            state: 1,
            ..
        })
    ));
    e[[4, 1]] = f64::INFINITY;
    assert!(matches!(
        viterbi(&hsmm, e.view()),
        Err(DecodeError::BadEmission {
            frame: 4,
            state: 1,
            ..
        })
    ));
    assert_eq!(
        viterbi(&hsmm, Array2::zeros((4, 2)).view()),
        Err(DecodeError::WrongLength {
            frame: 0,
            got: 2,
            want: 3
        })
    );
    e[[4, 1]] = -1.0;
    let mut all_impossible = e.clone();
    all_impossible.row_mut(6).fill(f64::NEG_INFINITY);
    assert_eq!(
        viterbi(&hsmm, all_impossible.view()),
        Err(DecodeError::NoPath)
    );
    // Column-major input works too.
    let reversed = e.t().to_owned();
    assert_eq!(viterbi(&hsmm, reversed.t()), viterbi(&hsmm, e.view()));

    // Streaming: every bad frame is refused, the rest decodes as if it had
    // never been sent.
    let offline = viterbi(&hsmm, e.view()).unwrap();
    let mut dec = FixedLagDecoder::new(&hsmm, 2);
    let mut labels = Vec::new();
    for (t, row) in e.rows().into_iter().enumerate() {
        if t == 3 {
            assert_eq!(
                dec.push(&[0.0; 2]),
                Err(DecodeError::WrongLength {
                    frame: 3,
                    got: 2,
                    want: 3
                })
            );
            assert!(matches!(
                dec.push(&[0.0, f64::NAN, 0.0]),
                Err(DecodeError::BadEmission {
                    frame: 3,
                    state: 1,
                    ..
                })
            ));
            assert_eq!(
                dec.push(&[f64::NEG_INFINITY; 3]),
                Err(DecodeError::ImpossibleFrame { frame: 3 })
            );
            assert_eq!(dec.frames(), 3);
        }
        if let Some(c) = dec.push(row.as_slice().unwrap()).unwrap() {
            labels.push(c.class);
        }
    }
    let score = dec.finish(|c| labels.push(c.class));
    assert_eq!(score, offline.log_score);
    // Lag 2 may differ from offline before the last two frames, so compare
    // against an undisturbed decoder.
    let (clean, _) = run_fixed_lag(&hsmm, &e, 2).unwrap();
    assert_eq!(labels, clean);
}

#[test]
fn long_streams_stay_finite_and_equal_offline() {
    // Strongly negative emissions: the un-renormalised score reaches −3e7.
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let frames = 30_000;
    let hsmm = random_hsmm(&mut rng, 3, 12, 0.2);
    let e = random_emissions(&mut rng, frames, 3, 0.01).mapv(|v| 200.0 * v - 500.0);
    let offline = viterbi(&hsmm, e.view()).unwrap();
    assert!(offline.log_score.is_finite() && offline.log_score < -1.5e7);
    let (labels, score) = run_fixed_lag(&hsmm, &e, frames).unwrap();
    assert_eq!(labels, offline.labels);
    assert_eq!(score, offline.log_score);
    // The score is the sum of its parts along the path.
    let mut direct = 0.0;
    for (k, s) in offline.segments.iter().enumerate() {
        let c = s.class;
        direct += if k == 0 {
            hsmm.log_initial()[c]
        } else {
            hsmm.log_transition()[[offline.segments[k - 1].class, c]]
        };
        direct += if k + 1 == offline.segments.len() {
            hsmm.log_survival()[[c, s.duration_frames - 1]]
        } else {
            hsmm.log_duration()[[c, s.duration_frames - 1]]
        };
        direct += (s.start_frame..s.start_frame + s.duration_frames)
            .map(|t| e[[t, c]])
            .sum::<f64>();
    }
    assert!(
        (direct - offline.log_score).abs() <= 1e-9 * direct.abs(),
        "{direct} vs {}",
        offline.log_score
    );
}
