//! Split–merge moves for hard EM (after Ueda et al. 2000, "SMEM"): a move
//! merges two classes and splits a third, so M stays fixed, and is kept only
//! if EM from it ends at a higher log-likelihood. This file proposes the
//! moves and ranks them by their predicted gain.
//!
//! The two local optima hard EM settles in on gesture data, and the moves
//! that leave them:
//! - **A gesture split into its phases**: the rise (out) and the fall
//!   (back) of one gesture decoded as two consecutive segments of two
//!   classes. Pooling the two classes state by state would pair the rise's
//!   first state with the fall's first state — a poor model, so a pooling
//!   merge looks costly and is never tried. The *join* merge undoes it:
//!   every segment of class i directly followed by one of class j becomes
//!   one segment of i (its frames spread evenly over the branch's states
//!   again), the remaining segments of j go to i.
//! - **Two gestures in one class**, freeing the class the phases took:
//!   the *split* of class k gives the segments of one of its two 2-means
//!   groups (on the order-free segment summaries of `init.rs`) to the
//!   class the merge emptied.
//!
//! The *pool* merge (two classes become one, segments unchanged) covers two
//! variants of one gesture in two classes.
//!
//! Prediction (SMEM ranks moves by posterior correlation and local KL
//! divergence; with hard assignments both become likelihood differences):
//! the change of the emission log-likelihood of the affected classes' frames
//! under Gaussians refitted to the proposed alignment, merge and split
//! summed. It ignores the transition terms and the re-alignment EM will do,
//! so it only ranks: the best few moves are run, and EM's log-likelihood
//! decides.

use ndarray::{Array1, Array2, ArrayView2};
use rand_chacha::ChaCha8Rng;

use super::init::{split_evenly, summaries, velocity_mask};
use super::model::{class_members, RawSegment, SessionAlignment, StateStats};
use super::params::ClusterParams;
use gestus_core::kmeans::kmeans;

/// A proposed split of `class`: the segments (session, index) that leave
/// it, and the predicted log-likelihood gain.
struct Split {
    class: usize,
    leaving: Vec<(usize, usize)>,
    gain: f64,
}

