//! Initial alignment for the re-estimation loop, and re-seeding of classes
//! that lose all their segments.
//!
//! Sessions are cut where the arm speed (norm of the velocity columns,
//! moving-averaged) has a local minimum, the natural boundary between
//! gestures, with segments kept between the minimum and the maximum length.
//! Each segment is summarised by order-free statistics of its standardised
//! features (see `summary` for why not a resampled trajectory), the summaries are grouped by k-means++ into M
//! classes, and each segment's frames are split evenly over its branch's S
//! states.

use ndarray::{s, Array2, ArrayView2};
use rand_chacha::ChaCha8Rng;

use super::error::ClusterError;
use super::model::{class_members, GlobalStats, RawSegment, SessionAlignment};
use super::params::ClusterParams;
use gestus_core::kmeans::kmeans;

/// Arm speed per frame: the norm of the velocity columns, moving-averaged
/// over `smoothing_frames` (centred, shrinking at the edges).
pub(super) fn arm_speed(
    features: ArrayView2<'_, f32>,
    velocity_columns: &[usize],
    smoothing_frames: usize,
) -> Vec<f64> {
    let raw: Vec<f64> = features
        .rows()
        .into_iter()
        .map(|row| {
            velocity_columns
                .iter()
                .map(|&c| f64::from(row[c]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let n = raw.len();
    let before = (smoothing_frames - 1) / 2;
    let after = smoothing_frames / 2;
    (0..n)
        .map(|t| {
            let window = &raw[t.saturating_sub(before)..(t + after + 1).min(n)];
            window.iter().sum::<f64>() / window.len() as f64
        })
        .collect()
}

/// Cuts `0..speed.len()` into segments of `min_frames..=max_frames` frames
/// (the last may be up to `2·min_frames - 1` long when that is all that is
/// left), each cut at the first prominent local minimum of `speed` that keeps
/// both sides long enough, or at the slowest frame when a segment would
/// otherwise exceed `max_frames`. A minimum is prominent when, within
/// `2·min_frames` on each side, the speed rises above it by at least
/// `prominence_ratio` times the session's speed spread (90th − 10th
/// percentile): noise wobbles during a held pose are not gesture boundaries.
/// Requires `speed.len() ≥ min_frames` and `max_frames ≥ 2·min_frames`.
pub(super) fn cut_at_speed_minima(
    speed: &[f64],
    min_frames: usize,
    max_frames: usize,
    prominence_ratio: f64,
) -> Vec<(usize, usize)> {
    let n = speed.len();
    let mut sorted = speed.to_vec();
    sorted.sort_by(f64::total_cmp);
    let percentile = |q: f64| sorted[((n - 1) as f64 * q).round() as usize];
    let min_rise = prominence_ratio * (percentile(0.9) - percentile(0.1));
    let radius = (min_frames / 2).max(1);
    let reach = 2 * min_frames;
    let peak = |range: std::ops::Range<usize>| {
        speed[range]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let is_cut = |t: usize| {
        let window = &speed[t.saturating_sub(radius)..(t + radius + 1).min(n)];
        window.iter().all(|&v| speed[t] <= v)
            && peak(t.saturating_sub(reach)..t + 1).min(peak(t..(t + reach + 1).min(n))) - speed[t]
                >= min_rise
    };
    let mut segments = Vec::new();
    let mut start = 0;
    loop {
        let remaining = n - start;
        if remaining < 2 * min_frames {
            segments.push((start, n));
            return segments;
        }
        let (lo, hi) = (start + min_frames, (start + max_frames).min(n - min_frames));
        let cut = match (lo..=hi).find(|&t| is_cut(t)) {
            Some(t) => t,
            None if remaining <= max_frames => {
                segments.push((start, n));
                return segments;
            }
            None => (lo..=hi)
                .min_by(|&a, &b| speed[a].total_cmp(&speed[b]))
                .unwrap_or(lo),
        };
        segments.push((start, cut));
        start = cut;
    }
}

/// Standardised features (zero mean, unit variance per column over all
/// sessions; constant columns are left centred) so no column dominates the
/// k-means distances by its units.
pub(super) fn standardise(
    sessions: &[ArrayView2<'_, f32>],
    global: &GlobalStats,
) -> Vec<Array2<f64>> {
    let scale: Vec<f64> = global
        .variance
        .iter()
        .map(|&v| if v > 0.0 { 1.0 / v.sqrt() } else { 1.0 })
        .collect();
    sessions
        .iter()
        .map(|features| {
            let mut z = features.mapv(f64::from);
            for mut row in z.rows_mut() {
                for (d, x) in row.iter_mut().enumerate() {
                    *x = (*x - global.mean[d]) * scale[d];
                }
            }
            z
        })
        .collect()
}

/// Fixed-length summary of frames `start..end` that ignores time order: per
/// pose column the mean, minimum and maximum, per velocity column the mean
/// magnitude (all standardised). Cuts at speed minima also fall at the apex
/// of out-and-back strokes, and the two halves are time mirrors of each
/// other; an order-free summary puts them in the same class, so the branch's
/// states can re-join them into one gesture during re-estimation (a resampled
/// trajectory separates them, and re-estimation does not recover).
fn summary(standardised: &Array2<f64>, start: usize, end: usize, is_velocity: &[bool]) -> Vec<f64> {
    let frames = standardised.slice(s![start..end, ..]);
    let n = (end - start) as f64;
    let mut out = Vec::with_capacity(3 * is_velocity.len());
    for (column, &velocity) in frames.columns().into_iter().zip(is_velocity) {
        if velocity {
            out.push(column.iter().map(|v| v.abs()).sum::<f64>() / n);
        } else {
            let (min, max) = column
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v), hi.max(v))
                });
            out.extend([column.sum() / n, min, max]);
        }
    }
    out
}

pub(super) fn summaries(
    standardised: &[Array2<f64>],
    segments: &[(usize, RawSegment)],
    is_velocity: &[bool],
) -> Array2<f64> {
    let width = is_velocity.iter().map(|&v| if v { 1 } else { 3 }).sum();
    let mut data = Array2::zeros((segments.len(), width));
    for (mut row, (session, segment)) in data.rows_mut().into_iter().zip(segments) {
        let values = summary(
            &standardised[*session],
            segment.start,
            segment.end,
            is_velocity,
        );
        row.iter_mut().zip(values).for_each(|(r, v)| *r = v);
    }
    data
}

/// Which of `dims` columns are velocities.
pub(super) fn velocity_mask(velocity_columns: &[usize], dims: usize) -> Vec<bool> {
    let mut mask = vec![false; dims];
    for &c in velocity_columns {
        mask[c] = true;
    }
    mask
}

/// Spreads a segment's frames evenly over `states` states.
pub(super) fn split_evenly(alignment: &mut SessionAlignment, segment: RawSegment, states: usize) {
    let length = segment.end - segment.start;
    for (i, t) in (segment.start..segment.end).enumerate() {
        alignment.within_state[t] = (i * states / length) as u8;
    }
}

/// Micro-clusters per class before Ward merging.
const OVER_CLUSTERING: usize = 3;

/// Merges the `k` clusters of `labels` (over the rows of `data`) down to
/// `target` by Ward's criterion, greedily, and renumbers them `0..target`.
fn ward_merge(data: ArrayView2<'_, f64>, labels: &[usize], k: usize, target: usize) -> Vec<usize> {
    let dims = data.ncols();
    let mut count = vec![0.0f64; k];
    let mut centre = vec![vec![0.0f64; dims]; k];
    for (row, &l) in data.rows().into_iter().zip(labels) {
        count[l] += 1.0;
        for (c, &x) in centre[l].iter_mut().zip(row) {
            *c += x;
        }
    }
    for (c, &n) in centre.iter_mut().zip(&count) {
        c.iter_mut().for_each(|v| *v /= n.max(1.0));
    }
    // Union-find style: `parent[i]` is the cluster `i` was merged into.
    let mut alive: Vec<bool> = count.iter().map(|&n| n > 0.0).collect();
    let mut parent: Vec<usize> = (0..k).collect();
    let cost = |a: usize, b: usize, count: &[f64], centre: &[Vec<f64>]| {
        let d: f64 = centre[a]
            .iter()
            .zip(&centre[b])
            .map(|(x, y)| (x - y).powi(2))
            .sum();
        count[a] * count[b] / (count[a] + count[b]) * d
    };
    while alive.iter().filter(|&&a| a).count() > target {
        let mut best = (f64::INFINITY, 0, 0);
        for a in (0..k).filter(|&a| alive[a]) {
            for b in (a + 1..k).filter(|&b| alive[b]) {
                let c = cost(a, b, &count, &centre);
                if c < best.0 {
                    best = (c, a, b);
                }
            }
        }
        let (_, a, b) = best;
        let n = count[a] + count[b];
        let merged: Vec<f64> = centre[a]
            .iter()
            .zip(&centre[b])
            .map(|(x, y)| (x * count[a] + y * count[b]) / n)
            .collect();
        centre[a] = merged;
        count[a] = n;
        alive[b] = false;
        parent[b] = a;
    }
    let root = |mut i: usize| {
        while parent[i] != i {
            i = parent[i];
        }
        i
    };
    let mut number = vec![usize::MAX; k];
    let mut next = 0;
    labels
        .iter()
        .map(|&l| {
            let r = root(l);
            if number[r] == usize::MAX {
                number[r] = next;
                next += 1;
            }
            number[r]
        })
        .collect()
}

/// The initial alignment of every session (already validated to be at least
/// one minimum segment long).
pub(super) fn initial_alignment(
    params: &ClusterParams,
    sessions: &[ArrayView2<'_, f32>],
    standardised: &[Array2<f64>],
    rng: &mut ChaCha8Rng,
) -> Result<Vec<SessionAlignment>, ClusterError> {
    let config = params.config();
    let dims = sessions.first().map_or(0, |f| f.ncols());
    let is_velocity = velocity_mask(&config.velocity_columns, dims);
    let mut all = Vec::new();
    for (session, features) in sessions.iter().enumerate() {
        let speed = arm_speed(
            *features,
            &config.velocity_columns,
            config.speed_smoothing_frames,
        );
        let cuts = cut_at_speed_minima(
            &speed,
            params.min_segment_frames(),
            config.init_max_segment_frames,
            config.cut_prominence_ratio,
        );
        all.extend(cuts.into_iter().map(|(start, end)| {
            (
                session,
                RawSegment {
                    start,
                    end,
                    class: 0,
                },
            )
        }));
    }
    if all.len() < config.n_classes {
        return Err(ClusterError::TooFewSegments {
            classes: config.n_classes,
            segments: all.len(),
        });
    }
    let summary = summaries(standardised, &all, &is_velocity);
    // Over-cluster, then merge by Ward's criterion: k-means straight to M
    // merges small distinct gestures and splits large varied ones; Ward's
    // merge cost n_a·n_b/(n_a+n_b)·|c_a − c_b|² keeps small tight groups apart.
    let micro = (OVER_CLUSTERING * config.n_classes).min(all.len());
    let fine = kmeans(
        summary.view(),
        micro,
        config.kmeans_restarts,
        config.kmeans_max_iterations,
        rng,
    );
    let labels = ward_merge(summary.view(), &fine, micro, config.n_classes);
    let mut alignments: Vec<SessionAlignment> = sessions
        .iter()
        .map(|f| SessionAlignment {
            segments: Vec::new(),
            within_state: vec![0; f.nrows()],
        })
        .collect();
    for ((session, mut segment), class) in all.into_iter().zip(labels) {
        segment.class = class;
        split_evenly(&mut alignments[session], segment, config.states_per_branch);
        alignments[session].segments.push(segment);
    }
    Ok(alignments)
}

/// Segments per class in `alignments`.
pub(super) fn segment_counts(alignments: &[SessionAlignment], n_classes: usize) -> Vec<usize> {
    let mut counts = vec![0; n_classes];
    for segment in alignments.iter().flat_map(|a| &a.segments) {
        counts[segment.class] += 1;
    }
    counts
}

/// Gives every class without segments half of the class with the largest
/// scatter (the summed squared deviation of its standardised frames from its
/// mean, among classes of at least two segments: a class that holds two
/// gestures scatters most, whatever its size), split by 2-means on the
/// segment summaries. Returns how many classes were re-seeded.
pub(super) fn reseed_empty_classes(
    params: &ClusterParams,
    alignments: &mut [SessionAlignment],
    standardised: &[Array2<f64>],
    rng: &mut ChaCha8Rng,
) -> usize {
    let config = params.config();
    let dims = standardised.first().map_or(0, |z| z.ncols());
    let is_velocity = velocity_mask(&config.velocity_columns, dims);
    let mut reseeded = 0;
    for empty in 0..config.n_classes {
        let counts = segment_counts(alignments, config.n_classes);
        if counts[empty] > 0 {
            continue;
        }
        let scatter = class_scatter(alignments, standardised, config.n_classes);
        let Some(donor) = (0..config.n_classes)
            .filter(|&c| counts[c] >= 2)
            .max_by(|&a, &b| scatter[a].total_cmp(&scatter[b]).then(b.cmp(&a)))
        else {
            return reseeded;
        };
        let members = class_members(alignments, donor);
        let member_segments: Vec<(usize, RawSegment)> = members
            .iter()
            .map(|&(session, i)| (session, alignments[session].segments[i]))
            .collect();
        let halves = kmeans(
            summaries(standardised, &member_segments, &is_velocity).view(),
            2,
            config.kmeans_restarts,
            config.kmeans_max_iterations,
            rng,
        );
        for (&(session, i), half) in members.iter().zip(halves) {
            if half == 1 {
                alignments[session].segments[i].class = empty;
            }
        }
        reseeded += 1;
    }
    reseeded
}

/// Per class, Σ over its frames of the squared distance of the standardised
/// features from the class mean.
fn class_scatter(
    alignments: &[SessionAlignment],
    standardised: &[Array2<f64>],
    n_classes: usize,
) -> Vec<f64> {
    let dims = standardised.first().map_or(0, |z| z.ncols());
    let mut sum = vec![vec![0.0f64; dims]; n_classes];
    let mut sum_sq = vec![vec![0.0f64; dims]; n_classes];
    let mut n = vec![0usize; n_classes];
    for (a, z) in alignments.iter().zip(standardised) {
        for segment in &a.segments {
            for row in z.slice(s![segment.start..segment.end, ..]).rows() {
                for (d, &x) in row.iter().enumerate() {
                    sum[segment.class][d] += x;
                    sum_sq[segment.class][d] += x * x;
                }
            }
            n[segment.class] += segment.end - segment.start;
        }
    }
    (0..n_classes)
        .map(|c| {
            (0..dims)
                .map(|d| sum_sq[c][d] - sum[c][d] * sum[c][d] / n[c].max(1) as f64)
                .sum()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_at_the_speed_minimum_within_bounds() {
        // Two bumps of speed with a valley at frame 10.
        let speed: Vec<f64> = (0..20)
            .map(|t| ((t as f64) * std::f64::consts::PI / 10.0).sin().abs() + 0.01 * t as f64)
            .collect();
        let cuts = cut_at_speed_minima(&speed, 4, 12, 0.2);
        assert_eq!(cuts, vec![(0, 10), (10, 20)]);
    }

    #[test]
    fn forces_a_cut_when_a_segment_would_be_too_long() {
        let speed: Vec<f64> = (0..30).map(|t| t as f64).collect();
        let cuts = cut_at_speed_minima(&speed, 4, 10, 0.2);
        assert!(cuts.iter().all(|(s, e)| (4..=10).contains(&(e - s))));
        assert_eq!(cuts.first().map(|c| c.0), Some(0));
        assert_eq!(cuts.last().map(|c| c.1), Some(30));
        assert!(cuts.windows(2).all(|w| w[0].1 == w[1].0));
    }
}
