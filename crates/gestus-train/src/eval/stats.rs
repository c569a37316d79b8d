//! The significance procedure of §5.3: "randomly sampling from
//! distributions 100 times and calculating two-tailed t-test scores. We use
//! mean of all iterations in the tables." Offline; no delay.
//!
//! Our reading: the held-out material of all folds is cut into blocks of
//! [`BLOCK_FRAMES`] (20 s: long enough to hold several gestures and keep
//! their durations whole, short enough that the default corpus gives ~50
//! blocks), and each of R = 100 iterations draws as many blocks with
//! replacement (a block bootstrap; seeded). Every structure is scored on
//! the *same* draws, so each iteration gives one paired score per
//! structure. The tables show the mean over the R iterations; the p-value
//! compares a structure with a baseline (`p`, `a`) by a two-tailed paired
//! t-test on the R paired scores (df = R − 1; Student's t from statrs).
//!
//! Caveat, as for the paper's procedure: R resamples of the same data are
//! not R independent experiments, so the p-value shrinks as R grows; read
//! it as "the sign of the difference is stable under resampling", not as a
//! test across corpora. The fraction of iterations in which the structure
//! beats the baseline is reported beside it.

use statrs::distribution::{ContinuousCDF, StudentsT};

use gestus_core::rng::SeededRng;

/// Frames per resampling block (20 s).
pub const BLOCK_FRAMES: usize = 800;

/// Resampling iterations of §5.3.
pub const RESAMPLES: usize = 100;

/// `iterations` draws of `blocks` block indices each, with replacement.
pub fn block_draws(blocks: usize, iterations: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = SeededRng::new(seed ^ 0x5eed_b007);
    (0..iterations)
        .map(|_| {
            (0..blocks)
                .map(|_| rng.below(blocks as u64) as usize)
                .collect()
        })
        .collect()
}

/// A two-tailed paired t-test of `a` against `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairedTest {
    /// mean(a − b).
    pub mean_difference: f64,
    /// t statistic (±∞ if every difference is the same non-zero value).
    pub t: f64,
    /// Two-tailed p-value (1 if all differences are 0).
    pub p_value: f64,
    /// Fraction of pairs with a < b.
    pub a_smaller: f64,
}

/// The paired t-test of `a` against `b` (same length, at least 2).
pub fn paired_t_test(a: &[f64], b: &[f64]) -> PairedTest {
    let n = a.len().min(b.len());
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let mean = d.iter().sum::<f64>() / n as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    let a_smaller = d.iter().filter(|&&x| x < 0.0).count() as f64 / n as f64;
    if n < 2 || var == 0.0 {
        let (t, p_value) = if mean == 0.0 || n < 2 {
            (0.0, 1.0)
        } else {
            (mean.signum() * f64::INFINITY, 0.0)
        };
        return PairedTest {
            mean_difference: mean,
            t,
            p_value,
            a_smaller,
        };
    }
    let t = mean / (var / n as f64).sqrt();
    let p_value = StudentsT::new(0.0, 1.0, n as f64 - 1.0)
        .map(|dist| 2.0 * dist.cdf(-t.abs()))
        .unwrap_or(f64::NAN);
    PairedTest {
        mean_difference: mean,
        t,
        p_value,
        a_smaller,
    }
}

/// The `p`th percentile of ascending `sorted`, interpolating linearly at
/// rank `p/100 · (n − 1)` (numpy's default); NaN if empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    let Some(last) = sorted.len().checked_sub(1) else {
        return f64::NAN;
    };
    let rank = (p / 100.0).clamp(0.0, 1.0) * last as f64;
    let lo = rank.floor() as usize;
    let hi = (lo + 1).min(last);
    let t = rank - lo as f64;
    sorted[lo] + (sorted[hi] - sorted[lo]) * t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_t_test_by_hand() {
        // Differences [1, 2, 3]: mean 2, sd 1, t = 2/(1/√3) = 2√3 ≈ 3.464,
        // df 2: two-tailed p = 1 − t/√(t² + 2) = 1 − 3.464/3.742 ≈ 0.0742
        // (Student's t with 2 df has a closed-form cdf).
        let test = paired_t_test(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]);
        let t = 2.0 * 3.0f64.sqrt();
        assert!((test.t - t).abs() < 1e-12);
        let p = 1.0 - t / (t * t + 2.0).sqrt();
        assert!((test.p_value - p).abs() < 1e-9, "{}", test.p_value);
        assert_eq!(test.a_smaller, 0.0);
        let same = paired_t_test(&[1.0, 2.0], &[1.0, 2.0]);
        assert_eq!((same.t, same.p_value), (0.0, 1.0));
        let shifted = paired_t_test(&[0.0, 1.0], &[1.0, 2.0]);
        assert_eq!(shifted.p_value, 0.0);
        assert_eq!(shifted.a_smaller, 1.0);
    }

    #[test]
    fn draws_are_seeded_and_in_range() {
        let a = block_draws(10, 5, 1);
        assert_eq!(a, block_draws(10, 5, 1));
        assert_ne!(a, block_draws(10, 5, 2));
        assert!(a.iter().all(|d| d.len() == 10 && d.iter().all(|&b| b < 10)));
    }
}
