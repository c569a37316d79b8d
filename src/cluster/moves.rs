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
use super::kmeans::kmeans;
use super::model::{RawSegment, SessionAlignment, StateStats};
use super::ClusterParams;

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

    let mut moves: Vec<(f64, Merge, &Split)> = merges
        .into_iter()
        .filter_map(|(merge, delta)| {
            let (a, b) = merge.classes();
            splits
                .iter()
                .filter(|s| s.class != a && s.class != b)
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
    let members: Vec<(usize, usize)> = alignments
        .iter()
        .enumerate()
        .flat_map(|(session, a)| {
            a.segments
                .iter()
                .enumerate()
                .filter(|(_, s)| s.class == class)
                .map(move |(i, _)| (session, i))
        })
        .collect();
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

/// Two classes merged into the first: pooled (segments unchanged) or joined
/// (a segment of `first` directly followed by one of `second` becomes one).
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
        let (keep, emptied) = self.classes();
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
                    segment.class = keep;
                }
            }
        }
    }
}
