//! The parallel-branch HMM (§3.1): M branches of S left-to-right states, one
//! diagonal Gaussian per state, and its maximum-likelihood re-estimation from a
//! hard (Viterbi or initial) alignment.

use ndarray::{Array1, Array2, ArrayView1, ArrayView2};

use gestus_core::segment::GestureSegment;

/// Smallest and largest self-transition probability re-estimation may give:
/// a state whose visits all lasted exactly the minimum would otherwise get
/// log 0 and could never stretch again.
const SELF_PROBABILITY_RANGE: (f64, f64) = (1e-3, 1.0 - 1e-3);
/// Pseudo-count added to each branch's entry count, so that a class that lost
/// its segments can still be entered.
const ENTRY_PSEUDO_COUNT: f64 = 1e-3;

/// One gesture segment of an alignment: frames `start..end` of one session
/// belong to branch `class`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct RawSegment {
    pub start: usize,
    pub end: usize,
    pub class: usize,
}

impl RawSegment {
    /// This segment as a [`GestureSegment`] of session `session`.
    pub(super) fn in_session(&self, session: usize) -> GestureSegment {
        GestureSegment {
            session,
            start_frame: self.start,
            end_frame: self.end,
            class: self.class,
        }
    }
}

/// A hard alignment of one session: its segments (tiling the session) and,
/// per frame, which state of its segment's branch emits it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SessionAlignment {
    pub segments: Vec<RawSegment>,
    pub within_state: Vec<u8>,
}

/// Every segment of `class`, as (session, segment index), in session order.
pub(super) fn class_members(alignments: &[SessionAlignment], class: usize) -> Vec<(usize, usize)> {
    alignments
        .iter()
        .enumerate()
        .flat_map(|(session, a)| {
            a.segments
                .iter()
                .enumerate()
                .filter(|(_, s)| s.class == class)
                .map(move |(i, _)| (session, i))
        })
        .collect()
}

/// Column statistics over all training frames.
#[derive(Debug, Clone)]
pub(super) struct GlobalStats {
    pub mean: Array1<f64>,
    pub variance: Array1<f64>,
}

/// Sufficient statistics of a hard alignment: per state (row
/// `class · S + s`) its frame count, per-column sums and sums of squares;
/// per class its visits (segments).
#[derive(Debug, Clone)]
pub(super) struct StateStats {
    pub states_per_branch: usize,
    pub frames: Vec<usize>,
    pub sums: Array2<f64>,
    pub squares: Array2<f64>,
    pub visits: Vec<usize>,
}

impl StateStats {
    pub fn from_alignments(
        n_classes: usize,
        states_per_branch: usize,
        sessions: &[ArrayView2<'_, f32>],
        alignments: &[SessionAlignment],
    ) -> Self {
        let dims = sessions.first().map_or(0, |f| f.ncols());
        let n_states = n_classes * states_per_branch;
        let mut stats = Self {
            states_per_branch,
            frames: vec![0; n_states],
            sums: Array2::zeros((n_states, dims)),
            squares: Array2::zeros((n_states, dims)),
            visits: vec![0; n_classes],
        };
        for (features, alignment) in sessions.iter().zip(alignments) {
            for segment in &alignment.segments {
                stats.visits[segment.class] += 1;
                for t in segment.start..segment.end {
                    let k =
                        segment.class * states_per_branch + usize::from(alignment.within_state[t]);
                    stats.frames[k] += 1;
                    let mut sum = stats.sums.row_mut(k);
                    let mut square = stats.squares.row_mut(k);
                    for (d, &x) in features.row(t).iter().enumerate() {
                        let x = f64::from(x);
                        sum[d] += x;
                        square[d] += x * x;
                    }
                }
            }
        }
        stats
    }

    /// Emission log-likelihood (nats) of the frames of class `class` under
    /// the diagonal Gaussians fitted to them (variances floored), summed
    /// over its states; with `other`, of the two classes' frames pooled
    /// state by state (state s of one with state s of the other).
    pub fn class_log_likelihood(
        &self,
        class: usize,
        other: Option<usize>,
        variance_floor: ArrayView1<'_, f64>,
    ) -> f64 {
        let s_n = self.states_per_branch;
        (0..s_n)
            .map(|s| {
                let rows: Vec<usize> = std::iter::once(class)
                    .chain(other)
                    .map(|c| c * s_n + s)
                    .collect();
                let n: f64 = rows.iter().map(|&k| self.frames[k] as f64).sum();
                if n == 0.0 {
                    return 0.0;
                }
                (0..self.sums.ncols())
                    .map(|d| {
                        let sum: f64 = rows.iter().map(|&k| self.sums[(k, d)]).sum();
                        let square: f64 = rows.iter().map(|&k| self.squares[(k, d)]).sum();
                        let mean = sum / n;
                        let scatter = (square - n * mean * mean).max(0.0);
                        let variance = (scatter / n).max(variance_floor[d]);
                        -0.5 * (n * (2.0 * std::f64::consts::PI * variance).ln()
                            + scatter / variance)
                    })
                    .sum::<f64>()
            })
            .sum()
    }
}

/// A trained parallel-branch HMM. State `k = class · S + s` is state `s` of
/// branch `class`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterModel {
    pub(super) states_per_branch: usize,
    pub(super) min_state_frames: usize,
    pub(super) means: Array2<f64>,
    pub(super) variances: Array2<f64>,
    /// log P(stay) of each state once its minimum is served, M × S.
    pub(super) log_self: Array2<f64>,
    /// log P(leave): to the next state, or out of the branch for the last.
    pub(super) log_leave: Array2<f64>,
    /// log P(branch m is entered), at a session start or after any branch.
    pub(super) log_entry: Array1<f64>,
    /// Precomputed `1 / variance`, K × D.
    pub(super) inverse_variances: Array2<f64>,
    /// Precomputed `-½ Σ_d ln(2π σ²_d)`, per state.
    pub(super) log_normalisers: Array1<f64>,
}

