//! The recursion of eq. (2) that both decoders run, one frame at a time, in
//! O(M² + M·D) per frame and O(M·D) memory: ring buffers of the last D
//! entering scores and the running emission sums (see the parent module for
//! the formulation). Backpointers are written into buffers the caller owns,
//! so the offline decoder keeps all of them and the streaming one a window.
//!
//! The ring is entry-point-major, one row of M states per entry point, so
//! the D × M window a frame reads is one contiguous block, read in order a
//! tile of rows at a time with the next tiles prefetched (with hundreds of
//! streams a stream's lattice is cold), and the max over durations runs
//! across states, a few at a time in registers; the first duration reaching
//! a state's max is then looked for in the one tile that holds it. A state's
//! durations are cut at its latest −∞ emission by setting its older entries
//! to −∞ rather than by shortening its window: −∞ entries never reach a
//! maximum, so the result is the same. The same sums as a plain loop, so
//! the same results bit for bit (tested against one).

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
    /// log a_ji at `[j·M + i]`.
    log_transition: Vec<f64>,
    /// log d_i(τ) at `[(D − τ)·M + i]`: row `k` lines up with row `k` of the
    /// window of entry scores (oldest entry point = longest duration first).
    log_duration_rev: Vec<f64>,
    /// log S_i(τ), laid out like `log_duration_rev`.
    log_survival_rev: Vec<f64>,
}

impl LatticeTables {
    pub fn new(hsmm: &Hsmm) -> Self {
        let m = hsmm.states();
        let d = hsmm.max_duration_frames();
        let reversed = |table: ndarray::ArrayView2<'_, f64>| -> Vec<f64> {
            (0..d)
                .rev()
                .flat_map(|c| (0..m).map(move |i| table[[i, c]]))
                .collect()
        };
        LatticeTables {
            states: m,
            max_duration_frames: d,
            log_initial: hsmm.log_initial().to_vec(),
            log_transition: hsmm.log_transition().iter().copied().collect(),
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
    /// start, entered with log π), 2D rows of M: entry point `s` is row
    /// `p = (s + 1) mod D` and again row `p + D`, so the window of the last
    /// D entry points is one contiguous block. Entry points before the
    /// stream and, for each state, before its latest −∞ emission are −∞.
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
    /// `max_τ [ε_{t−τ}(i) − C_{t−τ}(i) + log S_i(τ)]` of the latest frame.
    still_open: Vec<f64>,
    /// ε_t(i) of the latest frame.
    entry: Vec<f64>,
    /// The first tile of [`TILE_ROWS`] window rows where each state's best
    /// ending score is reached (−1 if none).
    best_tile: Vec<f64>,
}

/// States whose maxima are kept in registers at once (in 2-wide SSE2
/// vectors): their best ending and open scores over a tile, or their best
/// entering score and where from. 8 was no faster.
const BLOCK: usize = 4;

/// Window rows scanned for every block of states before the next rows: the
/// window is read in order, while a block's maxima stay in registers over a
/// tile's rows.
const TILE_ROWS: usize = 8;

/// Tiles ahead whose rows are fetched into the cache while the current
/// tile is scanned: at 500 interleaved sessions the pipeline took 37–38 µs
/// per frame with it, 41–43 µs without (the hardware prefetcher alone),
/// though a single warm stream is 1 µs slower with it.
const PREFETCH_TILES: usize = 2;

/// Asks for every cache line of `rows` to be loaded (a hint: no effect on
/// results).
#[inline(always)]
fn prefetch(rows: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    for line in rows.chunks(8) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of x86_64, and a prefetch is a hint that never
        // faults or changes memory.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(line.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = rows;
}

/// Per lane, the running max of the values taken and the tag of the first
/// one reaching it: each value is compared with `>`, so a later tie keeps
/// the earlier tag. Max is exact in any order, as no NaN reaches here.
struct MaxFirst<const B: usize> {
    best: [f64; B],
    at: [f64; B],
}

impl<const B: usize> MaxFirst<B> {
    #[inline(always)]
    fn take(&mut self, values: [f64; B], tag: f64) {
        for ((best, at), &v) in self.best.iter_mut().zip(&mut self.at).zip(&values) {
            let better = v > *best;
            *at = if better { tag } else { *at };
            *best = if better { v } else { *best };
        }
    }
}

/// Lanes `i0..i0 + B` of `v`.
#[inline(always)]
fn lanes<const B: usize>(v: &[f64], i0: usize) -> [f64; B] {
    v[i0..i0 + B].try_into().expect("B lanes")
}

/// Over a tile of window rows, for states `i0..i0 + B`: the max of entry +
/// log d and, with `OPEN`, of entry + log S (−∞ without).
#[inline(always)]
fn tile_max<const B: usize, const OPEN: bool>(
    rows: &[f64],
    durations: &[f64],
    survival: &[f64],
    m: usize,
    i0: usize,
) -> ([f64; B], [f64; B]) {
    let mut ending = [f64::NEG_INFINITY; B];
    let mut still = [f64::NEG_INFINITY; B];
    for ((g, dur), surv) in rows
        .chunks_exact(m)
        .zip(durations.chunks_exact(m))
        .zip(survival.chunks_exact(m))
    {
        let g: [f64; B] = lanes(g, i0);
        let dur: [f64; B] = lanes(dur, i0);
        for l in 0..B {
            let v = g[l] + dur[l];
            ending[l] = if v > ending[l] { v } else { ending[l] };
        }
        if OPEN {
            let surv: [f64; B] = lanes(surv, i0);
            for l in 0..B {
                let v = g[l] + surv[l];
                still[l] = if v > still[l] { v } else { still[l] };
            }
        }
    }
    (ending, still)
}

/// Folds tile `k`'s maxima of states `i0..i0 + B` into the window's:
/// `best` and the first tile reaching it, `best_tile`; `still`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn scan_block<const B: usize, const OPEN: bool>(
    rows: &[f64],
    durations: &[f64],
    survival: &[f64],
    m: usize,
    i0: usize,
    k: usize,
    best: &mut [f64],
    best_tile: &mut [f64],
    still: &mut [f64],
) {
    let (ending, still_open) = tile_max::<B, OPEN>(rows, durations, survival, m, i0);
    let mut window = MaxFirst::<B> {
        best: lanes(best, i0),
        at: lanes(best_tile, i0),
    };
    window.take(ending, k as f64);
    best[i0..i0 + B].copy_from_slice(&window.best);
    best_tile[i0..i0 + B].copy_from_slice(&window.at);
    if OPEN {
        let mut s: [f64; B] = lanes(still, i0);
        for l in 0..B {
            s[l] = if still_open[l] > s[l] {
                still_open[l]
            } else {
                s[l]
            };
        }
        still[i0..i0 + B].copy_from_slice(&s);
    }
}

