use super::*;
use crate::hsmm::Hsmm;
use ndarray::{Array1, Array2, ArrayView2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Eq. (2) as plain loops over states and durations, in the lattice's
/// formulation (`ψ_t(i) = C_t(i) + max_τ [g_{t−τ}(i) + log d_i(τ)]` with
/// `g_s = ε_s − C_s`) and renormalisation schedule, so with the same
/// sums: it keeps `g` of every entry point so far, `g[s + 1]`.
struct Reference<'a> {
    hsmm: &'a Hsmm,
    g: Vec<Vec<f64>>,
    sum: Vec<f64>,
    possible_from: Vec<usize>,
    log_offset: f64,
    psi: Vec<f64>,
}

/// What one frame gives: `duration_back`, `entry_from` and the open
/// best path.
type Frame = (Vec<u32>, Vec<u32>, Option<OpenBest>);

impl<'a> Reference<'a> {
    fn new(hsmm: &'a Hsmm) -> Self {
        let m = hsmm.states();
        Reference {
            hsmm,
            g: vec![hsmm.log_initial().to_vec()],
            sum: vec![0.0; m],
            possible_from: vec![0; m],
            log_offset: 0.0,
            psi: vec![0.0; m],
        }
    }

    /// `max_τ g_{t−τ}(i) + table[i, τ − 1]` over the durations allowed,
    /// and the longest τ reaching it (the longest allowed if none is
    /// finite).
    fn best_duration(&self, table: ArrayView2<'_, f64>, i: usize, longest: usize) -> (f64, usize) {
        let t = self.g.len() - 1;
        let mut best = (f64::NEG_INFINITY, longest);
        for tau in (1..=longest).rev() {
            let v = self.g[t + 1 - tau][i] + table[[i, tau - 1]];
            if v > best.0 {
                best = (v, tau);
            }
        }
        best
    }

    /// One frame; `None` when `open` and no path survives it (the
    /// reference is then left as it was).
    fn step(&mut self, e: &[f64], open: bool) -> Option<Frame> {
        let (m, d) = (self.hsmm.states(), self.hsmm.max_duration_frames());
        let t = self.g.len() - 1;
        let mut sum = self.sum.clone();
        let mut from = self.possible_from.clone();
        let mut duration_back = vec![0u32; m];
        let mut open_scores = vec![(f64::NEG_INFINITY, 0); m];
        for i in 0..m {
            if e[i] == f64::NEG_INFINITY {
                from[i] = t + 1;
            } else {
                sum[i] += e[i];
            }
            let longest = (t + 1 - from[i]).min(d);
            let (best, tau) = self.best_duration(self.hsmm.log_duration(), i, longest);
            self.psi[i] = sum[i] + best;
            duration_back[i] = tau as u32;
            if open {
                let (best, tau) = self.best_duration(self.hsmm.log_survival(), i, longest);
                open_scores[i] = (sum[i] + best, tau);
            }
        }
        let mut best_open = None;
        if open {
            let mut class = 0;
            for i in 1..m {
                if open_scores[i].0 > open_scores[class].0 {
                    class = i;
                }
            }
            let (score, elapsed_frames) = open_scores[class];
            if score == f64::NEG_INFINITY {
                return None;
            }
            best_open = Some(OpenBest {
                class,
                elapsed_frames,
                log_score: self.log_offset + score,
            });
        }
        let a = self.hsmm.log_transition();
        let mut entry_from = vec![0u32; m];
        let mut g = vec![0.0; m];
        for i in 0..m {
            let mut best = (f64::NEG_INFINITY, 0);
            for j in 0..m {
                let v = self.psi[j] + a[[j, i]];
                if v > best.0 {
                    best = (v, j);
                }
            }
            entry_from[i] = best.1 as u32;
            g[i] = best.0 - sum[i];
        }
        self.g.push(g);
        self.sum = sum;
        self.possible_from = from;
        if (t + 1).is_multiple_of(d) {
            let level = self.psi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let level = if level.is_finite() { level } else { 0.0 };
            for row in &mut self.g {
                for (g, s) in row.iter_mut().zip(&self.sum) {
                    *g += s - level;
                }
            }
            self.sum.fill(0.0);
            self.log_offset += level;
        }
        Some((duration_back, entry_from, best_open))
    }
}

/// A pmf of `n` random weights, a fraction `zero` of them zero (never
/// all), or uniform (so that durations tie).
fn pmf(rng: &mut ChaCha8Rng, n: usize, zero: f64, uniform: bool) -> Vec<f64> {
    let keep = rng.random_range(0..n);
    let w: Vec<f64> = (0..n)
        .map(|k| match () {
            _ if k != keep && rng.random::<f64>() < zero => 0.0,
            _ if uniform => 1.0,
            _ => 0.05 + rng.random::<f64>(),
        })
        .collect();
    let total: f64 = w.iter().sum();
    w.iter().map(|p| p / total).collect()
}

fn random_hsmm(rng: &mut ChaCha8Rng, m: usize, d: usize, uniform: bool) -> Hsmm {
    let initial = Array1::from(pmf(rng, m, 0.3, false));
    let mut transition = Array2::zeros((m, m));
    if m > 1 {
        for i in 0..m {
            let row = pmf(rng, m - 1, 0.3, uniform);
            for (k, p) in row.into_iter().enumerate() {
                transition[[i, if k < i { k } else { k + 1 }]] = p;
            }
        }
    }
    let mut duration = Array2::zeros((m, d));
    for i in 0..m {
        for (c, p) in pmf(rng, d, 0.3, uniform).into_iter().enumerate() {
            duration[[i, c]] = p;
        }
    }
    Hsmm::new(initial.view(), transition.view(), duration.view()).unwrap()
}