impl ClusterModel {
    /// M, the number of gesture classes.
    pub fn n_classes(&self) -> usize {
        self.log_entry.len()
    }

    /// S, the states per branch.
    pub fn states_per_branch(&self) -> usize {
        self.states_per_branch
    }

    /// The least number of frames each state holds per visit.
    pub fn min_state_frames(&self) -> usize {
        self.min_state_frames
    }

    /// The shortest segment the model can decode: S · min_state_frames.
    pub fn min_segment_frames(&self) -> usize {
        self.states_per_branch * self.min_state_frames
    }

    /// Feature columns.
    pub fn dims(&self) -> usize {
        self.means.ncols()
    }

    /// State means, (M · S) × D, row `class · S + s`.
    pub fn means(&self) -> ArrayView2<'_, f64> {
        self.means.view()
    }

    /// State variances (diagonal covariances), (M · S) × D.
    pub fn variances(&self) -> ArrayView2<'_, f64> {
        self.variances.view()
    }

    /// Natural-log self-transition probabilities, M × S (applied once a state
    /// has held its minimum frames).
    pub fn log_self_transitions(&self) -> ArrayView2<'_, f64> {
        self.log_self.view()
    }

    /// Natural-log branch-entry probabilities, M: the initial distribution and
    /// the distribution of the branch entered after any branch's last state.
    pub fn log_entry(&self) -> ArrayView1<'_, f64> {
        self.log_entry.view()
    }

    /// log N(x; μ_k, diag σ²_k).
    pub(super) fn log_emission(&self, state: usize, x: &[f64]) -> f64 {
        let mean = self.means.row(state);
        let inverse_variance = self.inverse_variances.row(state);
        let mut mahalanobis = 0.0;
        for ((&xd, &md), &id) in x.iter().zip(mean.iter()).zip(inverse_variance.iter()) {
            let diff = xd - md;
            mahalanobis += diff * diff * id;
        }
        self.log_normalisers[state] - 0.5 * mahalanobis
    }

    /// Maximum-likelihood parameters from hard alignments of `sessions`.
    /// States with no frames (a branch no segment uses) take the global
    /// statistics; every variance is floored at `variance_floor`.
    pub(super) fn estimate(
        n_classes: usize,
        states_per_branch: usize,
        min_state_frames: usize,
        sessions: &[ArrayView2<'_, f32>],
        alignments: &[SessionAlignment],
        global: &GlobalStats,
        variance_floor: ArrayView1<'_, f64>,
    ) -> Self {
        let dims = global.mean.len();
        let n_states = n_classes * states_per_branch;
        let stats = StateStats::from_alignments(n_classes, states_per_branch, sessions, alignments);
        let StateStats {
            frames,
            sums,
            squares,
            visits,
            ..
        } = stats;
        let mut means = Array2::<f64>::zeros((n_states, dims));
        let mut variances = Array2::<f64>::zeros((n_states, dims));
        let mut self_probabilities = Array2::<f64>::zeros((n_classes, states_per_branch));
        for k in 0..n_states {
            let (class, s) = (k / states_per_branch, k % states_per_branch);
            let n = frames[k] as f64;
            for d in 0..dims {
                let (mean, variance) = if frames[k] == 0 {
                    (global.mean[d], global.variance[d])
                } else {
                    let mean = sums[(k, d)] / n;
                    (mean, squares[(k, d)] / n - mean * mean)
                };
                means[(k, d)] = mean;
                variances[(k, d)] = variance.max(variance_floor[d]);
            }
            // Each visit serves min_state_frames forced frames, then stays
            // (free frames) or leaves once.
            let v = visits[class] as f64;
            self_probabilities[(class, s)] = if visits[class] == 0 {
                0.5
            } else {
                let free = n - (min_state_frames as f64) * v;
                free / (free + v)
            }
            .clamp(SELF_PROBABILITY_RANGE.0, SELF_PROBABILITY_RANGE.1);
        }

        let total_visits: usize = visits.iter().sum();
        let denominator = total_visits as f64 + ENTRY_PSEUDO_COUNT * n_classes as f64;
        let entry_probabilities = visits
            .iter()
            .map(|&v| (v as f64 + ENTRY_PSEUDO_COUNT) / denominator)
            .collect();
        Self::from_parts(
            min_state_frames,
            means,
            variances,
            self_probabilities.view(),
            entry_probabilities,
        )
    }

    /// A model from its parameters: state means and variances ((M · S) × D),
    /// self-transition probabilities (M × S, in (0, 1)) and branch-entry
    /// probabilities (M, summing to 1).
    pub(super) fn from_parts(
        min_state_frames: usize,
        means: Array2<f64>,
        variances: Array2<f64>,
        self_probabilities: ArrayView2<'_, f64>,
        entry_probabilities: Array1<f64>,
    ) -> Self {
        let inverse_variances = variances.mapv(|v| 1.0 / v);
        let log_normalisers = variances
            .rows()
            .into_iter()
            .map(|row| {
                -0.5 * row
                    .iter()
                    .map(|&v| (2.0 * std::f64::consts::PI * v).ln())
                    .sum::<f64>()
            })
            .collect();
        Self {
            states_per_branch: self_probabilities.ncols(),
            min_state_frames,
            means,
            variances,
            log_self: self_probabilities.mapv(f64::ln),
            log_leave: self_probabilities.mapv(|p| (1.0 - p).ln()),
            log_entry: entry_probabilities.mapv(f64::ln),
            inverse_variances,
            log_normalisers,
        }
    }
}