/// For states `i0..i0 + B`: `ε(i) = max_j ψ(j) + log a_ji` (into
/// `entry`) and the first `j` reaching it, 0 if none is finite (into
/// `from`).
#[inline(always)]
fn enter_block<const B: usize>(
    psi: &[f64],
    log_transition: &[f64],
    i0: usize,
    entry: &mut [f64],
    from: &mut [u32],
) {
    let m = psi.len();
    let mut best = MaxFirst::<B> {
        best: [f64::NEG_INFINITY; B],
        at: [0.0; B],
    };
    for (j, (&p, a)) in psi.iter().zip(log_transition.chunks_exact(m)).enumerate() {
        let a: [f64; B] = lanes(a, i0);
        best.take(std::array::from_fn(|l| p + a[l]), j as f64);
    }
    entry[i0..i0 + B].copy_from_slice(&best.best);
    for (f, &v) in from[i0..i0 + B].iter_mut().zip(&best.at) {
        *f = v as u32;
    }
}

impl Lattice {
    pub fn new(tables: Arc<LatticeTables>) -> Self {
        let (m, d) = (tables.states, tables.max_duration_frames);
        let mut lattice = Lattice {
            states: m,
            max_duration_frames: d,
            tables,
            entry_minus_sum: vec![f64::NEG_INFINITY; 2 * d * m],
            emission_sum: vec![0.0; m],
            possible_from: vec![0; m],
            frames: 0,
            log_offset: 0.0,
            open: None,
            next_emission_sum: vec![0.0; m],
            next_possible_from: vec![0; m],
            psi: vec![0.0; m],
            still_open: vec![0.0; m],
            entry: vec![0.0; m],
            best_tile: vec![0.0; m],
        };
        lattice.reset();
        lattice
    }

