//! The recursion of eq. (2) that both decoders run, one frame at a time, in
//! O(M² + M·D) per frame and O(M·D) memory: a ring of the last D entering
//! scores and the running emission sums (see the parent module for the
//! formulation). Backpointers are written into buffers the caller owns,
//! so the offline decoder keeps all of them and the streaming one a window.
//!
//! **Reading only what can matter.** With hundreds of streams a stream's
//! ring is cold, and reading all of it (D × M scores, 64 KB at the paper's
//! size) every frame would dominate the decoder's time. So the ring is kept
//! in *slot tiles* (`tables.rs`, `tiles.rs`): [`TILE_SLOTS`] consecutive entry points of one state in
//! one cache line, with each tile's maximum per state kept beside it (as an
//! f32 rounded up: an upper bound, in half the cache lines). A
//! tile is read only if its maximum plus the largest log d (or log S) over
//! the durations it covers reaches both a floor (a sum some entry point is
//! known to give: the newest one and the latest best one) and the state's
//! running maximum; otherwise no sum in it can be the maximum or tie it
//! (rounding is monotonic, so no sum exceeds its bound). The one tile the
//! window starts in (split between the oldest and the newest entry
//! points) is always read. Trained duration pmfs are peaked, so most
//! tiles are skipped. The lines that pass the floors are fetched in one
//! burst before any is read.
//!
//! A state's durations are cut at its latest −∞ emission by setting its
//! older entries to −∞ rather than by shortening its window: −∞ entries
//! never reach a maximum, so the result is the same. The same sums as a
//! plain loop, so the same results bit for bit (tested against one).

use std::sync::Arc;

use multiversion::multiversion;

use super::error::DecodeError;
use super::tables::{LatticeTables, TILE_SLOTS};
use super::tiles::{
    enter_block, fold_max, max_of_sums, passing, plan_pieces, prefetch, push_passing, reaches,
    tree_max, upper_f32, Piece, BLOCK,
};

/// No entry point in [`Lattice::last_best_entry`].
const NO_ENTRY: usize = usize::MAX;

/// The best path over the frames seen so far, ending in a segment still open
/// at the latest frame (scored with the survival function).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct OpenBest {
    pub class: usize,
    /// Frames the open segment has lasted, including the latest one.
    pub elapsed_frames: usize,
    pub log_score: f64,
}

#[derive(Clone, Debug)]
pub(super) struct Lattice {
    states: usize,
    max_duration_frames: usize,
    tables: Arc<LatticeTables>,
    /// `ε_s(i) − C_s(i)` for the last D entry points `s` (`s = −1` is the
    /// start, entered with log π): entry point `s` is slot `p = (s + 1) mod
    /// D`, at `[((p / TILE_SLOTS)·M + i)·TILE_SLOTS + p % TILE_SLOTS]`.
    /// Entry points before the stream and, for each state, before its
    /// latest −∞ emission are −∞, as are a short last tile's unused slots.
    ring: Vec<f64>,
    /// `[k·M + i]`: the max of slot tile `k` of state `i`, rounded up to
    /// f32 ([`upper_f32`]): every frame reads all of it, so half the lines
    /// of f64; a bound no lower than the max skips only tiles the max would.
    tile_max: Vec<f32>,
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
    /// The newest entry point's `ε − C`, a copy kept contiguous (the ring
    /// has it one cache line per state) for the floors.
    newest: Vec<f64>,
    /// The latest best entry point of each state: its `ε − C` (changed
    /// with the ring) and which it is (`s + 1`, or [`NO_ENTRY`]).
    last_best: Vec<f64>,
    last_best_entry: Vec<usize>,
    /// Sums some entry point gives, per state (ending, open).
    floor_end: Vec<f64>,
    floor_open: Vec<f64>,
    /// The lower of the two.
    floor_lower: Vec<f64>,
    /// The first window row of the first piece where each state's best
    /// ending (open) score is reached (−1 if none).
    best_at: Vec<f64>,
    open_at: Vec<f64>,
    /// This frame's pieces of the window.
    pieces: Vec<Piece>,
    /// (piece, state) of every tile that reaches its state's floor, the
    /// first of them (as many as could).
    candidates: Vec<(u32, u32)>,
    /// Tile lines read so far, to test that tiles are skipped.
    #[cfg(test)]
    lines_read: usize,
}

