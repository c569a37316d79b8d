//! The recursion of eq. (2) that both decoders run, one frame at a time, in
//! O(M² + M·D) per frame and O(M·D) memory: ring buffers of the last D
//! entering scores and the running emission sums (see the parent module for
//! the formulation). Backpointers are written into buffers the caller owns,
//! so the offline decoder keeps all of them and the streaming one a window.

use std::sync::Arc;

use super::DecodeError;
use crate::hsmm::Hsmm;

/// The best path over the frames seen so far, ending in a segment still open
/// at the latest frame (scored with the survival function).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct OpenBest {
    pub class: usize,
    /// Frames the open segment has lasted, including the latest one.
    pub elapsed_frames: usize,
    pub log_score: f64,
}

/// The model's side of the recursion, laid out for it: read-only, so one
/// copy serves every stream of a model ([`super::DecoderTables`]).
#[derive(Debug)]
pub(super) struct LatticeTables {
    states: usize,
    max_duration_frames: usize,
    log_initial: Vec<f64>,
    /// log a_ji at `[i·M + j]`: row `i` holds every way into `i`.
    log_into: Vec<f64>,
    /// log d_i(τ) at `[i·D + D − τ]`, reversed to line up with the window of
    /// entry scores (oldest entry point = longest duration first).
    log_duration_rev: Vec<f64>,
    /// log S_i(τ), laid out like `log_duration_rev`.
    log_survival_rev: Vec<f64>,
}

impl LatticeTables {
    pub fn new(hsmm: &Hsmm) -> Self {
        let m = hsmm.states();
        let d = hsmm.max_duration_frames();
        let reversed = |table: ndarray::ArrayView2<'_, f64>| -> Vec<f64> {
            (0..m)
                .flat_map(|i| (0..d).rev().map(move |c| table[[i, c]]))
                .collect()
        };
        let a = hsmm.log_transition();
        LatticeTables {
            states: m,
            max_duration_frames: d,
            log_initial: hsmm.log_initial().to_vec(),
            log_into: (0..m)
                .flat_map(|i| (0..m).map(move |j| a[[j, i]]))
                .collect(),
            log_duration_rev: reversed(hsmm.log_duration()),
            log_survival_rev: reversed(hsmm.log_survival()),
        }
    }
}

#[derive(Clone, Debug)]
pub(super) struct Lattice {
    states: usize,
    max_duration_frames: usize,
    tables: Arc<LatticeTables>,
    /// `ε_s(i) − C_s(i)` for the last D entry points `s` (`s = −1` is the
    /// start, entered with log π), M rows of 2D: entry point `s` is at
    /// `p = (s + 1) mod D` and again at `p + D`, so the window of the last D
    /// entry points is one contiguous slice.
    entry_minus_sum: Vec<f64>,
    /// C_t(i): the finite log emissions of state `i` summed since the last
    /// renormalisation.
    emission_sum: Vec<f64>,
    /// The frame after state `i`'s latest −∞ emission: its segments cannot
    /// start before it.
    possible_from: Vec<usize>,
    frames: usize,
    /// What renormalisation has taken out of every score.
    log_offset: f64,
    open: Option<OpenBest>,
    next_emission_sum: Vec<f64>,
    next_possible_from: Vec<usize>,
    psi: Vec<f64>,
    open_scores: Vec<f64>,
}

/// States ahead whose window of entry scores is fetched into the cache
/// while the current state's is scanned: with hundreds of streams a
/// stream's windows are cold, and 40 short rows are too short for the
/// hardware prefetcher to get going on its own.
const PREFETCH_AHEAD: usize = 2;