    /// Back to before the first frame.
    pub fn reset(&mut self) {
        let (m, d) = (self.states, self.max_duration_frames);
        self.entry_minus_sum.fill(f64::NEG_INFINITY);
        // Entry point s = −1, at row 0 and its copy D; C_{−1} = 0.
        for row in [0, d] {
            self.entry_minus_sum[row * m..(row + 1) * m].copy_from_slice(&self.tables.log_initial);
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

    /// The window maxima of states `0..M` into `psi`, `duration_back` and
    /// (with `OPEN`) `still_open`, [`BLOCK`] states at a time.
    fn scan<const OPEN: bool>(
        &mut self,
        window: std::ops::Range<usize>,
        duration_back: &mut [u32],
    ) {
        let (m, t, d) = (self.states, self.frames, self.max_duration_frames);
        self.psi.fill(f64::NEG_INFINITY);
        self.still_open.fill(f64::NEG_INFINITY);
        // No tile yet: a state none of whose sums is finite keeps it.
        self.best_tile.fill(-1.0);
        let tile = TILE_ROWS * m;
        let full = m / BLOCK * BLOCK;
        let window = &self.entry_minus_sum[window];
        let durations = &self.tables.log_duration_rev;
        prefetch(&window[..window.len().min(PREFETCH_TILES * tile)]);
        for (k, ((rows, durations), survival)) in window
            .chunks(tile)
            .zip(durations.chunks(tile))
            .zip(self.tables.log_survival_rev.chunks(tile))
            .enumerate()
        {
            if let Some(ahead) = window.chunks(tile).nth(k + PREFETCH_TILES) {
                prefetch(ahead);
            }
            let (best, best_tile, still) =
                (&mut self.psi, &mut self.best_tile, &mut self.still_open);
            for i0 in (0..full).step_by(BLOCK) {
                scan_block::<BLOCK, OPEN>(
                    rows, durations, survival, m, i0, k, best, best_tile, still,
                );
            }
            for i in full..m {
                scan_block::<1, OPEN>(rows, durations, survival, m, i, k, best, best_tile, still);
            }
        }
        // The longest duration reaching the best: the first row reaching it
        // in the first tile that does (the window is still in the cache).
        for (i, back) in duration_back.iter_mut().enumerate() {
            let tile_k = self.best_tile[i];
            *back = if tile_k < 0.0 {
                (t + 1 - self.next_possible_from[i]).min(d) as u32
            } else {
                let first_row = tile_k as usize * TILE_ROWS;
                let rows = first_row * m..((first_row + TILE_ROWS).min(d)) * m;
                let r = window[rows.clone()]
                    .chunks_exact(m)
                    .zip(durations[rows].chunks_exact(m))
                    .position(|(g, dur)| g[i] + dur[i] == self.psi[i])
                    .expect("a tile's maximum is one of its sums");
                (d - first_row - r) as u32
            };
        }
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
        for (i, &e) in log_emissions.iter().enumerate() {
            (self.next_emission_sum[i], self.next_possible_from[i]) = if e == f64::NEG_INFINITY {
                (self.emission_sum[i], t + 1)
            } else {
                (self.emission_sum[i] + e, self.possible_from[i])
            };
        }
        // Window of entry points s = t − D .. t − 1 (τ = D .. 1), rows
        // `base..base + D`.
        let base = (t + 1) % d;
        let window = base * m..(base + d) * m;
        if open {
            self.scan::<true>(window.clone(), duration_back);
        } else {
            self.scan::<false>(window.clone(), duration_back);
        }
        for (i, &e) in log_emissions.iter().enumerate() {
            if e == f64::NEG_INFINITY {
                // No segment of `i` can end at `t`: its entries before `t`
                // are still in the ring, set to −∞ when the frame is taken.
                self.psi[i] = f64::NEG_INFINITY;
                self.still_open[i] = f64::NEG_INFINITY;
                duration_back[i] = 0;
            } else {
                self.psi[i] += self.next_emission_sum[i];
            }
        }
        let open_best = if open {
            let (class, score) = self
                .still_open
                .iter()
                .zip(&self.next_emission_sum)
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, (&s, &c))| {
                    let v = c + s;
                    if v > bv {
                        (i, v)
                    } else {
                        (bi, bv)
                    }
                });
            if score == f64::NEG_INFINITY {
                return Err(DecodeError::ImpossibleFrame { frame: t });
            }
            // The first row reaching the class's open maximum: finite, so
            // not one of the −∞ entries.
            let still = self.still_open[class];
            let k = self.entry_minus_sum[window]
                .chunks_exact(m)
                .zip(self.tables.log_survival_rev.chunks_exact(m))
                .position(|(g, s)| g[class] + s[class] == still)
                .expect("the open maximum is one of the window's sums");
            Some(OpenBest {
                class,
                elapsed_frames: d - k,
                log_score: self.log_offset + score,
            })
        } else {
            None
        };

        // The frame is taken: commit it.
        std::mem::swap(&mut self.emission_sum, &mut self.next_emission_sum);
        std::mem::swap(&mut self.possible_from, &mut self.next_possible_from);
        self.open = open_best;
        for (i, _) in log_emissions
            .iter()
            .enumerate()
            .filter(|(_, &e)| e == f64::NEG_INFINITY)
        {
            for row in self.entry_minus_sum.chunks_exact_mut(m) {
                row[i] = f64::NEG_INFINITY;
            }
        }
        // ε_t(i) overwrites entry point t − D, which no later frame needs.
        let full = m / BLOCK * BLOCK;
        let entry = &mut self.entry;
        for i0 in (0..full).step_by(BLOCK) {
            enter_block::<BLOCK>(
                &self.psi,
                &self.tables.log_transition,
                i0,
                entry,
                entry_from,
            );
        }
        for i in full..m {
            enter_block::<1>(&self.psi, &self.tables.log_transition, i, entry, entry_from);
        }
        for (i, (&entry, &sum)) in entry.iter().zip(&self.emission_sum).enumerate() {
            let g = entry - sum;
            self.entry_minus_sum[base * m + i] = g;
            self.entry_minus_sum[(base + d) * m + i] = g;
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
        let m = self.states;
        let level = self.psi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let level = if level.is_finite() { level } else { 0.0 };
        for row in self.entry_minus_sum.chunks_exact_mut(m) {
            for (g, &sum) in row.iter_mut().zip(&self.emission_sum) {
                *g += sum - level;
            }
        }
        self.emission_sum.fill(0.0);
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
            (40, 200),
        ]
        .iter()
        .cycle()
        .take(50)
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