impl Lattice {
    pub fn new(tables: Arc<LatticeTables>) -> Self {
        let (m, d) = (tables.states, tables.max_duration_frames);
        let tiles = d.div_ceil(TILE_SLOTS);
        let mut lattice = Lattice {
            states: m,
            max_duration_frames: d,
            tables,
            ring: vec![f64::NEG_INFINITY; tiles * m * TILE_SLOTS],
            tile_max: vec![f32::NEG_INFINITY; tiles * m],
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
            newest: vec![0.0; m],
            last_best: vec![0.0; m],
            last_best_entry: vec![NO_ENTRY; m],
            floor_end: vec![0.0; m],
            floor_open: vec![0.0; m],
            floor_lower: vec![0.0; m],
            best_at: vec![0.0; m],
            open_at: vec![0.0; m],
            pieces: Vec::with_capacity(tiles + 1),
            candidates: vec![(0, 0); tiles * m],
            #[cfg(test)]
            lines_read: 0,
        };
        lattice.reset();
        lattice
    }

    /// Back to before the first frame.
    pub fn reset(&mut self) {
        self.ring.fill(f64::NEG_INFINITY);
        // Entry point s = −1, slot 0; C_{−1} = 0.
        self.newest.copy_from_slice(&self.tables.log_initial);
        self.write_newest(0);
        self.emission_sum.fill(0.0);
        self.possible_from.fill(0);
        self.last_best_entry.fill(NO_ENTRY);
        self.frames = 0;
        self.log_offset = 0.0;
        self.open = None;
        self.refresh_tiles();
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

    /// Writes `newest` into `slot` of the ring.
    fn write_newest(&mut self, slot: usize) {
        for (i, &g) in self.newest.iter().enumerate() {
            self.ring[Self::ring_index(self.states, slot, i)] = g;
        }
    }

    #[inline(always)]
    fn ring_index(m: usize, slot: usize, i: usize) -> usize {
        ((slot / TILE_SLOTS) * m + i) * TILE_SLOTS + slot % TILE_SLOTS
    }

    /// State `i`'s entries from window row `r` (of the window starting at
    /// slot `base`) to the end of that row's tile.
    #[inline(always)]
    fn line_from(ring: &[f64], m: usize, d: usize, base: usize, r: usize, i: usize) -> &[f64] {
        let slot = if base + r >= d {
            base + r - d
        } else {
            base + r
        };
        let at = Self::ring_index(m, slot, i);
        &ring[at..(at / TILE_SLOTS + 1) * TILE_SLOTS]
    }

    /// Recomputes tile `k`'s maxima from the ring.
    fn refresh_tile(&mut self, k: usize) {
        let m = self.states;
        let lines = &self.ring[k * m * TILE_SLOTS..(k + 1) * m * TILE_SLOTS];
        for (max, line) in self.tile_max[k * m..(k + 1) * m]
            .iter_mut()
            .zip(lines.chunks_exact(TILE_SLOTS))
        {
            *max = upper_f32(tree_max(line.try_into().expect("a tile's line")));
        }
    }

    fn refresh_tiles(&mut self) {
        for k in 0..self.max_duration_frames.div_ceil(TILE_SLOTS) {
            self.refresh_tile(k);
        }
    }

    /// The window maxima of states `0..M` into `psi`, `duration_back` and
    /// (with `OPEN`) `still_open`, over the window that starts at slot
    /// `base`, in window order (oldest entry point first, so that a tie
    /// keeps the longest duration). Whole slot tiles are read only if they
    /// can reach the maximum (module doc), so the result is what reading
    /// every tile gives.
    // Inlined into `step`, so its AVX2 build covers the scan.
    #[inline(always)]
    fn scan<const OPEN: bool>(&mut self, base: usize, duration_back: &mut [u32]) {
        let (m, t, d) = (self.states, self.frames, self.max_duration_frames);
        let Lattice {
            tables,
            ring,
            tile_max,
            psi,
            still_open,
            newest,
            last_best,
            last_best_entry,
            floor_end,
            floor_open,
            floor_lower,
            best_at,
            open_at,
            pieces,
            candidates,
            next_possible_from,
            #[cfg(test)]
            lines_read,
            ..
        } = self;
        let (durations, survival) = (&tables.log_duration[..], &tables.log_survival[..]);
        psi.fill(f64::NEG_INFINITY);
        still_open.fill(f64::NEG_INFINITY);
        // No piece yet: a state none of whose sums is finite keeps it.
        best_at.fill(-1.0);
        open_at.fill(-1.0);
        // Floors: the newest entry point (τ = 1, row D − 1) and the latest
        // best one, if still in the window.
        for i in 0..m {
            let dur = LatticeTables::from_row(durations, d, i, 0);
            let surv = LatticeTables::from_row(survival, d, i, 0);
            floor_end[i] = newest[i] + dur[d - 1];
            floor_open[i] = newest[i] + surv[d - 1];
            let tau = (t + 1).saturating_sub(last_best_entry[i]);
            if (1..=d).contains(&tau) {
                floor_end[i] = floor_end[i].max(last_best[i] + dur[d - tau]);
                floor_open[i] = floor_open[i].max(last_best[i] + surv[d - tau]);
            }
            floor_lower[i] = floor_end[i].min(floor_open[i]);
        }
        // The tiles that reach a floor, fetched in one burst.
        plan_pieces(pieces, base, d);
        let mut found = 0;
        for (n, p) in pieces.iter().enumerate() {
            let Some(k) = p.tile else {
                for i in 0..m {
                    prefetch(&Self::line_from(ring, m, d, base, p.start_row, i)[0]);
                }
                continue;
            };
            // A superset of the tiles that reach either floor: each is
            // tested exactly when it is read.
            let maxima = &tile_max[k * m..(k + 1) * m];
            let rows = p.start_row * m..(p.start_row + 1) * m;
            let (table_max, floor) = if OPEN {
                (&tables.log_either_max[rows], &floor_lower[..])
            } else {
                (&tables.log_duration_max[rows], &floor_end[..])
            };
            let first = found;
            let full = m / BLOCK * BLOCK;
            for i0 in (0..full).step_by(BLOCK) {
                let passing = passing::<BLOCK>(maxima, table_max, floor, i0);
                found = push_passing(candidates, found, n, i0, passing);
            }
            for i in full..m {
                let passing = passing::<1>(maxima, table_max, floor, i);
                found = push_passing(candidates, found, n, i, passing);
            }
            for &(_, i) in &candidates[first..found] {
                prefetch(&ring[(k * m + i as usize) * TILE_SLOTS]);
            }
        }
        let candidates = &candidates[..found];

        let mut next = 0;
        for (n, p) in pieces.iter().enumerate() {
            let at = p.start_row as f64;
            let Some(k) = p.tile else {
                // An end of the tile the window starts in: every row.
                for i in 0..m {
                    let line = &Self::line_from(ring, m, d, base, p.start_row, i)[..p.rows];
                    let dur = LatticeTables::from_row(durations, d, i, p.start_row);
                    let surv = LatticeTables::from_row(survival, d, i, p.start_row);
                    for ((&g, &dur), &surv) in line.iter().zip(dur).zip(surv) {
                        fold_max(&mut psi[i], &mut best_at[i], g + dur, at);
                        if OPEN {
                            fold_max(&mut still_open[i], &mut open_at[i], g + surv, at);
                        }
                    }
                }
                continue;
            };
            let dmax = &tables.log_duration_max[p.start_row * m..(p.start_row + 1) * m];
            let smax = &tables.log_survival_max[p.start_row * m..(p.start_row + 1) * m];
            while let Some(&(c, i)) = candidates.get(next) {
                if c as usize != n {
                    break;
                }
                next += 1;
                let i = i as usize;
                let max = f64::from(tile_max[k * m + i]);
                if !(reaches(max + dmax[i], floor_end[i], psi[i])
                    || (OPEN && reaches(max + smax[i], floor_open[i], still_open[i])))
                {
                    continue;
                }
                #[cfg(test)]
                {
                    *lines_read += 1;
                }
                let line = &ring[(k * m + i) * TILE_SLOTS..(k * m + i + 1) * TILE_SLOTS];
                let dur = LatticeTables::from_row(durations, d, i, p.start_row);
                fold_max(&mut psi[i], &mut best_at[i], max_of_sums(line, dur), at);
                if OPEN {
                    let surv = LatticeTables::from_row(survival, d, i, p.start_row);
                    fold_max(
                        &mut still_open[i],
                        &mut open_at[i],
                        max_of_sums(line, surv),
                        at,
                    );
                }
            }
        }
        // The longest duration reaching the best: the first row reaching it
        // in the first piece that does (its line is still in the cache).
        for (i, back) in duration_back.iter_mut().enumerate() {
            let at = best_at[i];
            *back = if at < 0.0 {
                (t + 1 - next_possible_from[i]).min(d) as u32
            } else {
                let first_row = at as usize;
                let line = Self::line_from(ring, m, d, base, first_row, i);
                let dur = LatticeTables::from_row(durations, d, i, first_row);
                let j = line
                    .iter()
                    .zip(dur)
                    .take(d - first_row)
                    .position(|(&g, &dur)| g + dur == psi[i])
                    .expect("a piece's maximum is one of its sums");
                let r = first_row + j;
                (last_best[i], last_best_entry[i]) = (line[j], t + 1 + r - d);
                (d - r) as u32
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
        step_lattice(self, log_emissions, open, duration_back, entry_from)
    }

    #[inline(always)]
    fn step_inline(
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
        // Window of entry points s = t − D .. t − 1 (τ = D .. 1), slots
        // `base, base + 1, …` mod D.
        let base = (t + 1) % d;
        if open {
            self.scan::<true>(base, duration_back);
        } else {
            self.scan::<false>(base, duration_back);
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
            // The first row reaching the class's open maximum, in the first
            // piece that does: finite, so not one of the −∞ entries.
            let still = self.still_open[class];
            let first_row = self.open_at[class] as usize;
            let line = Self::line_from(&self.ring, m, d, base, first_row, class);
            let survival = LatticeTables::from_row(&self.tables.log_survival, d, class, first_row);
            let j = line
                .iter()
                .zip(survival)
                .take(d - first_row)
                .position(|(&g, &s)| g + s == still)
                .expect("the open maximum is one of its piece's sums");
            Some(OpenBest {
                class,
                elapsed_frames: d - first_row - j,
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
            for line in self.ring.chunks_exact_mut(TILE_SLOTS).skip(i).step_by(m) {
                line.fill(f64::NEG_INFINITY);
            }
            for max in self.tile_max.iter_mut().skip(i).step_by(m) {
                *max = f32::NEG_INFINITY;
            }
            self.last_best_entry[i] = NO_ENTRY;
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
        for ((newest, &entry), &sum) in self
            .newest
            .iter_mut()
            .zip(entry.iter())
            .zip(&self.emission_sum)
        {
            *newest = entry - sum;
        }
        self.write_newest(base);
        self.refresh_tile(base / TILE_SLOTS);
        self.frames = t + 1;
        if self.frames.is_multiple_of(d) {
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
        for (n, line) in self.ring.chunks_exact_mut(TILE_SLOTS).enumerate() {
            let sum = self.emission_sum[n % m];
            for g in line {
                *g += sum - level;
            }
        }
        for g in [&mut self.newest, &mut self.last_best] {
            for (g, &sum) in g.iter_mut().zip(&self.emission_sum) {
                *g += sum - level;
            }
        }
        self.emission_sum.fill(0.0);
        self.log_offset += level;
        self.refresh_tiles();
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

/// [`Lattice::step`], compiled for AVX2 as well and chosen when the CPU
/// has it (see the crate doc: the same results bit for bit).
#[multiversion(targets("x86_64+avx2"))]
fn step_lattice(
    l: &mut Lattice,
    log_emissions: &[f64],
    open: bool,
    duration_back: &mut [u32],
    entry_from: &mut [u32],
) -> Result<(), DecodeError> {
    l.step_inline(log_emissions, open, duration_back, entry_from)
}

#[cfg(test)]
mod tests;
