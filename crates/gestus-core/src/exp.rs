//! A vectorised `exp`, four lanes at a time, for the two loops that call
//! `exp` most on a stream: the affect SVRs' RBF kernel row
//! ([`crate::affect::svr`], about 1 900 values every 4th frame on the
//! default model) and the mixtures' log-sum-exp ([`crate::hsmm::gmm`],
//! about 240 terms per frame). Both compute `exp` of arguments ≤ 0
//! (`−γ‖x − s‖²`, `term − maximum`). Not a stage: no delay.
//!
//! # Why by hand, on `wide`
//! The binary is built for baseline x86-64 (SSE2, no FMA). There `wide`
//! 1.7.1's `f64x4::exp` (degree-13 polynomial, with branches for
//! subnormal results) was *slower* than glibc's scalar `exp` (5.05 against
//! 3.95 ns per value, 2 048 values in L1); the same range reduction with a
//! Taylor polynomial and no edge-case work took 2.96 ns, and with Cephes'
//! rational approximation (Moshier's `exp`, as in `sse_mathfun`) 2.02 ns,
//! about twice glibc's speed. So this is Cephes' `exp` written on `wide`'s
//! `f64x4` (SSE2 pairs; no `unsafe`, no target features):
//! `x = r ln 2 + y` with `r = round(x / ln 2)` (ln 2 split in two so that
//! `y` is exact to about 2⁻⁶⁰), `eʸ = 1 + 2y P(y²) / (Q(y²) − y P(y²))`
//! on |y| ≤ ½ ln 2, and `2ʳ` built in the exponent bits. Inlined into its
//! callers' AVX2 builds (see the crate doc), it stays as SSE2 pairs there:
//! `wide` chooses its instructions when it is itself compiled.
//!
//! # Accuracy and edges
//! Against glibc on 5·10⁶ points of [−708, 0]: 86 % identical, the rest
//! 1 ulp apart, 51 values 2 ulp. `exp(0) = exp(−0) = 1` exactly (y = 0),
//! so a log-sum-exp's largest term contributes exactly 1. Below −708
//! (e⁻⁷⁰⁸ ≈ 3·10⁻³⁰⁸) and at −∞ the result is exactly 0: glibc would give
//! subnormals down to −745, which neither caller can tell from 0 (a kernel
//! value times a coefficient ≤ C next to the bias; a term beside the
//! largest, which contributes 1). NaN gives NaN. Arguments above 708
//! would overflow the exponent bits; no caller has any above 0 (checked
//! in debug builds). Each lane is computed on its own, so a value's `exp`
//! does not depend on its neighbours: one kernel value has the same bits
//! whichever path computes it.

use wide::bytemuck::cast;
use wide::{f64x4, u64x4};

/// Values per call of [`exp_lanes`].
pub const LANES: usize = 4;

/// Arguments below this give exactly 0.
const FLUSH_BELOW: f64 = -708.0;

/// Cephes' P and Q (exp.c): eʸ ≈ 1 + 2yP(y²) / (Q(y²) − yP(y²)); digits
/// as published.
#[allow(clippy::excessive_precision)]
const P: [f64; 3] = [
    1.261_771_930_748_105_908_78e-4,
    3.029_944_077_074_419_613e-2,
    9.999_999_999_999_999_999_1e-1,
];
#[allow(clippy::excessive_precision)]
const Q: [f64; 4] = [
    3.001_985_051_386_644_550_42e-6,
    2.524_483_403_496_841_041_92e-3,
    2.272_655_482_081_550_287_66e-1,
    2.000_000_000_000_000_000_09,
];
/// ln 2 = `LN2_HI + LN2_LO`, `LN2_HI` with few enough bits that `r·LN2_HI`
/// is exact for |r| ≤ 1 022.
const LN2_HI: f64 = 6.931_457_519_531_25e-1;
#[allow(clippy::excessive_precision)]
const LN2_LO: f64 = 1.428_606_820_309_417_232_12e-6;
/// 1.5 · 2⁵²: adding it rounds to an integer, left in the low mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// `exp` of four values (see the module doc for the accuracy and edges).
#[inline]
pub fn exp_lanes(x: [f64; LANES]) -> [f64; LANES] {
    debug_assert!(
        x.iter().all(|v| v.is_nan() || *v <= 708.0),
        "exp argument above 708"
    );
    let x = f64x4::new(x);
    let flushed = x.simd_lt(f64x4::splat(FLUSH_BELOW));
    // Clamped so that r ≥ −1 022 and 2ʳ stays a normal number; NaN stays.
    let x = flushed.select(f64x4::splat(FLUSH_BELOW), x);
    let shifted = x * f64x4::splat(std::f64::consts::LOG2_E) + f64x4::splat(ROUND);
    let r = shifted - f64x4::splat(ROUND);
    let y = x - r * f64x4::splat(LN2_HI) - r * f64x4::splat(LN2_LO);
    let yy = y * y;
    let p = ((f64x4::splat(P[0]) * yy + f64x4::splat(P[1])) * yy + f64x4::splat(P[2])) * y;
    let q = ((f64x4::splat(Q[0]) * yy + f64x4::splat(Q[1])) * yy + f64x4::splat(Q[2])) * yy
        + f64x4::splat(Q[3]);
    let e_y = f64x4::splat(1.0) + f64x4::splat(2.0) * (p / (q - p));
    // The low 12 bits of `shifted`'s pattern are r's two's complement; r +
    // 1 023 shifted into the exponent field is 2ʳ.
    let bits: u64x4 = cast(shifted);
    let two_r: f64x4 = cast((bits + u64x4::splat(1023)) << 52);
    flushed.select(f64x4::ZERO, e_y * two_r).to_array()
}

