//! The lane-wise kernels of the mixture densities: parameters packed in
//! blocks of [`LANES`] (4) components, the whitened norm over a block, and
//! the log-sum-exp over blocks.
//!
//! # Lane-wise evaluation, bit for bit
//! [`super::density::Gmm`] and [`super::conditional::ConditionalGmm`] store their precomputed parameters in
//! blocks of four components, each quantity one row of four values, so
//! every step of a density runs over four components at once and the
//! compiler vectorises it (SSE2 suffices; no target features). Each
//! component's own arithmetic is the one-at-a-time formula's, operation for
//! operation and in the same order (dot products start from −0.0 like
//! `Iterator::sum`), so every component's log density is the same to the
//! bit as that formula's — the tests keep it as the reference.
//!
//! # Log-sum-exp, one vector `exp` per block
//! The log-sum-exp over the components takes them a block of four at a
//! time: the block's largest valid term, then one `crate::exp` of the four
//! (term − maximum), the lanes summed pairwise and added to the running sum
//! — rescaled, by one scalar `exp`, only when a later block has a larger
//! maximum. With K ≤ 4 (the default model) a class's density costs one
//! vector `exp` instead of K − 1 scalar ones. That `exp` is within 2 ulp of
//! glibc's (see its module), gives exactly 1 for the largest term, exactly 0
//! for −∞ and for terms more than 708 below the largest (which could not
//! change a sum ≥ 1 anyway); an all-−∞ block adds nothing, so a density
//! every component rules out is −∞. The reference densities in the tests
//! use the same log-sum-exp, and the offline
//! (`EmissionModel::log_likelihoods`) and streaming paths call the same
//! functions, so they stay equal to the bit. EM's responsibilities use the
//! same `exp`. `ln` stays the platform's.

use crate::exp::{exp, exp_lanes};

/// Log-sum-exp accumulated one block of [`LANES`] terms at a time, so that
/// no buffer of K terms is needed: the running maximum and the sum of
/// exp(term − maximum). A block costs one vector `exp` (see the module doc).
#[derive(Clone, Copy)]
pub(super) struct LogSumExp {
    max: f64,
    sum: f64,
}

impl LogSumExp {
    pub(super) const EMPTY: LogSumExp = LogSumExp {
        max: f64::NEG_INFINITY,
        sum: 0.0,
    };

    /// Adds the first `n` of `terms`; −∞ terms add nothing.
    #[inline(always)]
    pub(super) fn add_block(&mut self, terms: &Lanes, n: usize) {
        let mut block_max = f64::NEG_INFINITY;
        for &t in &terms[..n] {
            if t > block_max {
                block_max = t;
            }
        }
        // A block with a NaN and no finite term goes on, so that the NaN
        // reaches the value.
        if block_max == f64::NEG_INFINITY && terms[..n].iter().all(|&t| t == f64::NEG_INFINITY) {
            return;
        }
        let max = self.max.max(block_max);
        // exp(0) = 1 exactly for the largest term, −∞ and the lanes past n
        // give exactly 0.
        let e = exp_lanes(std::array::from_fn(|l| {
            if l < n {
                terms[l] - max
            } else {
                f64::NEG_INFINITY
            }
        }));
        if max > self.max && self.max != f64::NEG_INFINITY {
            self.sum *= exp(self.max - max);
        }
        self.sum += (e[0] + e[1]) + (e[2] + e[3]);
        self.max = max;
    }

    pub(super) fn value(self) -> f64 {
        self.max + self.sum.ln()
    }
}

/// ln Σ exp(terms), [`LANES`] terms at a time in order: the same value, to
/// the bit, as the lane-wise densities' [`LogSumExp`] over the same terms.
pub(super) fn log_sum_exp(terms: &[f64]) -> f64 {
    let mut total = LogSumExp::EMPTY;
    for chunk in terms.chunks(LANES) {
        let mut block = [f64::NEG_INFINITY; LANES];
        block[..chunk.len()].copy_from_slice(chunk);
        total.add_block(&block, chunk.len());
    }
    total.value()
}

/// Components per block of the lane-wise layout (see [`super::density::Gmm`]): one vector
/// `exp` per block.
pub(super) const LANES: usize = crate::exp::LANES;
/// One value per component of a block.
pub(super) type Lanes = [f64; LANES];

/// Packs per-component rows (K rows of `row_len` values, component-major)
/// into blocks of [`LANES`] components: block b is `row_len` [`Lanes`], entry
/// i of component b·LANES + l at `[b · row_len + i][l]`. Lanes past K are
/// zero (evaluated, finite, never read).
pub(super) fn pack_lanes(rows: &[f64], row_len: usize) -> Vec<Lanes> {
    let k = rows.len() / row_len;
    let mut out = vec![[0.0; LANES]; k.div_ceil(LANES) * row_len];
    for (c, row) in rows.chunks_exact(row_len).enumerate() {
        let block = &mut out[c / LANES * row_len..(c / LANES + 1) * row_len];
        for (lanes, v) in block.iter_mut().zip(row) {
            lanes[c % LANES] = *v;
        }
    }
    out
}

/// The lower triangle of the row-major d × d `matrix`, row by row.
pub(super) fn lower_triangle(matrix: &[f64], d: usize, out: &mut Vec<f64>) {
    for r in 0..d {
        out.extend_from_slice(&matrix[r * d..=r * d + r]);
    }
}

/// ‖L⁻¹ v‖² in every lane, for L⁻¹ given by [`lower_triangle`] (d(d+1)/2
/// rows) and v by d rows. Each row's dot product starts from −0.0, as
/// `Iterator::sum` of f64 does, so the result is the same bit for bit as one
/// component at a time.
pub(super) fn whitened_norm2(lower: &[Lanes], v: &[Lanes]) -> Lanes {
    let mut norm2 = [0.0; LANES];
    let mut entries = lower.iter();
    for r in 0..v.len() {
        let mut z = [-0.0; LANES];
        for (a, b) in entries.by_ref().take(r + 1).zip(&v[..=r]) {
            for l in 0..LANES {
                z[l] += a[l] * b[l];
            }
        }
        for l in 0..LANES {
            norm2[l] += z[l] * z[l];
        }
    }
    norm2
}
