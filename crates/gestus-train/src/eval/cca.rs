//! Canonical correlation (nalgebra's Cholesky and SVD) and the weighted
//! gesture–affect correlation ρ̄_M^a of eq. (11), §4.3.1: per gesture class
//! the first canonical correlation between the class's joint-angle frames
//! `F^{g_i}` (the 12 rotation-vector components of upper arms and forearms)
//! and the same frames' affect attribute `F^{a_i}`, weighted by the class's
//! share of gesture frames. Offline; no delay.
//!
//! With a 1-D affect side the first canonical correlation is the multiple
//! correlation of the attribute with the joint angles; [`first_canonical_correlation`]
//! is the general p × q form. A ridge of 10⁻⁹ of each side's mean variance
//! keeps the covariances invertible when a joint barely moves; a side with
//! no variance at all (a class whose affect is constant) has correlation 0.

use nalgebra::DMatrix;

use crate::corpus::SessionData;
use gestus_core::segment::GestureSegment;

use super::metrics::class_weights;

/// Columns of the arm features that are joint angles (rotation vectors);
/// the rest are their velocities.
const ANGLE_COLUMNS: std::ops::Range<usize> = 0..12;

/// Centred covariance of the columns of `x` (n × p), with the ridge; `None`
/// if every column is constant.
fn covariance(x: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = x.nrows() as f64;
    let mut c = x.transpose() * x / (n - 1.0);
    let trace = c.trace() / c.nrows() as f64;
    if trace.is_nan() || trace <= 1e-300 {
        return None;
    }
    for k in 0..c.nrows() {
        c[(k, k)] += 1e-9 * trace;
    }
    Some(c)
}

fn centred(x: &DMatrix<f64>) -> DMatrix<f64> {
    let mut out = x.clone();
    for mut column in out.column_iter_mut() {
        let mean = column.mean();
        column.add_scalar_mut(-mean);
    }
    out
}

/// The first canonical correlation of the rows of `x` (n × p) and `y`
/// (n × q), in [0, 1]; 0 if either side is constant or n < 2.
pub fn first_canonical_correlation(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    if x.nrows() != y.nrows() || x.nrows() < 2 {
        return 0.0;
    }
    let (x, y) = (centred(x), centred(y));
    let (Some(cxx), Some(cyy)) = (covariance(&x), covariance(&y)) else {
        return 0.0;
    };
    let cxy = x.transpose() * &y / (x.nrows() as f64 - 1.0);
    let (Some(lx), Some(ly)) = (cxx.cholesky(), cyy.cholesky()) else {
        return 0.0;
    };
    // Lx⁻¹ Cxy Ly⁻ᵀ: its singular values are the canonical correlations.
    let Some(a) = lx.l().solve_lower_triangular(&cxy) else {
        return 0.0;
    };
    let Some(bt) = ly.l().solve_lower_triangular(&a.transpose()) else {
        return 0.0;
    };
    let sv = bt.transpose().singular_values();
    sv.iter().copied().fold(0.0, f64::max).min(1.0)
}