/// `exp` of one value, by [`exp_lanes`] (same bits as in any lane of it).
pub fn exp(x: f64) -> f64 {
    exp_lanes([x; LANES])[0]
}

/// Replaces every value by its `exp`, [`LANES`] at a time (a shorter tail
/// padded).
// Inlined into its callers, so their AVX2 builds cover it.
#[inline]
pub fn exp_in_place(values: &mut [f64]) {
    let mut chunks = values.chunks_exact_mut(LANES);
    for chunk in &mut chunks {
        let e = exp_lanes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        chunk.copy_from_slice(&e);
    }
    let tail = chunks.into_remainder();
    if !tail.is_empty() {
        let mut lanes = [0.0; LANES];
        lanes[..tail.len()].copy_from_slice(tail);
        let e = exp_lanes(lanes);
        tail.copy_from_slice(&e[..tail.len()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn agrees_with_the_platform_exp_within_two_ulp() {
        // Dense near 0 (the log-sum-exp's terms), spread over [−708, 0]
        // (kernel values), and the reduction's boundaries ±½ ln 2 + k ln 2.
        let near_zero = (0..200_000).map(|i| -(i as f64) * 5e-6);
        let wide = (0..200_000).map(|i| -708.0 * i as f64 / 199_999.0);
        let boundaries = (0..1022).flat_map(|k| {
            let b = -(k as f64 + 0.5) * std::f64::consts::LN_2;
            [b.next_up(), b, b.next_down()]
        });
        let mut off_by_one = 0;
        let mut count = 0;
        for x in near_zero
            .chain(wide)
            .chain(boundaries)
            .filter(|&x| x >= FLUSH_BELOW)
        {
            let (ours, platform) = (exp(x), x.exp());
            let d = ulps(ours, platform);
            assert!(
                d <= 2,
                "exp({x:e}) = {ours:e}, platform {platform:e}: {d} ulp"
            );
            off_by_one += usize::from(d > 0);
            count += 1;
        }
        // Most values are the platform's own (about 86 %).
        assert!(off_by_one * 4 < count, "{off_by_one} of {count} differ");
    }

    #[test]
    fn edges_are_exact() {
        assert_eq!(exp(0.0).to_bits(), 1f64.to_bits());
        assert_eq!(exp(-0.0).to_bits(), 1f64.to_bits());
        for x in [f64::NEG_INFINITY, -1e300, -745.2, FLUSH_BELOW.next_down()] {
            assert_eq!(exp(x).to_bits(), 0f64.to_bits(), "exp({x:e})");
        }
        assert!(exp(-708.0) > 0.0 && exp(-708.0).is_normal());
        assert!(exp(f64::NAN).is_nan());
    }

    #[test]
    fn lanes_are_independent_and_the_tail_is_padded() {
        let values: Vec<f64> = (0..11).map(|i| -0.37 * i as f64).collect();
        let mut in_place = values.clone();
        exp_in_place(&mut in_place);
        for (v, e) in values.iter().zip(&in_place) {
            assert_eq!(exp(*v).to_bits(), e.to_bits());
        }
        let mixed = exp_lanes([-1.0, f64::NEG_INFINITY, f64::NAN, -800.0]);
        assert_eq!(mixed[0].to_bits(), exp(-1.0).to_bits());
        assert_eq!(mixed[1], 0.0);
        assert!(mixed[2].is_nan());
        assert_eq!(mixed[3], 0.0);
    }
}
