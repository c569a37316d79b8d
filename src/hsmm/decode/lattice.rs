//! The recursion of eq. (2) that both decoders run, one frame at a time, in
//! O(M² + M·D) per frame and O(M·D) memory: a ring of the last D entering
//! scores and the running emission sums (see the parent module for the
//! formulation). Backpointers are written into buffers the caller owns,
//! so the offline decoder keeps all of them and the streaming one a window.
//!
//! **Reading only what can matter.** With hundreds of streams a stream's
//! ring is cold, and reading all of it (D × M scores, 64 KB at the paper's
//! size) every frame was most of the decoder's time. So the ring is kept
//! in *slot tiles*: [`TILE_SLOTS`] consecutive entry points of one state in
//! one cache line, with each tile's maximum per state kept beside it (as an
//! f32 rounded up: an upper bound, in half the cache lines). A
//! tile is read only if its maximum plus the largest log d (or log S) over
//! the durations it covers reaches both a floor (a sum some entry point is
//! known to give: the newest one and the latest best one) and the state's
//! running maximum; otherwise no sum in it can be the maximum or tie it
//! (rounding is monotonic, so no sum exceeds its bound). The one tile the
//! window starts in (split between the oldest and the newest entry
//! points) is always read. Trained duration pmfs are peaked, so most
//! tiles are skipped: on the default model (`synth` on the shipped speech
//! file) 4–5 % of the other tiles' lines are read. The lines that pass the
//! floors are fetched in one burst before any is read.
//!
//! A state's durations are cut at its latest −∞ emission by setting its
//! older entries to −∞ rather than by shortening its window: −∞ entries
//! never reach a maximum, so the result is the same. The same sums as a
//! plain loop, so the same results bit for bit (tested against one).

use std::sync::Arc;

use multiversion::multiversion;

use super::DecodeError;
use crate::hsmm::Hsmm;

/// Entry points per slot tile: one cache line of f64.
const TILE_SLOTS: usize = 8;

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

/// The model's side of the recursion, laid out for it: read-only, so one
/// copy serves every stream of a model ([`super::DecoderTables`]).
///
/// Window row `r` (0 ..D) is the entry point `D − r` frames back, so
/// duration τ = D − r; the tables are indexed by window row.
#[derive(Debug)]
pub(super) struct LatticeTables {
    states: usize,
    max_duration_frames: usize,
    log_initial: Vec<f64>,
    /// log a_ji at `[j·M + i]`.
    log_transition: Vec<f64>,
    /// log d_i(D − r) at `[i·(D + TILE_SLOTS) + r]`, −∞ past row D − 1 (a
    /// short last tile's unused slots read it).
    log_duration: Vec<f64>,
    /// log S_i(D − r), laid out like `log_duration`.
    log_survival: Vec<f64>,
    /// `[r·M + i]`: the max of `log_duration` over rows `r .. r +
    /// TILE_SLOTS` of state `i` (fewer at the end).
    log_duration_max: Vec<f64>,
    /// The same for `log_survival`.
    log_survival_max: Vec<f64>,
    /// The larger of the two: one test finds every tile that may reach
    /// either maximum.
    log_either_max: Vec<f64>,
}

impl LatticeTables {
    pub fn new(hsmm: &Hsmm) -> Self {
        let m = hsmm.states();
        let d = hsmm.max_duration_frames();
        let by_state = |table: ndarray::ArrayView2<'_, f64>| -> Vec<f64> {
            (0..m)
                .flat_map(|i| {
                    (0..d + TILE_SLOTS).map(move |r| {
                        if r < d {
                            table[[i, d - r - 1]]
                        } else {
                            f64::NEG_INFINITY
                        }
                    })
                })
                .collect()
        };
        let tile_max = |by_state: &[f64]| -> Vec<f64> {
            (0..d)
                .flat_map(|r| {
                    (0..m).map(move |i| {
                        by_state[i * (d + TILE_SLOTS) + r
                            ..i * (d + TILE_SLOTS) + (r + TILE_SLOTS).min(d)]
                            .iter()
                            .copied()
                            .fold(f64::NEG_INFINITY, f64::max)
                    })
                })
                .collect()
        };
        let log_duration = by_state(hsmm.log_duration());
        let log_survival = by_state(hsmm.log_survival());
        let (log_duration_max, log_survival_max) =
            (tile_max(&log_duration), tile_max(&log_survival));
        LatticeTables {
            states: m,
            max_duration_frames: d,
            log_initial: hsmm.log_initial().to_vec(),
            log_transition: hsmm.log_transition().iter().copied().collect(),
            log_either_max: log_duration_max
                .iter()
                .zip(&log_survival_max)
                .map(|(&d, &s)| d.max(s))
                .collect(),
            log_duration_max,
            log_survival_max,
            log_duration,
            log_survival,
        }
    }

    /// State `i`'s `log_duration` (or `log_survival`) from window row `r`.
    #[inline(always)]
    fn from_row(table: &[f64], d: usize, i: usize, r: usize) -> &[f64] {
        &table[i * (d + TILE_SLOTS) + r..(i + 1) * (d + TILE_SLOTS)]
    }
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