/// ρ̄_M^a of eq. (11) for each attribute [A, V, D], from the gesture
/// segments of a clustering into `classes` classes.
pub fn weighted_gesture_affect_correlation(
    data: &[SessionData],
    gestures: &[GestureSegment],
    classes: usize,
) -> [f64; 3] {
    let mut frames_of: Vec<Vec<(usize, usize)>> = vec![Vec::new(); classes];
    for g in gestures {
        frames_of[g.class].extend((g.start_frame..g.end_frame).map(|t| (g.session, t)));
    }
    let frames: Vec<f64> = frames_of.iter().map(|f| f.len() as f64).collect();
    let weights = class_weights(&frames);
    let mut out = [0.0; 3];
    for (class, list) in frames_of.iter().enumerate() {
        if weights[class] == 0.0 {
            continue;
        }
        let x = DMatrix::from_fn(list.len(), ANGLE_COLUMNS.len(), |r, c| {
            let (s, t) = list[r];
            f64::from(data[s].gesture[[t, ANGLE_COLUMNS.start + c]])
        });
        for (attribute, o) in out.iter_mut().enumerate() {
            let y = DMatrix::from_fn(list.len(), 1, |r, _| {
                let (s, t) = list[r];
                f64::from(data[s].affect[[t, attribute]])
            });
            *o += weights[class] * first_canonical_correlation(&x, &y);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestus_core::rng::SeededRng;

    /// n rows of (x1, x2, x3) and (y1, y2): y1 = ρ·x1 + √(1−ρ²)·noise, the
    /// rest independent noise. The first canonical correlation is ρ.
    fn planted(rho: f64, n: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut rng = SeededRng::new(seed);
        let mut x = DMatrix::zeros(n, 3);
        let mut y = DMatrix::zeros(n, 2);
        for r in 0..n {
            for c in 0..3 {
                x[(r, c)] = rng.normal();
            }
            y[(r, 0)] = rho * x[(r, 0)] + (1.0 - rho * rho).sqrt() * rng.normal();
            y[(r, 1)] = rng.normal();
        }
        (x, y)
    }

    #[test]
    fn recovers_a_planted_canonical_correlation() {
        for rho in [0.3, 0.6, 0.9] {
            let (x, y) = planted(rho, 20_000, 7);
            let r = first_canonical_correlation(&x, &y);
            // Sampling error ~ (1 − ρ²)/√n plus the small upward bias of
            // taking the largest of several sample correlations.
            assert!((r - rho).abs() < 0.02, "ρ = {rho}: {r}");
        }
    }

    #[test]
    fn exact_cases_by_hand() {
        // y = 2x + 1 exactly: correlation 1, whatever the scale and offset.
        let x = DMatrix::from_column_slice(4, 1, &[1.0, 2.0, 4.0, 7.0]);
        let y = x.map(|v| 2.0 * v + 1.0);
        assert!((first_canonical_correlation(&x, &y) - 1.0).abs() < 1e-6);
        // x = [1, 2, 3, 4], y = [1, 3, 2, 4]: Pearson r = 0.8 by hand
        // (Σdxdy = 4, Σdx² = Σdy² = 5).
        let x = DMatrix::from_column_slice(4, 1, &[1.0, 2.0, 3.0, 4.0]);
        let y = DMatrix::from_column_slice(4, 1, &[1.0, 3.0, 2.0, 4.0]);
        assert!((first_canonical_correlation(&x, &y) - 0.8).abs() < 1e-6);
        // A constant side: 0.
        let c = DMatrix::from_element(4, 1, 0.5);
        assert_eq!(first_canonical_correlation(&x, &c), 0.0);
    }

    #[test]
    fn classes_are_weighted_by_their_share_of_frames() {
        // Session of 400 frames: class 0 (frames 0..300) moves joint-angle
        // column 0 with activation exactly (ρ = 1); class 1 (300..400) has
        // constant affect (ρ = 0). ρ̄^A = ¾·1 + ¼·0.
        let n = 400;
        let mut rng = SeededRng::new(3);
        let gesture = ndarray::Array2::from_shape_fn((n, 24), |(t, c)| {
            if c == 0 && t < 300 {
                (t as f32 * 0.1).sin()
            } else {
                rng.normal() as f32
            }
        });
        let affect = ndarray::Array2::from_shape_fn((n, 3), |(t, d)| {
            if t < 300 && d == 0 {
                0.5 * gesture[[t, 0]] - 0.1
            } else if t < 300 {
                0.2 + 0.01 * t as f32
            } else {
                0.3
            }
        });
        let data = vec![SessionData {
            id: "s".into(),
            group: "g".into(),
            gesture,
            prosody: Vec::new(),
            affect,
            labels: None,
            f0_hz: None,
        }];
        let seg = |start, end, class| GestureSegment {
            session: 0,
            start_frame: start,
            end_frame: end,
            class,
        };
        let rho =
            weighted_gesture_affect_correlation(&data, &[seg(0, 300, 0), seg(300, 400, 1)], 2);
        assert!((rho[0] - 0.75).abs() < 1e-6, "{rho:?}");
        // Valence and dominance of class 0 follow time, which the noise
        // columns only explain by chance: well below ¾.
        assert!(rho[1] < 0.75 * 0.5 && rho[1] > 0.0, "{rho:?}");
    }
}