/// The proposed alignments of the `count` best moves, best first.
#[allow(clippy::too_many_arguments)]
pub(super) fn proposals(
    params: &ClusterParams,
    sessions: &[ArrayView2<'_, f32>],
    alignments: &[SessionAlignment],
    standardised: &[Array2<f64>],
    variance_floor: &Array1<f64>,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<SessionAlignment>> {
    let config = params.config();
    let (n_classes, states) = (config.n_classes, config.states_per_branch);
    let log_likelihood_of = |alignments: &[SessionAlignment], classes: usize| {
        let stats = StateStats::from_alignments(classes, states, sessions, alignments);
        move |c: usize| stats.class_log_likelihood(c, None, variance_floor.view())
    };
    let stats = StateStats::from_alignments(n_classes, states, sessions, alignments);
    let base: Vec<f64> = (0..n_classes)
        .map(|c| stats.class_log_likelihood(c, None, variance_floor.view()))
        .collect();

    let splits: Vec<Split> = (0..n_classes)
        .filter_map(|class| {
            let leaving = split_halves(params, alignments, standardised, class, rng)?;
            let mut relabelled = alignments.to_vec();
            for &(session, i) in &leaving {
                relabelled[session].segments[i].class = n_classes;
            }
            let ll = log_likelihood_of(&relabelled, n_classes + 1);
            Some(Split {
                class,
                gain: ll(class) + ll(n_classes) - base[class],
                leaving,
            })
        })
        .collect();

    let mut merges: Vec<(Merge, f64)> = Vec::new();
    for keep in 0..n_classes {
        for merged in keep + 1..n_classes {
            let pooled = stats.class_log_likelihood(keep, Some(merged), variance_floor.view());
            merges.push((
                Merge::Pool { keep, merged },
                pooled - base[keep] - base[merged],
            ));
        }
    }
    for (first, second) in frequent_successors(alignments, n_classes) {
        let merge = Merge::Join { first, second };
        let mut joined = alignments.to_vec();
        merge.apply(&mut joined, states);
        let ll = log_likelihood_of(&joined, n_classes);
        merges.push((merge, ll(first) - base[first] - base[second]));
    }

    // Each merge empties a class; the best split of another class fills it.
    let mut moves: Vec<(f64, Merge, &Split)> = merges
        .into_iter()
        .filter_map(|(merge, delta)| {
            let (kept, emptied) = merge.classes();
            splits
                .iter()
                .filter(|s| s.class != kept && s.class != emptied)
                .max_by(|x, y| x.gain.total_cmp(&y.gain))
                .map(|split| (delta + split.gain, merge, split))
        })
        .collect();
    moves.sort_by(|x, y| y.0.total_cmp(&x.0));
    moves
        .into_iter()
        .take(count)
        .map(|(predicted, merge, split)| {
            tracing::debug!(
                ?merge,
                split = split.class,
                predicted,
                "split-merge proposal"
            );
            let mut proposed = alignments.to_vec();
            // Split first (into a spare label), as the merge renumbers segments.
            for &(session, i) in &split.leaving {
                proposed[session].segments[i].class = n_classes;
            }
            merge.apply(&mut proposed, states);
            let emptied = merge.classes().1;
            for segment in proposed.iter_mut().flat_map(|a| a.segments.iter_mut()) {
                if segment.class == n_classes {
                    segment.class = emptied;
                }
            }
            proposed
        })
        .collect()
}

/// The segments (session, index) of one of the two 2-means groups of
/// `class`'s segment summaries; None when the class has fewer than two
/// segments or 2-means leaves a group empty.
fn split_halves(
    params: &ClusterParams,
    alignments: &[SessionAlignment],
    standardised: &[Array2<f64>],
    class: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Vec<(usize, usize)>> {
    let config = params.config();
    let members = class_members(alignments, class);
    if members.len() < 2 {
        return None;
    }
    let segments: Vec<(usize, RawSegment)> = members
        .iter()
        .map(|&(session, i)| (session, alignments[session].segments[i]))
        .collect();
    let dims = standardised.first().map_or(0, |z| z.ncols());
    let halves = kmeans(
        summaries(
            standardised,
            &segments,
            &velocity_mask(&config.velocity_columns, dims),
        )
        .view(),
        2,
        config.kmeans_restarts,
        config.kmeans_max_iterations,
        rng,
    );
    let leaving: Vec<(usize, usize)> = members
        .into_iter()
        .zip(halves)
        .filter(|&(_, half)| half == 1)
        .map(|(m, _)| m)
        .collect();
    (!leaving.is_empty() && leaving.len() < segments.len()).then_some(leaving)
}

/// Per class, its most frequent direct successor (another class), if any:
/// the join candidates. A gesture split into phases shows as one class
/// almost always followed by the other; one candidate per class keeps the
/// join predictions, which refit from the frames, at M per round.
fn frequent_successors(alignments: &[SessionAlignment], n_classes: usize) -> Vec<(usize, usize)> {
    let mut follows = vec![vec![0usize; n_classes]; n_classes];
    for alignment in alignments {
        for pair in alignment.segments.windows(2) {
            if pair[0].class != pair[1].class {
                follows[pair[0].class][pair[1].class] += 1;
            }
        }
    }
    follows
        .iter()
        .enumerate()
        .filter_map(|(first, row)| {
            let (second, &n) = row
                .iter()
                .enumerate()
                .max_by_key(|&(j, &n)| (n, usize::MAX - j))?;
            (n > 0).then_some((first, second))
        })
        .collect()
}

/// Two classes merged into one, emptying the other: pooled (segments
/// unchanged) or joined (a segment of `first` directly followed by one of
/// `second` becomes one segment of `first`, its frames spread evenly over
/// the branch's states again; the rest of `second` goes to `first`).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Merge {
    Pool { keep: usize, merged: usize },
    Join { first: usize, second: usize },
}

impl Merge {
    /// (the class that stays, the class the merge empties).
    fn classes(self) -> (usize, usize) {
        match self {
            Merge::Pool { keep, merged } => (keep, merged),
            Merge::Join { first, second } => (first, second),
        }
    }

    fn apply(self, alignments: &mut [SessionAlignment], states: usize) {
        let (kept, emptied) = self.classes();
        for alignment in alignments.iter_mut() {
            if let Merge::Join { first, second } = self {
                let mut joined: Vec<(RawSegment, bool)> =
                    Vec::with_capacity(alignment.segments.len());
                for &segment in &alignment.segments {
                    match joined.last_mut() {
                        Some((last, was_joined))
                            if !*was_joined && last.class == first && segment.class == second =>
                        {
                            last.end = segment.end;
                            *was_joined = true;
                        }
                        _ => joined.push((segment, false)),
                    }
                }
                alignment.segments = joined.iter().map(|&(s, _)| s).collect();
                for &(segment, was_joined) in &joined {
                    if was_joined {
                        split_evenly(alignment, segment, states);
                    }
                }
            }
            for segment in &mut alignment.segments {
                if segment.class == emptied {
                    segment.class = kept;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cluster::ClusterConfig;
    use ndarray::Array2;
    use rand::SeedableRng;

    fn segment(start: usize, end: usize, class: usize) -> RawSegment {
        RawSegment { start, end, class }
    }

    #[test]
    fn a_join_makes_one_segment_of_each_pair_and_relabels_the_rest() {
        let mut alignments = vec![SessionAlignment {
            segments: vec![
                segment(0, 4, 0),
                segment(4, 8, 1),
                segment(8, 12, 2),
                segment(12, 16, 1),
                segment(16, 20, 0),
                segment(20, 24, 1),
                segment(24, 28, 1),
            ],
            within_state: [0, 0, 1, 1].repeat(7),
        }];
        Merge::Join {
            first: 0,
            second: 1,
        }
        .apply(&mut alignments, 2);
        assert_eq!(
            alignments[0].segments,
            vec![
                segment(0, 8, 0),
                segment(8, 12, 2),
                segment(12, 16, 0),
                segment(16, 24, 0),
                segment(24, 28, 0),
            ]
        );
        // Joined segments are spread over the states again; the others keep
        // their alignment.
        let mut expected = vec![0u8, 0, 0, 0, 1, 1, 1, 1];
        expected.extend([0, 0, 1, 1, 0, 0, 1, 1]);
        expected.extend([0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 1, 1]);
        assert_eq!(alignments[0].within_state, expected);
    }

    #[test]
    fn state_log_likelihood_is_the_gaussian_fit() {
        // One class, one state, frames 0 and 2: mean 1, variance 1.
        let features = Array2::from_shape_vec((2, 1), vec![0.0f32, 2.0]).unwrap_or_default();
        let alignments = [SessionAlignment {
            segments: vec![segment(0, 2, 0)],
            within_state: vec![0, 0],
        }];
        let stats = StateStats::from_alignments(1, 1, &[features.view()], &alignments);
        let floor = Array1::from(vec![1e-6]);
        let expected = -0.5 * (2.0 * (2.0 * std::f64::consts::PI).ln() + 2.0);
        let ll = stats.class_log_likelihood(0, None, floor.view());
        assert!((ll - expected).abs() < 1e-12, "{ll} vs {expected}");
        // A floor above the variance replaces it.
        let floor = Array1::from(vec![4.0]);
        let expected = -0.5 * (2.0 * (2.0 * std::f64::consts::PI * 4.0).ln() + 2.0 / 4.0);
        let ll = stats.class_log_likelihood(0, None, floor.view());
        assert!((ll - expected).abs() < 1e-12, "{ll} vs {expected}");
    }

    /// Class 0 holds the rise and class 1 the fall of one gesture (always in
    /// that order); class 2 holds two different poses. The best move joins
    /// the phases and splits the poses apart.
    #[test]
    fn the_best_move_joins_phases_and_splits_a_mixed_class() {
        let bump = |i: usize| 5.0 * (std::f64::consts::PI * i as f64 / 40.0).sin().powi(2);
        let mut pose = Vec::new();
        let mut segments = Vec::new();
        for repeat in 0..8 {
            let start = pose.len();
            pose.extend((0..40).map(bump));
            segments.push(segment(start, start + 20, 0));
            segments.push(segment(start + 20, start + 40, 1));
            let held = if repeat % 2 == 0 { 10.0 } else { -10.0 };
            pose.extend(std::iter::repeat_n(held, 20));
            segments.push(segment(start + 40, start + 60, 2));
        }
        let n = pose.len();
        let mut features = Array2::<f32>::zeros((n, 2));
        for t in 0..n {
            // A little deterministic wobble so no state is exactly constant.
            let wobble = 0.05 * ((t * 7919) % 13) as f64 / 13.0;
            features[(t, 0)] = (pose[t] + wobble) as f32;
            let next = pose[(t + 1).min(n - 1)];
            let previous = pose[t.saturating_sub(1)];
            features[(t, 1)] = ((next - previous) * 20.0) as f32;
        }
        let mut alignment = SessionAlignment {
            segments: segments.clone(),
            within_state: vec![0; n],
        };
        for &s in &segments {
            split_evenly(&mut alignment, s, 4);
        }
        let params = ClusterConfig {
            n_classes: 3,
            states_per_branch: 4,
            min_segment_frames: 4,
            init_max_segment_frames: 80,
            velocity_columns: vec![1],
            ..ClusterConfig::default()
        }
        .check()
        .unwrap_or_else(|e| panic!("{e}"));
        let views = [features.view()];
        let global = crate::cluster::input::global_stats(&views, 2);
        let standardised = crate::cluster::init::standardise(&views, &global);
        let floor = global.variance.mapv(|v| v * 1e-2);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let best = proposals(
            &params,
            &views,
            &[alignment],
            &standardised,
            &floor,
            1,
            &mut rng,
        );
        let best = &best[0][0].segments;
        let class_at = |t: usize| {
            best.iter()
                .find(|s| s.start <= t && t < s.end)
                .map(|s| s.class)
        };
        // Each bump is one segment of one class.
        for repeat in 0..8 {
            let start = 60 * repeat;
            assert!(
                best.iter().any(|s| s.start == start && s.end == start + 40),
                "{best:?}"
            );
            assert_eq!(class_at(start), class_at(0));
        }
        // The two held poses are two classes, neither the bump's.
        assert_ne!(class_at(40), class_at(100));
        assert_ne!(class_at(40), class_at(0));
        assert_ne!(class_at(100), class_at(0));
        assert_eq!(class_at(40), class_at(160));
    }
}
