//! Duration-constrained Viterbi decoding of the parallel-branch HMM, in the
//! log domain.
//!
//! Every state visit lasts at least `d = min_state_frames` frames: the first
//! `d` frames are forced (probability 1, as in a chain of `d` tied states),
//! after which the state stays with `P(self)` or leaves. Instead of expanding
//! the chain, the decoder keeps a sliding sum of each state's last `d`
//! emission log-likelihoods, so a visit's forced run costs O(1):
//!
//! - `enter[t][k]`: best score of frames `< t` with a visit of `k` starting at `t`;
//! - `occ[t][k]`: best score of frames `≤ t` in `k` with at least `d` frames served,
//!   `max(occ[t-1][k] + log P(self) + e[t][k], enter[t-d+1][k] + Σ e[t-d+1..=t][k])`.
//!
//! The cross-branch transition (last state of any branch → first state of any
//! branch) factors as `max_m' (occ[t-1][last of m'] + log P(leave)) + log π_m`,
//! so it is taken once per frame: O(T · (M·S + M)) time overall, plus the
//! emissions. Back-pointers are one flag per (frame, state) and one branch
//! per frame.

use ndarray::ArrayView2;

use super::error::ClusterError;
use super::input::validate_session;
use super::model::{ClusterModel, RawSegment, SessionAlignment};
use gestus_core::segment::GestureSegment;

/// The best segmentation of one session under a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoding {
    /// Gesture segments tiling the session, in time order.
    pub segments: Vec<GestureSegment>,
    /// Log-likelihood of the features and the best path, nats.
    pub log_likelihood: f64,
}

impl ClusterModel {
    /// Segments one session's features (T × D, D = [`dims`](Self::dims)) into
    /// gesture classes. `session` only labels the returned segments.
    pub fn decode(
        &self,
        session: usize,
        features: ArrayView2<'_, f32>,
    ) -> Result<Decoding, ClusterError> {
        validate_session(session, features, self.dims(), self.min_segment_frames())?;
        let (alignment, log_likelihood) = self.decode_alignment(features);
        Ok(Decoding {
            segments: alignment
                .segments
                .iter()
                .map(|s| s.in_session(session))
                .collect(),
            log_likelihood,
        })
    }