/// Asks for every cache line of `row` to be loaded (a hint: no effect on
/// results).
#[inline(always)]
fn prefetch(row: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    for line in row.chunks(8) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of x86_64, and a prefetch is a hint that never
        // faults or changes memory.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(line.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

/// Independent accumulators of the max reductions: enough for the
/// compiler to fill its vector registers and hide the latency of `max`.
const LANES: usize = 8;

/// `max_k a[k] + b[k]` over independent lanes, which the compiler turns
/// into packed adds and maxes (no NaN reaches here, so `max` is exact and
/// the result does not depend on the order). −∞ when empty or all −∞.
#[inline]
fn max_plus(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let split = n / LANES * LANES;
    let mut best = [f64::NEG_INFINITY; LANES];
    for (x, y) in a[..split]
        .chunks_exact(LANES)
        .zip(b[..split].chunks_exact(LANES))
    {
        for l in 0..LANES {
            let v = x[l] + y[l];
            best[l] = if v > best[l] { v } else { best[l] };
        }
    }
    let mut m = best
        .iter()
        .fold(f64::NEG_INFINITY, |m, &v| if v > m { v } else { m });
    for k in split..n {
        let v = a[k] + b[k];
        m = if v > m { v } else { m };
    }
    m
}

/// The first `k` with `a[k] + b[k] == best` (0 if none): the same sums as
/// [`max_plus`], so its maximum is found exactly. Chunks of [`LANES`] are
/// tested whole (a branch-free test the compiler vectorises) and only the
/// chunk holding the hit is scanned element by element.
#[inline]
fn first_reaching(a: &[f64], b: &[f64], best: f64) -> usize {
    let n = a.len().min(b.len());
    let split = n / LANES * LANES;
    let chunk = a[..split]
        .chunks_exact(LANES)
        .zip(b[..split].chunks_exact(LANES))
        .position(|(x, y)| (0..LANES).fold(false, |hit, l| hit | (x[l] + y[l] == best)));
    let from = chunk.map_or(split, |c| c * LANES);
    a[from..n]
        .iter()
        .zip(&b[from..n])
        .position(|(x, y)| x + y == best)
        .map_or(0, |k| from + k)
}

/// `max_k a[k] + b[k]` and the first `k` reaching it (−∞ and 0 when empty
/// or all −∞): a vectorised max, then a scan for its first position.
#[inline]
fn max_plus_first(a: &[f64], b: &[f64]) -> (f64, usize) {
    let best = max_plus(a, b);
    (best, first_reaching(a, b, best))
}

/// [`max_plus_first`] of `(a, b)` and the max of `a + c`.
#[inline]
fn max_plus_first_and_max(a: &[f64], b: &[f64], c: &[f64]) -> ((f64, usize), f64) {
    (max_plus_first(a, b), max_plus(a, c))
}

impl Lattice {
    pub fn new(tables: Arc<LatticeTables>) -> Self {
        let (m, d) = (tables.states, tables.max_duration_frames);
        let mut lattice = Lattice {
            states: m,
            max_duration_frames: d,
            tables,
            entry_minus_sum: vec![f64::NEG_INFINITY; m * 2 * d],
            emission_sum: vec![0.0; m],
            possible_from: vec![0; m],
            frames: 0,
            log_offset: 0.0,
            open: None,
            next_emission_sum: vec![0.0; m],
            next_possible_from: vec![0; m],
            psi: vec![0.0; m],
            open_scores: vec![0.0; m],
        };
        lattice.reset();
        lattice
    }

    /// Back to before the first frame.
    pub fn reset(&mut self) {
        let d = self.max_duration_frames;
        self.entry_minus_sum.fill(f64::NEG_INFINITY);
        for (i, &log_pi) in self.tables.log_initial.iter().enumerate() {
            // Entry point s = −1, at slot 0 and its copy D; C_{−1} = 0.
            self.entry_minus_sum[i * 2 * d] = log_pi;
            self.entry_minus_sum[i * 2 * d + d] = log_pi;
        }
        self.emission_sum.fill(0.0);
        self.possible_from.fill(0);
        self.frames = 0;
        self.log_offset = 0.0;
        self.open = None;
    }

    pub fn states(&self) -> usize {
        self.states
    }

    pub fn max_duration_frames(&self) -> usize {
        self.max_duration_frames
    }

    /// Frames taken so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The best open-ended path after the latest frame taken with
    /// `open = true`; `None` before that.
    pub fn open(&self) -> Option<OpenBest> {
        self.open
    }

    /// Takes frame `t = self.frames()`. Writes, for each state `i`, the
    /// duration of the best segment of `i` ending at `t` into
    /// `duration_back[i]` and the best state to enter `i` from after `t`
    /// into `entry_from[i]`. With `open`, also finds the best path whose last
    /// segment is still open at `t` ([`Lattice::open`]) and refuses the frame
    /// ([`DecodeError::ImpossibleFrame`]) if there is none. A refused frame
    /// (bad input or impossible) leaves the state as it was.
    pub fn step(
        &mut self,
        log_emissions: &[f64],
        open: bool,
        duration_back: &mut [u32],
        entry_from: &mut [u32],
    ) -> Result<(), DecodeError> {
        let (m, d, t) = (self.states, self.max_duration_frames, self.frames);
        if log_emissions.len() != m {
            return Err(DecodeError::WrongLength {
                frame: t,
                got: log_emissions.len(),
                want: m,
            });
        }
        if let Some((state, &value)) = log_emissions
            .iter()
            .enumerate()
            .find(|(_, v)| v.is_nan() || **v == f64::INFINITY)
        {
            return Err(DecodeError::BadEmission {
                frame: t,
                state,
                value,
            });
        }
        // Window of entry points s = t − D .. t − 1 (τ = D .. 1).
        let base = (t + 1) % d;
        let window_of = |i: usize| i * 2 * d + base..i * 2 * d + base + d;
        for i in 0..PREFETCH_AHEAD.min(m) {
            prefetch(&self.entry_minus_sum[window_of(i)]);
        }
        for (i, &e) in log_emissions.iter().enumerate() {
            if i + PREFETCH_AHEAD < m {
                prefetch(&self.entry_minus_sum[window_of(i + PREFETCH_AHEAD)]);
            }
            let (sum, from) = if e == f64::NEG_INFINITY {
                (self.emission_sum[i], t + 1)
            } else {
                (self.emission_sum[i] + e, self.possible_from[i])
            };
            self.next_emission_sum[i] = sum;
            self.next_possible_from[i] = from;
            // Durations up to `longest` start after the start of the stream
            // and after the state's latest impossible frame.
            let longest = (t + 1 - from).min(d);
            let first = d - longest;
            let window = &self.entry_minus_sum[i * 2 * d + base + first..i * 2 * d + base + d];
            let durations = &self.tables.log_duration_rev[i * d + first..(i + 1) * d];
            let (best, k) = if open {
                let survival = &self.tables.log_survival_rev[i * d + first..(i + 1) * d];
                let (ending, still_open) = max_plus_first_and_max(window, durations, survival);
                self.open_scores[i] = sum + still_open;
                ending
            } else {
                max_plus_first(window, durations)
            };
            self.psi[i] = sum + best;
            duration_back[i] = (longest - k) as u32;
        }
        let open_best = if open {
            let (class, score) = self.open_scores.iter().enumerate().fold(
                (0, f64::NEG_INFINITY),
                |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) },
            );
            if score == f64::NEG_INFINITY {
                return Err(DecodeError::ImpossibleFrame { frame: t });
            }
            let longest = (t + 1 - self.next_possible_from[class]).min(d);
            let first = d - longest;
            let window =
                &self.entry_minus_sum[class * 2 * d + base + first..class * 2 * d + base + d];
            let survival = &self.tables.log_survival_rev[class * d + first..(class + 1) * d];
            Some(OpenBest {
                class,
                elapsed_frames: longest - max_plus_first(window, survival).1,
                log_score: self.log_offset + score,
            })
        } else {
            None
        };

        // The frame is taken: commit it.
        std::mem::swap(&mut self.emission_sum, &mut self.next_emission_sum);
        std::mem::swap(&mut self.possible_from, &mut self.next_possible_from);
        self.open = open_best;
        // ε_t(i) overwrites entry point t − D, which no later frame needs.
        for (i, (into, from_slot)) in self
            .tables
            .log_into
            .chunks_exact(m)
            .zip(entry_from.iter_mut())
            .enumerate()
        {
            let (entry, from) = max_plus_first(&self.psi, into);
            *from_slot = from as u32;
            let g = entry - self.emission_sum[i];
            self.entry_minus_sum[i * 2 * d + base] = g;
            self.entry_minus_sum[i * 2 * d + base + d] = g;
        }
        self.frames = t + 1;
        if self.frames % d == 0 {
            self.renormalise();
        }
        Ok(())
    }

    /// Moves the best ψ of the latest frame into the offset and restarts the
    /// emission sums at zero, leaving every path's score unchanged.
    fn renormalise(&mut self) {
        let d = self.max_duration_frames;
        let level = self.psi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let level = if level.is_finite() { level } else { 0.0 };
        for (i, sum) in self.emission_sum.iter_mut().enumerate() {
            let shift = *sum - level;
            for g in &mut self.entry_minus_sum[i * 2 * d..(i + 1) * 2 * d] {
                *g += shift;
            }
            *sum = 0.0;
        }
        self.log_offset += level;
    }
}

