//! The per-tile kernels of the lattice scan: planning the window's pieces,
//! the bounds that decide which slot tiles are read, and the maxima over a
//! tile and over the entering transitions. All `#[inline(always)]` where
//! they run per frame, so the AVX2 build of `Lattice::step` covers them.

use super::tables::TILE_SLOTS;

/// A run of window rows inside one slot tile: the whole tile (`tile`), or
/// one of the two ends of the tile the window starts in (read whole).
#[derive(Clone, Copy, Debug)]
pub(super) struct Piece {
    pub(super) start_row: usize,
    pub(super) rows: usize,
    pub(super) tile: Option<usize>,
}

/// Splits the window that starts at slot `base` into [`Piece`]s, in
/// window order, into `pieces` (whose capacity holds them all).
pub(super) fn plan_pieces(pieces: &mut Vec<Piece>, base: usize, d: usize) {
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
pub(super) fn prefetch(v: &f64) {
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
pub(super) fn max_of_sums(a: &[f64], b: &[f64]) -> f64 {
    tree_max(std::array::from_fn(|k| a[k] + b[k]))
}

/// The max of a tile's values, as a tree (max is exact in any order, and
/// no NaN reaches here).
#[inline(always)]
pub(super) fn tree_max(v: [f64; TILE_SLOTS]) -> f64 {
    let max = |x: f64, y: f64| if y > x { y } else { x };
    let h: [f64; 4] = std::array::from_fn(|k| max(v[k], v[k + 4]));
    max(max(h[0], h[2]), max(h[1], h[3]))
}

/// Folds `v`, tagged `tag`, into a running maximum and where it was first
/// reached (`>`: a later tie keeps the earlier tag).
#[inline(always)]
pub(super) fn fold_max(best: &mut f64, at: &mut f64, v: f64, tag: f64) {
    if v > *best {
        (*best, *at) = (v, tag);
    }
}

/// Whether a tile's bound can reach a maximum: finite, and no lower than
/// the floor and the running maximum.
#[inline(always)]
pub(super) fn reaches(bound: f64, floor: f64, running: f64) -> bool {
    (bound > f64::NEG_INFINITY) & (bound >= floor) & (bound >= running)
}

/// Bit `l` set if the tile of state `i0 + l` may reach the state's floor
/// (`maxima + table_max ≥ floor`), for `B` states at once.
#[inline(always)]
pub(super) fn passing<const B: usize>(
    maxima: &[f32],
    table_max: &[f64],
    floor: &[f64],
    i0: usize,
) -> u32 {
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
pub(super) fn upper_f32(v: f64) -> f32 {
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
pub(super) fn push_passing(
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
pub(super) const BLOCK: usize = 4;

/// For states `i0..i0 + B`: `ε(i) = max_j ψ(j) + log a_ji` (into
/// `entry`) and the first `j` reaching it, 0 if none is finite (into
/// `from`).
#[inline(always)]
pub(super) fn enter_block<const B: usize>(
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
