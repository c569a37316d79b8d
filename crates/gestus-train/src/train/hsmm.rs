//! Π, A and D of the HSMM from clustered gesture segments (paper §3.1, eq.
//! 1): "estimated in terms of probability distributions over the training
//! corpus". The emissions B are fitted separately (`hsmm::emission`).
//!
//! Choices where the paper is silent:
//! - Segments come from `ClusterFit::gestures` (a branch re-entering itself
//!   is one stay: A has no self-transitions).
//! - Π: first gestures of the sessions, plus every gesture start with weight
//!   `START_WEIGHT` (a stream may begin mid-conversation), plus add-half
//!   smoothing, normalised.
//! - A: counts of gesture-to-gesture transitions i → j (i ≠ j) plus an
//!   add-`TRANSITION_PRIOR` pseudo-count on every off-diagonal entry, so an
//!   unseen transition stays possible; rows normalised; diagonal exactly 0.
//! - D: per class a histogram of durations over 1..D_MAX frames (longer
//!   segments count at D_MAX), smoothed by a Gaussian kernel whose width
//!   grows with the duration (σ = max(1.5, 0.1·τ) frames: duration
//!   uncertainty is relative), then shrunk towards the pooled pmf of all
//!   classes with weight `n₀ / (n + n₀)`, n₀ = `SHRINK_SEGMENTS`, n the
//!   class's segment count: sparse classes borrow shape from the rest,
//!   well-observed ones keep their own. Each row sums to 1.

use ndarray::{Array1, Array2};

use gestus_core::hsmm::{Hsmm, HsmmError};
use gestus_core::segment::GestureSegment;

const START_WEIGHT: f64 = 0.1;
const TRANSITION_PRIOR: f64 = 0.5;
const SHRINK_SEGMENTS: f64 = 5.0;

/// Durations of a list of gestures, clipped to `1..=d_max`.
fn clip(duration_frames: usize, d_max: usize) -> usize {
    duration_frames.clamp(1, d_max)
}

/// A kernel-smoothed pmf over 1..=d_max of `durations` (empty: uniform).
fn smoothed_pmf(durations: &[usize], d_max: usize) -> Vec<f64> {
    if durations.is_empty() {
        return vec![1.0 / d_max as f64; d_max];
    }
    let mut pmf = vec![0.0; d_max];
    for &d in durations {
        let centre = clip(d, d_max) as f64;
        let sigma = (0.1 * centre).max(1.5);
        let mut row = vec![0.0; d_max];
        for (k, r) in row.iter_mut().enumerate() {
            let tau = (k + 1) as f64;
            *r = (-0.5 * ((tau - centre) / sigma).powi(2)).exp();
        }
        let total: f64 = row.iter().sum();
        for (p, r) in pmf.iter_mut().zip(&row) {
            *p += r / total;
        }
    }
    let total: f64 = pmf.iter().sum();
    pmf.iter_mut().for_each(|p| *p /= total);
    pmf
}