/// The duration pmf of each state peaked as trained ones are (a
/// Gaussian kernel around a random duration, `train::hsmm`), with a
/// small floor so that every duration stays possible.
fn peaked_hsmm(rng: &mut ChaCha8Rng, m: usize, d: usize) -> Hsmm {
    let random = random_hsmm(rng, m, d, false);
    let mut duration = Array2::zeros((m, d));
    for i in 0..m {
        let centre = rng.random_range(1..=d) as f64;
        let sigma = (0.1 * centre).max(1.5);
        for (c, p) in duration.row_mut(i).iter_mut().enumerate() {
            *p = 1e-4 + (-0.5 * ((c as f64 + 1.0 - centre) / sigma).powi(2)).exp();
        }
        let total = duration.row(i).sum();
        duration.row_mut(i).mapv_inplace(|p| p / total);
    }
    let initial = random.log_initial().mapv(f64::exp);
    let transition = random.log_transition().mapv(f64::exp);
    Hsmm::new(initial.view(), transition.view(), duration.view()).unwrap()
}

/// Runs `frames` random frames through a lattice and the reference,
/// asserting that they agree; returns the frames refused and the
/// lattice's tile lines read.
fn agrees_with_reference(
    rng: &mut ChaCha8Rng,
    hsmm: &Hsmm,
    case: usize,
    frames: usize,
    impossible: f64,
    whole: bool,
) -> (usize, usize) {
    let m = hsmm.states();
    let mut lattice = Lattice::new(Arc::new(LatticeTables::new(hsmm)));
    let mut reference = Reference::new(hsmm);
    let (mut duration_back, mut entry_from) = (vec![0; m], vec![0; m]);
    let mut refused = 0;
    for t in 0..frames {
        let e: Vec<f64> = (0..m)
            .map(|_| match rng.random::<f64>() {
                p if p < impossible => f64::NEG_INFINITY,
                // Whole numbers, so that sums tie.
                _ if whole => -(4.0 * rng.random::<f64>()).round(),
                _ => -5.0 * rng.random::<f64>(),
            })
            .collect();
        let open = case.is_multiple_of(2) || t % 3 == 0 || t + 1 == frames;
        let got = lattice.step(&e, open, &mut duration_back, &mut entry_from);
        match reference.step(&e, open) {
            Some((want_back, want_from, want_open)) => {
                assert_eq!(got, Ok(()), "case {case}, frame {t}");
                assert_eq!(duration_back, want_back, "case {case}, frame {t}");
                assert_eq!(entry_from, want_from, "case {case}, frame {t}");
                assert_eq!(lattice.psi, reference.psi, "case {case}, frame {t}");
                assert_eq!(lattice.open(), want_open, "case {case}, frame {t}");
            }
            None => {
                assert_eq!(
                    got,
                    Err(DecodeError::ImpossibleFrame {
                        frame: lattice.frames()
                    })
                );
                refused += 1;
            }
        }
    }
    assert_eq!(lattice.frames(), reference.g.len() - 1);
    (refused, lattice.lines_read)
}

#[test]
fn lattice_matches_a_plain_reference_of_eq_2() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut refused = 0;
    for (case, &(m, d)) in [
        (1, 1),
        (1, 4),
        (2, 1),
        (3, 2),
        (5, 7),
        (7, 3),
        (9, 16),
        (13, 5),
        (40, 11),
        (40, 200),
    ]
    .iter()
    .cycle()
    .take(50)
    .enumerate()
    {
        let uniform = case % 3 == 0;
        let hsmm = random_hsmm(&mut rng, m, d, uniform);
        let frames = [d.saturating_sub(1).max(1), 2 * d + 3, 6 * d + 1][case % 3];
        let impossible = [0.0, 0.1, 0.4][case / 3 % 3];
        refused += agrees_with_reference(&mut rng, &hsmm, case, frames, impossible, uniform).0;
    }
    assert!(refused > 0, "no refused frame was tested");
}

/// With peaked duration pmfs most tiles are skipped, and the results
/// are still the reference's to the bit.
#[test]
fn skipping_tiles_on_peaked_durations_changes_nothing() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (case, &(m, d)) in [(40, 200), (13, 37), (6, 9), (40, 203)].iter().enumerate() {
        let hsmm = peaked_hsmm(&mut rng, m, d);
        let frames = 4 * d + 5;
        let (_, lines_read) = agrees_with_reference(&mut rng, &hsmm, case, frames, 0.0, false);
        let lines = frames * d.div_ceil(TILE_SLOTS) * m;
        if d > 4 * TILE_SLOTS {
            assert!(
                lines_read * 3 < lines,
                "case {case}: {lines_read} of {lines} tile lines read"
            );
        }
    }
}

/// The stored tile maxima are bounds: never below the f64 max, and the
/// nearest f32 that is not.
#[test]
fn tile_maxima_round_up_to_f32() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut values = vec![
        f64::NEG_INFINITY,
        -1e300,
        f64::from(f32::MIN),
        -0.0,
        0.0,
        1.0 / 3.0,
        -1.0 / 3.0,
    ];
    values.extend((0..10_000).map(|_| rng.random_range(-1e5..1e3)));
    values.extend((0..1_000).map(|_| rng.random_range(-1e-40..1e-40)));
    for v in values {
        let (up, near) = (upper_f32(v), v as f32);
        assert!(f64::from(up) >= v, "{v} rounded to {up}");
        if f64::from(near) >= v {
            assert_eq!(up.to_bits(), near.to_bits(), "{v}");
        } else {
            assert!(up > near, "{v}: {up} is not above {near}");
            assert!(
                up.abs().to_bits().abs_diff(near.abs().to_bits()) == 1
                    || near == 0.0
                    || near == f32::NEG_INFINITY,
                "{v}: {up} is not next to {near}"
            );
        }
    }
}