/// Walks the best path back from `open` (its open segment ends at
/// `last_frame`), calling `segment(class, start_frame, duration_frames)` from
/// the last segment backwards until one starts at or before `stop_frame`.
/// `back(s)` gives the `duration_back` and `entry_from` rows of frame `s`;
/// only frames `s ≥ stop_frame` are asked for.
pub(super) fn trace_back<'a>(
    open: OpenBest,
    last_frame: usize,
    stop_frame: usize,
    back: impl Fn(usize) -> (&'a [u32], &'a [u32]),
    mut segment: impl FnMut(usize, usize, usize),
) {
    let (mut class, mut end, mut duration) = (open.class, last_frame, open.elapsed_frames);
    loop {
        debug_assert!(duration >= 1 && duration <= end + 1);
        let start = end + 1 - duration;
        segment(class, start, duration);
        if start <= stop_frame {
            return;
        }
        let s = start - 1;
        let (durations, entries) = back(s);
        class = entries[class] as usize;
        duration = durations[class] as usize;
        end = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array1, Array2, ArrayView2};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn max_plus_reductions_match_a_plain_loop() {
        let mut x = 0.37f64;
        let mut next = || {
            x = (x * 3.9 * (1.0 - x)).clamp(1e-9, 1.0 - 1e-9);
            x
        };
        for n in 0..40 {
            let a: Vec<f64> = (0..n)
                .map(|_| {
                    if next() < 0.2 {
                        f64::NEG_INFINITY
                    } else {
                        next()
                    }
                })
                .collect();
            // Repeated values, so that ties occur.
            let b: Vec<f64> = (0..n).map(|_| -(next() * 4.0).round()).collect();
            let c: Vec<f64> = (0..n).map(|_| -next()).collect();
            let plain = |b: &[f64]| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| x + y)
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let (best, k) = max_plus_first(&a, &b);
            assert_eq!(best, plain(&b), "n = {n}");
            if best > f64::NEG_INFINITY {
                assert_eq!(a[k] + b[k], best);
                assert!((0..k).all(|j| a[j] + b[j] < best), "n = {n}: not the first");
            } else {
                assert_eq!(k, 0);
            }
            let (fused, other) = max_plus_first_and_max(&a, &b, &c);
            assert_eq!(fused, (best, k));
            assert_eq!(other, plain(&c));
        }
    }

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
        fn best_duration(
            &self,
            table: ArrayView2<'_, f64>,
            i: usize,
            longest: usize,
        ) -> (f64, usize) {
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
            if (t + 1) % d == 0 {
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
        ]
        .iter()
        .cycle()
        .take(45)
        .enumerate()
        {
            let uniform = case % 3 == 0;
            let hsmm = random_hsmm(&mut rng, m, d, uniform);
            let mut lattice = Lattice::new(Arc::new(LatticeTables::new(&hsmm)));
            let mut reference = Reference::new(&hsmm);
            let frames = [d.saturating_sub(1).max(1), 2 * d + 3, 6 * d + 1][case % 3];
            let impossible = [0.0, 0.1, 0.4][case / 3 % 3];
            let (mut duration_back, mut entry_from) = (vec![0; m], vec![0; m]);
            for t in 0..frames {
                let e: Vec<f64> = (0..m)
                    .map(|_| match rng.random::<f64>() {
                        p if p < impossible => f64::NEG_INFINITY,
                        // Whole numbers, so that sums tie.
                        _ if uniform => -(4.0 * rng.random::<f64>()).round(),
                        _ => -5.0 * rng.random::<f64>(),
                    })
                    .collect();
                let open = case % 2 == 0 || t % 3 == 0 || t + 1 == frames;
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
        }
        assert!(refused > 0, "no refused frame was tested");
    }
}