/// Estimates Π, A, D for `classes` gesture classes from `gestures` (in
/// session, then time order), with durations over 1..=`d_max_frames`.
pub fn estimate_hsmm(
    gestures: &[GestureSegment],
    classes: usize,
    d_max_frames: usize,
) -> Result<Hsmm, HsmmError> {
    if classes == 0 || d_max_frames == 0 {
        return Err(HsmmError::Invalid("no classes or no durations".into()));
    }
    if let Some(g) = gestures.iter().find(|g| g.class >= classes) {
        return Err(HsmmError::Invalid(format!(
            "segment of class {} ≥ {classes}",
            g.class
        )));
    }
    let mut initial = Array1::from_elem(classes, 0.5);
    let mut transition = Array2::from_elem((classes, classes), TRANSITION_PRIOR);
    for i in 0..classes {
        transition[[i, i]] = 0.0;
    }
    let mut durations = vec![Vec::new(); classes];
    let mut previous: Option<&GestureSegment> = None;
    for g in gestures {
        durations[g.class].push(g.duration_frames());
        initial[g.class] += START_WEIGHT;
        match previous {
            Some(p) if p.session == g.session => {
                if p.class != g.class {
                    transition[[p.class, g.class]] += 1.0;
                }
            }
            _ => initial[g.class] += 1.0,
        }
        previous = Some(g);
    }
    initial /= initial.sum();
    for mut row in transition.rows_mut() {
        let total = row.sum();
        if total > 0.0 {
            row /= total;
        }
    }
    let all: Vec<usize> = durations.iter().flatten().copied().collect();
    let pooled = smoothed_pmf(&all, d_max_frames);
    let mut duration = Array2::zeros((classes, d_max_frames));
    for (i, d) in durations.iter().enumerate() {
        let own = smoothed_pmf(d, d_max_frames);
        let w = SHRINK_SEGMENTS / (d.len() as f64 + SHRINK_SEGMENTS);
        for k in 0..d_max_frames {
            duration[[i, k]] = (1.0 - w) * own[k] + w * pooled[k];
        }
        let total: f64 = duration.row(i).sum();
        duration.row_mut(i).mapv_inplace(|p| p / total);
    }
    Hsmm::new(initial.view(), transition.view(), duration.view())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(session: usize, start: usize, end: usize, class: usize) -> GestureSegment {
        GestureSegment {
            session,
            start_frame: start,
            end_frame: end,
            class,
        }
    }

    #[test]
    fn probabilities_sum_to_one_and_a_has_a_zero_diagonal() {
        let g = vec![
            seg(0, 0, 30, 0),
            seg(0, 30, 70, 1),
            seg(0, 70, 90, 0),
            seg(1, 0, 50, 2),
        ];
        let h = estimate_hsmm(&g, 4, 200).unwrap();
        let exp = |x: f64| x.exp();
        assert!((h.log_initial().mapv(exp).sum() - 1.0).abs() < 1e-12);
        for i in 0..4 {
            assert_eq!(h.log_transition()[[i, i]], f64::NEG_INFINITY);
            assert!((h.log_transition().row(i).mapv(exp).sum() - 1.0).abs() < 1e-12);
            assert!((h.log_duration().row(i).mapv(exp).sum() - 1.0).abs() < 1e-9);
        }
        // The observed transition 0 → 1 is the likeliest from 0.
        let row0 = h.log_transition().row(0).to_vec();
        assert!(row0[1] > row0[2] && row0[1] > row0[3]);
        // Sessions start with 0 and 2: those are the likeliest first classes.
        let pi = h.log_initial().to_vec();
        assert!(pi[0] > pi[1] && pi[2] > pi[3]);
    }

    #[test]
    fn a_well_observed_class_keeps_its_own_duration_peak() {
        let mut g = Vec::new();
        let mut t = 0;
        for k in 0..60 {
            let (len, class) = if k % 2 == 0 { (40, 0) } else { (12, 1) };
            g.push(seg(0, t, t + len, class));
            t += len;
        }
        let h = estimate_hsmm(&g, 2, 200).unwrap();
        let argmax = |i: usize| {
            let row = h.log_duration().row(i).to_vec();
            (0..row.len())
                .max_by(|&a, &b| row[a].total_cmp(&row[b]))
                .unwrap()
                + 1
        };
        assert_eq!(argmax(0), 40);
        assert_eq!(argmax(1), 12);
    }

    #[test]
    fn a_class_never_seen_gets_the_pooled_pmf_and_stays_reachable() {
        let g = vec![seg(0, 0, 30, 0), seg(0, 30, 60, 1)];
        let h = estimate_hsmm(&g, 3, 50).unwrap();
        assert!(h.log_initial()[2].is_finite());
        assert!(h.log_transition()[[0, 2]].is_finite());
        let row = h.log_duration().row(2).to_vec();
        let peak = (0..50).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap() + 1;
        assert_eq!(peak, 30);
    }

    #[test]
    fn long_segments_count_at_the_maximum_and_bad_classes_are_refused() {
        let h = estimate_hsmm(&[seg(0, 0, 500, 0)], 1, 200).unwrap();
        assert!(h.log_duration()[[0, 199]] > h.log_duration()[[0, 100]]);
        assert!(estimate_hsmm(&[seg(0, 0, 10, 3)], 2, 200).is_err());
        assert!(estimate_hsmm(&[], 0, 200).is_err());
    }
}