    /// The Viterbi alignment and its log-likelihood. `features` must be
    /// valid (finite, D columns, at least S · d frames).
    pub(super) fn decode_alignment(
        &self,
        features: ArrayView2<'_, f32>,
    ) -> (SessionAlignment, f64) {
        let n_frames = features.nrows();
        let n_branch_states = self.states_per_branch;
        let n_states = self.means.nrows();
        let last = n_branch_states - 1;
        let d = self.min_state_frames;
        let log_self: Vec<f64> = self.log_self.iter().copied().collect();
        let log_leave: Vec<f64> = self.log_leave.iter().copied().collect();

        let mut x = vec![0.0f64; self.dims()];
        // Rings of the last d frames; ring slot of frame t is t % d.
        let mut emission_ring = vec![0.0f64; d * n_states];
        let mut enter_ring = vec![f64::NEG_INFINITY; d * n_states];
        let mut window = vec![0.0f64; n_states];
        let mut occ_prev = vec![f64::NEG_INFINITY; n_states];
        let mut occ = vec![f64::NEG_INFINITY; n_states];
        // true: the visit's forced run ended at this (frame, state).
        let mut fresh_back = vec![false; n_frames * n_states];
        // The branch whose last state was left to make the entry at frame t.
        let mut exit_back = vec![0u32; n_frames];

        for t in 0..n_frames {
            for (xd, &f) in x.iter_mut().zip(features.row(t)) {
                *xd = f64::from(f);
            }
            let slot = t % d;
            let emissions = &mut emission_ring[slot * n_states..(slot + 1) * n_states];
            for (k, e) in emissions.iter_mut().enumerate() {
                let new = self.log_emission(k, &x);
                // The slot still holds frame t - d (or 0 before the ring fills).
                window[k] += new - *e;
                *e = new;
            }

            let enter = &mut enter_ring[slot * n_states..(slot + 1) * n_states];
            if t == 0 {
                enter.fill(f64::NEG_INFINITY);
                for (m, &log_entry) in self.log_entry.iter().enumerate() {
                    enter[m * n_branch_states] = log_entry;
                }
            } else {
                let mut best_exit = f64::NEG_INFINITY;
                let mut best_branch = 0;
                for m in 0..self.n_classes() {
                    let k = m * n_branch_states + last;
                    let score = occ_prev[k] + log_leave[k];
                    if score > best_exit {
                        best_exit = score;
                        best_branch = m;
                    }
                }
                exit_back[t] = best_branch as u32;
                for (m, &log_entry) in self.log_entry.iter().enumerate() {
                    let first = m * n_branch_states;
                    enter[first] = best_exit + log_entry;
                    for k in first + 1..first + n_branch_states {
                        enter[k] = occ_prev[k - 1] + log_leave[k - 1];
                    }
                }
            }

            let fresh_start = (t + 1).checked_sub(d);
            let back = &mut fresh_back[t * n_states..(t + 1) * n_states];
            for k in 0..n_states {
                let stay = occ_prev[k] + log_self[k] + emission_ring[slot * n_states + k];
                let fresh = match fresh_start {
                    Some(u) => enter_ring[(u % d) * n_states + k] + window[k],
                    None => f64::NEG_INFINITY,
                };
                if fresh > stay {
                    occ[k] = fresh;
                    back[k] = true;
                } else {
                    occ[k] = stay;
                }
            }
            std::mem::swap(&mut occ, &mut occ_prev);
        }

        let mut best = f64::NEG_INFINITY;
        let mut k = last;
        for m in 0..self.n_classes() {
            let candidate = m * n_branch_states + last;
            if occ_prev[candidate] > best {
                best = occ_prev[candidate];
                k = candidate;
            }
        }

        // Back-trace. Only finite-score nodes are on the best path, and those
        // never point before frame 0.
        let mut within_state = vec![0u8; n_frames];
        let mut segments = Vec::new();
        let mut segment_end = n_frames;
        let mut t = n_frames - 1;
        loop {
            let s = k % n_branch_states;
            while !fresh_back[t * n_states + k] {
                within_state[t] = s as u8;
                t -= 1;
            }
            let start = t + 1 - d;
            within_state[start..=t].fill(s as u8);
            if s > 0 {
                k -= 1;
                t = start - 1;
                continue;
            }
            segments.push(RawSegment {
                start,
                end: segment_end,
                class: k / n_branch_states,
            });
            if start == 0 {
                break;
            }
            segment_end = start;
            k = exit_back[start] as usize * n_branch_states + last;
            t = start - 1;
        }
        segments.reverse();
        (
            SessionAlignment {
                segments,
                within_state,
            },
            best,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array1, Array2};

    /// A 1-D model with the given state means (M · S of them), variances,
    /// self-transition probabilities (M × S) and entry probabilities.
    fn model(
        states_per_branch: usize,
        min_state_frames: usize,
        means: &[f64],
        variances: &[f64],
        self_probabilities: &[f64],
        entry_probabilities: &[f64],
    ) -> ClusterModel {
        let n_classes = entry_probabilities.len();
        ClusterModel::from_parts(
            min_state_frames,
            Array2::from_shape_vec((means.len(), 1), means.to_vec()).unwrap_or_default(),
            Array2::from_shape_vec((variances.len(), 1), variances.to_vec()).unwrap_or_default(),
            Array2::from_shape_vec((n_classes, states_per_branch), self_probabilities.to_vec())
                .unwrap_or_default()
                .view(),
            Array1::from(entry_probabilities.to_vec()),
        )
    }

    fn features(values: &[f32]) -> Array2<f32> {
        Array2::from_shape_vec((values.len(), 1), values.to_vec()).unwrap_or_default()
    }

    /// Score of one per-frame state path under the model's semantics, by
    /// decomposing it into visits; None if the path is not allowed.
    fn path_score(model: &ClusterModel, x: &[f32], path: &[usize]) -> Option<f64> {
        let s_n = model.states_per_branch;
        let d = model.min_state_frames;
        let flat = |a: &Array2<f64>, k: usize| a[(k / s_n, k % s_n)];
        let mut visits: Vec<(usize, usize)> = Vec::new();
        for &k in path {
            match visits.last_mut() {
                Some((state, length)) if *state == k => *length += 1,
                _ => visits.push((k, 1)),
            }
        }
        let (first, _) = visits[0];
        if first % s_n != 0 || visits.last().map(|v| v.0 % s_n) != Some(s_n - 1) {
            return None;
        }
        let mut score = model.log_entry[first / s_n];
        for (i, &(k, length)) in visits.iter().enumerate() {
            if length < d {
                return None;
            }
            score += (length - d) as f64 * flat(&model.log_self, k);
            if let Some(&(next, _)) = visits.get(i + 1) {
                if k % s_n < s_n - 1 {
                    if next != k + 1 {
                        return None;
                    }
                } else {
                    if next % s_n != 0 {
                        return None;
                    }
                    score += model.log_entry[next / s_n];
                }
                score += flat(&model.log_leave, k);
            }
        }
        for (t, &k) in path.iter().enumerate() {
            score += model.log_emission(k, &[f64::from(x[t])]);
        }
        Some(score)
    }

    /// The best path and score over all K^T state sequences.
    fn brute_force(model: &ClusterModel, x: &[f32]) -> (Vec<usize>, f64) {
        let n_states = model.means.nrows();
        let mut best = (Vec::new(), f64::NEG_INFINITY);
        let mut path = vec![0usize; x.len()];
        loop {
            if let Some(score) = path_score(model, x, &path) {
                if score > best.1 {
                    best = (path.clone(), score);
                }
            }
            let mut i = 0;
            while i < path.len() {
                path[i] += 1;
                if path[i] < n_states {
                    break;
                }
                path[i] = 0;
                i += 1;
            }
            if i == path.len() {
                return best;
            }
        }
    }

    fn decoded_path(model: &ClusterModel, alignment: &SessionAlignment) -> Vec<usize> {
        let mut path = vec![0; alignment.within_state.len()];
        for segment in &alignment.segments {
            let span = segment.start..segment.end;
            for (k, &s) in path[span.clone()]
                .iter_mut()
                .zip(&alignment.within_state[span])
            {
                *k = segment.class * model.states_per_branch + usize::from(s);
            }
        }
        path
    }

    #[test]
    fn hand_worked_path() {
        // Branch 0 rests near 0 then 1, branch 1 near 10 then 11; the data
        // visit branch 0, branch 1, then branch 0 again.
        let model = model(
            2,
            1,
            &[0.0, 1.0, 10.0, 11.0],
            &[0.1; 4],
            &[0.5; 4],
            &[0.5, 0.5],
        );
        let x = [0.0, 0.1, 1.0, 0.9, 10.0, 11.0, 11.1, 0.0, 1.0];
        let decoding = model.decode(3, features(&x).view());
        let decoding = decoding.unwrap_or_else(|e| panic!("{e}"));
        let spans: Vec<(usize, usize, usize, usize)> = decoding
            .segments
            .iter()
            .map(|s| (s.session, s.start_frame, s.end_frame, s.class))
            .collect();
        assert_eq!(spans, vec![(3, 0, 4, 0), (3, 4, 7, 1), (3, 7, 9, 0)]);
        let (alignment, _) = model.decode_alignment(features(&x).view());
        assert_eq!(alignment.within_state, vec![0, 0, 1, 1, 0, 1, 1, 0, 1]);
    }

    #[test]
    fn matches_brute_force_without_minimum() {
        let model = model(
            2,
            1,
            &[0.0, 1.3, 2.1, 0.7],
            &[0.4, 0.9, 0.3, 1.7],
            &[0.6, 0.3, 0.8, 0.55],
            &[0.35, 0.65],
        );
        let x = [0.2, 1.1, 2.4, 0.1, 0.6, 1.9, 2.2, 0.9];
        let (path, score) = brute_force(&model, &x);
        let (alignment, ll) = model.decode_alignment(features(&x).view());
        assert!(
            (ll - score).abs() < 1e-9,
            "viterbi {ll} vs brute force {score}"
        );
        assert_eq!(decoded_path(&model, &alignment), path);
    }

    #[test]
    fn matches_brute_force_with_minimum_state_duration() {
        // d = 2: every state visit lasts ≥ 2 frames, every segment ≥ 4.
        let model = model(
            2,
            2,
            &[0.0, 1.3, 2.1, 0.7],
            &[0.4, 0.9, 0.3, 1.7],
            &[0.6, 0.3, 0.8, 0.55],
            &[0.35, 0.65],
        );
        let x = [0.2, 2.4, 1.1, 0.1, 0.6, 1.9, 0.2, 2.2, 0.9];
        let (path, score) = brute_force(&model, &x);
        let (alignment, ll) = model.decode_alignment(features(&x).view());
        assert!(
            (ll - score).abs() < 1e-9,
            "viterbi {ll} vs brute force {score}"
        );
        assert_eq!(decoded_path(&model, &alignment), path);
        assert!(alignment.segments.iter().all(|s| s.end - s.start >= 4));
    }

    #[test]
    fn minimum_duration_overrides_a_short_blip() {
        // A one-frame excursion to branch 1's values cannot become its own
        // segment when segments must last 3 · 2 = 6 frames.
        let model = model(
            3,
            2,
            &[0.0, 0.0, 0.0, 5.0, 5.0, 5.0],
            &[1.0; 6],
            &[0.9; 6],
            &[0.5, 0.5],
        );
        let mut x = vec![0.0f32; 20];
        x[10] = 5.0;
        let decoding = model.decode(0, features(&x).view());
        let segments = decoding.map(|d| d.segments).unwrap_or_default();
        assert!(!segments.is_empty());
        assert!(segments
            .iter()
            .all(|s| s.duration_frames() >= 6 && s.class == 0));
    }

    #[test]
    fn decode_rejects_bad_input() {
        let model = model(1, 2, &[0.0, 1.0], &[1.0, 1.0], &[0.5, 0.5], &[0.5, 0.5]);
        assert_eq!(
            model.decode(0, features(&[0.0]).view()),
            Err(ClusterError::SessionTooShort {
                session: 0,
                frames: 1,
                min_segment_frames: 2
            })
        );
        assert_eq!(
            model.decode(0, features(&[0.0, f32::NAN, 1.0]).view()),
            Err(ClusterError::NonFinite {
                session: 0,
                frame: 1,
                column: 0
            })
        );
        assert_eq!(
            model.decode(2, Array2::<f32>::zeros((4, 3)).view()),
            Err(ClusterError::DimensionMismatch {
                session: 2,
                expected: 1,
                found: 3
            })
        );
    }
}