/// A run of window rows inside one slot tile: the whole tile (`tile`), or
/// one of the two ends of the tile the window starts in (read whole).
#[derive(Clone, Copy, Debug)]
struct Piece {
    start_row: usize,
    rows: usize,
    tile: Option<usize>,
}

/// Splits the window that starts at slot `base` into [`Piece`]s, in
/// window order, into `pieces` (whose capacity holds them all).
fn plan_pieces(pieces: &mut Vec<Piece>, base: usize, d: usize) {
    pieces.clear();
    let mut q = base;
    while q < base + d {
        let slot = if q >= d { q - d } else { q };
        let tile = slot / TILE_SLOTS;
        let first = tile * TILE_SLOTS;
        let tile_slots = (first + TILE_SLOTS).min(d) - first;
        let rows = (first + tile_slots - slot).min(base + d - q);
        pieces.push(Piece {
            start_row: q - base,
            rows,
            tile: (rows == tile_slots).then_some(tile),
        });
        q += rows;
    }
}

/// Asks for the cache line of `v` to be loaded (a hint: no effect on
/// results).
#[inline(always)]
fn prefetch(v: &f64) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of x86_64, and a prefetch is a hint that never
        // faults or changes memory.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((v as *const f64).cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// The max of a tile's sums `a[k] + b[k]`.
#[inline(always)]
fn max_of_sums(a: &[f64], b: &[f64]) -> f64 {
    tree_max(std::array::from_fn(|k| a[k] + b[k]))
}

/// The max of a tile's values, as a tree (max is exact in any order, and
/// no NaN reaches here).
#[inline(always)]
fn tree_max(v: [f64; TILE_SLOTS]) -> f64 {
    let max = |x: f64, y: f64| if y > x { y } else { x };
    let h: [f64; 4] = std::array::from_fn(|k| max(v[k], v[k + 4]));
    max(max(h[0], h[2]), max(h[1], h[3]))
}

/// Folds `v`, tagged `tag`, into a running maximum and where it was first
/// reached (`>`: a later tie keeps the earlier tag).
#[inline(always)]
fn fold_max(best: &mut f64, at: &mut f64, v: f64, tag: f64) {
    if v > *best {
        (*best, *at) = (v, tag);
    }
}

/// Whether a tile's bound can reach a maximum: finite, and no lower than
/// the floor and the running maximum.
#[inline(always)]
fn reaches(bound: f64, floor: f64, running: f64) -> bool {
    (bound > f64::NEG_INFINITY) & (bound >= floor) & (bound >= running)
}

/// Bit `l` set if the tile of state `i0 + l` may reach the state's floor
/// (`maxima + table_max ≥ floor`), for `B` states at once.
#[inline(always)]
fn passing<const B: usize>(maxima: &[f32], table_max: &[f64], floor: &[f64], i0: usize) -> u32 {
    let (g, t, f): ([f32; B], [f64; B], [f64; B]) =
        (lanes(maxima, i0), lanes(table_max, i0), lanes(floor, i0));
    let mut bits = 0;
    for l in 0..B {
        bits |= u32::from(f64::from(g[l]) + t[l] >= f[l]) << l;
    }
    bits
}

/// The least f32 no lower than `v` (−∞ stays −∞): rounding to nearest may
/// go below `v`, and a bound must not.
#[inline(always)]
fn upper_f32(v: f64) -> f32 {
    let near = v as f32;
    if f64::from(near) >= v {
        near
    } else if near == f32::NEG_INFINITY {
        f32::MIN
    } else if near > 0.0 {
        f32::from_bits(near.to_bits() + 1)
    } else if near < 0.0 {
        f32::from_bits(near.to_bits() - 1)
    } else {
        // The least positive f32 (`f32::next_up` is newer than the MSRV).
        f32::from_bits(1)
    }
}

/// Appends `(piece, i0 + l)` for every bit `l` of `bits` at
/// `candidates[found..]`; returns the new count.
#[inline(always)]
fn push_passing(
    candidates: &mut [(u32, u32)],
    mut found: usize,
    piece: usize,
    i0: usize,
    mut bits: u32,
) -> usize {
    while bits != 0 {
        candidates[found] = (piece as u32, (i0 + bits.trailing_zeros() as usize) as u32);
        found += 1;
        bits &= bits - 1;
    }
    found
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
fn lanes<const B: usize, T: Copy>(v: &[T], i0: usize) -> [T; B] {
    v[i0..i0 + B].try_into().expect("B lanes")
}

/// States whose best entering score is kept in registers at once (in
/// 2-wide SSE2 vectors).
const BLOCK: usize = 4;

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
}
