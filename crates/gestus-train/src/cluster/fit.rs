//! Fitting the parallel-branch HMM: restarts, hard EM and the split–merge
//! rounds.
//!
//! Hard EM: every session is Viterbi-decoded (in parallel with rayon; the
//! results are combined in session order, so a seed gives the same result on
//! any number of threads), then means, variances, self-transition and
//! branch-entry probabilities are re-estimated from the alignment. A class
//! that lost all its segments is re-seeded by splitting the class of largest
//! scatter (summed squared deviation of its standardised frames) with
//! 2-means on its segment summaries. The loop stops when the
//! total log-likelihood improves by less than `relative_tolerance` of its
//! magnitude (not counted right after a re-seed, nor while a class is
//! empty) or after `max_iterations` decodings. The result is the decoding
//! with the highest log-likelihood among those that use all M classes (the
//! last decoding if none does, which only happens when re-seeding keeps
//! failing until the cap).
//!
//! After EM, split–merge rounds (`moves.rs`): the best
//! [`SPLIT_MERGE_CANDIDATES`] proposed moves are run through EM in order and
//! the first that raises the log-likelihood is kept; rounds continue while a
//! move is kept, up to `split_merge_rounds` (10). The whole fit is repeated
//! from `restarts` (2) initialisations, keeping the best.

use indicatif::ProgressBar;
use ndarray::{Array1, ArrayView2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::error::ClusterError;
use super::init;
use super::input::{global_stats, validate_session};
use super::model::{ClusterModel, GlobalStats, SessionAlignment};
use super::moves;
use super::params::ClusterParams;
use crate::progress;
use gestus_core::segment::GestureSegment;

/// Absolute variance floor, for columns that are constant in the whole data.
const MIN_VARIANCE: f64 = 1e-12;

/// The result of [`ClusterParams::fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterFit {
    /// The trained parallel-branch HMM.
    pub model: ClusterModel,
    /// Segments of every session, in session then time order, tiling each
    /// session exactly: the Viterbi decoding under `model`.
    pub segments: Vec<GestureSegment>,
    /// Total log-likelihood (nats) of the returned decoding.
    pub log_likelihood: f64,
    /// Total log-likelihood (nats) of every decoding pass of the EM run that
    /// ended in the returned decoding (the first EM of the chosen restart, or
    /// its last accepted split–merge move's), in order.
    pub log_likelihoods: Vec<f64>,
    /// Whether the relative-tolerance criterion stopped the loop (rather than
    /// the iteration cap).
    pub converged: bool,
    /// How many times an empty class was re-seeded.
    pub reseeded_classes: usize,
    /// Split–merge moves kept (they raised the log-likelihood).
    pub moves_accepted: usize,
    /// Decoding passes over all sessions in the whole fit: every restart,
    /// every EM run of every tried move.
    pub decoding_passes: usize,
}

impl ClusterFit {
    /// The segments with consecutive segments of one class (a branch that
    /// re-entered itself) joined: the gesture segments of the HSMM, whose A
    /// has no self-transitions (§3.1), so a repeated pass is one longer stay.
    pub fn gestures(&self) -> Vec<GestureSegment> {
        let mut out: Vec<GestureSegment> = Vec::with_capacity(self.segments.len());
        for s in &self.segments {
            match out.last_mut() {
                Some(last) if last.session == s.session && last.class == s.class => {
                    last.end_frame = s.end_frame;
                }
                _ => out.push(*s),
            }
        }
        out
    }

    /// How many distinct classes the segments use (M unless re-seeding failed).
    pub fn classes_used(&self) -> usize {
        let mut used = vec![false; self.model.n_classes()];
        for segment in &self.segments {
            used[segment.class] = true;
        }
        used.into_iter().filter(|&u| u).count()
    }
}

/// A spinner with a count of decoded sessions: how many EM runs the
/// split–merge moves take is not known in advance.
impl ClusterParams {
    /// Clusters the sessions' feature matrices (each T × D, the same D for
    /// all) into M gesture classes.
    pub fn fit(&self, sessions: &[ArrayView2<'_, f32>]) -> Result<ClusterFit, ClusterError> {
        let config = self.config();
        let first = sessions.first().ok_or(ClusterError::NoSessions)?;
        let dims = first.ncols();
        if let Some(&column) = config.velocity_columns.iter().find(|&&c| c >= dims) {
            return Err(ClusterError::VelocityColumnOutOfRange { column, dims });
        }
        for (session, features) in sessions.iter().enumerate() {
            validate_session(session, *features, dims, self.min_segment_frames())?;
        }

        let global = global_stats(sessions, dims);
        let variance_floor = global
            .variance
            .mapv(|v| (v * config.variance_floor_ratio).max(MIN_VARIANCE));
        let standardised = init::standardise(sessions, &global);
        let progress = progress::bar(
            config.progress,
            None,
            "clustering {spinner} {pos} sessions decoded, {elapsed}  {msg}",
        );
        let mut best: Option<ClusterFit> = None;
        let mut decoding_passes = 0;
        for restart in 0..config.restarts {
            let seed = config.seed.wrapping_add(restart as u64);
            let fit = self.fit_once(
                sessions,
                &global,
                &variance_floor,
                &standardised,
                seed,
                &progress,
            )?;
            tracing::debug!(
                restart,
                log_likelihood = fit.log_likelihood,
                "cluster restart"
            );
            decoding_passes += fit.decoding_passes;
            if best
                .as_ref()
                .is_none_or(|b| fit.log_likelihood > b.log_likelihood)
            {
                best = Some(fit);
            }
        }
        progress.finish();
        best.map(|fit| ClusterFit {
            decoding_passes,
            ..fit
        })
        .ok_or(ClusterError::NoSessions)
    }

    /// One fit from the initialisation drawn with `seed`: hard EM, then
    /// split–merge moves while they raise the log-likelihood.
    #[allow(clippy::too_many_arguments)]
    fn fit_once(
        &self,
        sessions: &[ArrayView2<'_, f32>],
        global: &GlobalStats,
        variance_floor: &Array1<f64>,
        standardised: &[ndarray::Array2<f64>],
        seed: u64,
        progress: &ProgressBar,
    ) -> Result<ClusterFit, ClusterError> {
        let config = self.config();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let initial = init::initial_alignment(self, sessions, standardised, &mut rng)?;
        let em = Em {
            params: self,
            sessions,
            global,
            variance_floor,
            standardised,
            progress,
        };
        let mut run = em.refine(initial, &mut rng);
        let mut decoding_passes = run.log_likelihoods.len();
        let mut moves_accepted = 0;
        for _ in 0..config.split_merge_rounds {
            let mut improved = false;
            for alignments in moves::proposals(
                self,
                sessions,
                &run.alignments,
                standardised,
                variance_floor,
                SPLIT_MERGE_CANDIDATES,
                &mut rng,
            ) {
                let candidate = em.refine(alignments, &mut rng);
                decoding_passes += candidate.log_likelihoods.len();
                let gain = candidate.log_likelihood - run.log_likelihood;
                tracing::debug!(gain, "cluster split-merge move");
                if gain > config.relative_tolerance * run.log_likelihood.abs() {
                    let reseeded = run.reseeded_classes + candidate.reseeded_classes;
                    run = Refined {
                        reseeded_classes: reseeded,
                        ..candidate
                    };
                    improved = true;
                    moves_accepted += 1;
                    break;
                }
            }
            if !improved {
                break;
            }
        }
        let segments = run
            .alignments
            .iter()
            .enumerate()
            .flat_map(|(session, a)| a.segments.iter().map(move |s| s.in_session(session)))
            .collect();
        Ok(ClusterFit {
            model: run.model,
            segments,
            log_likelihood: run.log_likelihood,
            log_likelihoods: run.log_likelihoods,
            converged: run.converged,
            reseeded_classes: run.reseeded_classes,
            moves_accepted,
            decoding_passes,
        })
    }
}

/// Merge candidates tried per split–merge round.
const SPLIT_MERGE_CANDIDATES: usize = 3;

/// The result of one hard-EM refinement.
struct Refined {
    model: ClusterModel,
    alignments: Vec<SessionAlignment>,
    log_likelihood: f64,
    log_likelihoods: Vec<f64>,
    converged: bool,
    reseeded_classes: usize,
}

/// What hard EM needs, borrowed once for every refinement of a fit.
struct Em<'a, 'f> {
    params: &'a ClusterParams,
    sessions: &'a [ArrayView2<'f, f32>],
    global: &'a GlobalStats,
    variance_floor: &'a Array1<f64>,
    standardised: &'a [ndarray::Array2<f64>],
    progress: &'a ProgressBar,
}

impl Em<'_, '_> {
    fn estimate(&self, alignments: &[SessionAlignment]) -> ClusterModel {
        let config = self.params.config();
        ClusterModel::estimate(
            config.n_classes,
            config.states_per_branch,
            self.params.min_state_frames(),
            self.sessions,
            alignments,
            self.global,
            self.variance_floor.view(),
        )
    }

    /// Viterbi re-estimation from `alignments` until the log-likelihood
    /// stops improving; the best decoding that uses every class.
    fn refine(&self, mut alignments: Vec<SessionAlignment>, rng: &mut ChaCha8Rng) -> Refined {
        let config = self.params.config();
        let mut reseeded_classes =
            init::reseed_empty_classes(self.params, &mut alignments, self.standardised, rng);
        let mut reseeded_last = reseeded_classes > 0;
        let mut model = self.estimate(&alignments);
        let mut log_likelihoods = Vec::new();
        let mut best: Option<(f64, ClusterModel, Vec<SessionAlignment>)> = None;
        let mut converged = false;
        for iteration in 0..config.max_iterations {
            let decoded: Vec<(SessionAlignment, f64)> = self
                .sessions
                .par_iter()
                .map(|features| {
                    let result = model.decode_alignment(*features);
                    self.progress.inc(1);
                    result
                })
                .collect();
            let log_likelihood: f64 = decoded.iter().map(|(_, ll)| ll).sum();
            alignments = decoded.into_iter().map(|(a, _)| a).collect();
            let all_used = init::segment_counts(&alignments, config.n_classes)
                .iter()
                .all(|&c| c > 0);
            converged = all_used
                && !reseeded_last
                && log_likelihoods.last().is_some_and(|&previous: &f64| {
                    log_likelihood - previous <= config.relative_tolerance * previous.abs()
                });
            log_likelihoods.push(log_likelihood);
            self.progress.set_message(format!(
                "iteration {} log-likelihood {log_likelihood:.6e}",
                iteration + 1
            ));
            tracing::debug!(iteration, log_likelihood, all_used, "cluster decoding pass");
            if all_used && best.as_ref().is_none_or(|(b, _, _)| log_likelihood > *b) {
                best = Some((log_likelihood, model.clone(), alignments.clone()));
            }
            if converged || iteration + 1 == config.max_iterations {
                break;
            }
            let reseeded =
                init::reseed_empty_classes(self.params, &mut alignments, self.standardised, rng);
            reseeded_classes += reseeded;
            reseeded_last = reseeded > 0;
            model = self.estimate(&alignments);
        }
        let mut log_likelihood = log_likelihoods.last().copied().unwrap_or(f64::NEG_INFINITY);
        if let Some((ll, best_model, best_alignments)) = best {
            log_likelihood = ll;
            model = best_model;
            alignments = best_alignments;
        }
        Refined {
            model,
            alignments,
            log_likelihood,
            log_likelihoods,
            converged,
            reseeded_classes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cluster::model::RawSegment;
    use crate::cluster::ClusterConfig;
    use ndarray::Array2;
    use rand::RngExt;

    /// A smooth random walk of `frames` × 4 (2 "rotations", 2 "velocities").
    fn random_session(rng: &mut ChaCha8Rng, frames: usize) -> Array2<f32> {
        let mut features = Array2::<f32>::zeros((frames, 4));
        let mut position = [0.0f64; 2];
        let mut velocity = [0.0f64; 2];
        for t in 0..frames {
            for c in 0..2 {
                velocity[c] = 0.9 * velocity[c] + (rng.random::<f64>() - 0.5);
                position[c] += velocity[c] / 40.0;
                features[(t, c)] = position[c] as f32;
                features[(t, 2 + c)] = velocity[c] as f32;
            }
        }
        features
    }

    fn small_config() -> ClusterConfig {
        ClusterConfig {
            n_classes: 3,
            states_per_branch: 3,
            min_segment_frames: 7,
            init_max_segment_frames: 60,
            velocity_columns: vec![2, 3],
            max_iterations: 5,
            ..ClusterConfig::default()
        }
    }

    fn fit(config: ClusterConfig, sessions: &[Array2<f32>]) -> Result<ClusterFit, ClusterError> {
        let views: Vec<_> = sessions.iter().map(|s| s.view()).collect();
        config.check()?.fit(&views)
    }

    #[test]
    fn segments_tile_sessions_and_respect_the_minimum() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let sessions: Vec<_> = [300, 45, 500].map(|n| random_session(&mut rng, n)).into();
        let fit = fit(small_config(), &sessions).unwrap_or_else(|e| panic!("{e}"));
        // 7 frames over 3 states → 3 per state → segments of at least 9.
        assert_eq!(fit.model.min_segment_frames(), 9);
        for (session, features) in sessions.iter().enumerate() {
            let own: Vec<_> = fit
                .segments
                .iter()
                .filter(|g| g.session == session)
                .collect();
            assert_eq!(own.first().map(|g| g.start_frame), Some(0));
            assert_eq!(own.last().map(|g| g.end_frame), Some(features.nrows()));
            assert!(own.windows(2).all(|w| w[0].end_frame == w[1].start_frame));
            assert!(own.iter().all(|g| g.duration_frames() >= 9 && g.class < 3));
        }
        assert_eq!(fit.classes_used(), 3);
        assert!(!fit.log_likelihoods.is_empty());
        assert!(fit.log_likelihoods.iter().all(|ll| ll.is_finite()));
    }

    #[test]
    fn an_emptied_class_is_reseeded_from_the_largest() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let sessions = [random_session(&mut rng, 200)];
        let views: Vec<_> = sessions.iter().map(|s| s.view()).collect();
        let params = small_config().check().unwrap_or_else(|e| panic!("{e}"));
        let global = global_stats(&views, 4);
        let standardised = init::standardise(&views, &global);
        // Classes 0 and 2 only: class 1 has lost its segments.
        let segments = (0..10)
            .map(|i| RawSegment {
                start: 20 * i,
                end: 20 * (i + 1),
                class: if i < 7 { 0 } else { 2 },
            })
            .collect();
        let mut alignments = vec![SessionAlignment {
            segments,
            within_state: vec![0; 200],
        }];
        let reseeded =
            init::reseed_empty_classes(&params, &mut alignments, &standardised, &mut rng);
        assert_eq!(reseeded, 1);
        let counts = init::segment_counts(&alignments, 3);
        assert!(counts.iter().all(|&c| c > 0), "{counts:?}");
        assert_eq!(counts[2], 3, "only the largest class gives segments away");
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let cases: [(&str, ClusterConfig); 7] = [
            (
                "n_classes",
                ClusterConfig {
                    n_classes: 0,
                    ..small_config()
                },
            ),
            (
                "states_per_branch",
                ClusterConfig {
                    states_per_branch: 0,
                    ..small_config()
                },
            ),
            (
                "min_segment_frames",
                ClusterConfig {
                    min_segment_frames: 0,
                    ..small_config()
                },
            ),
            (
                "init_max_segment_frames",
                ClusterConfig {
                    init_max_segment_frames: 17,
                    ..small_config()
                },
            ),
            (
                "velocity_columns",
                ClusterConfig {
                    velocity_columns: vec![],
                    ..small_config()
                },
            ),
            (
                "relative_tolerance",
                ClusterConfig {
                    relative_tolerance: f64::NAN,
                    ..small_config()
                },
            ),
            (
                "variance_floor_ratio",
                ClusterConfig {
                    variance_floor_ratio: 0.0,
                    ..small_config()
                },
            ),
        ];
        for (field, config) in cases {
            match config.check() {
                Err(ClusterError::InvalidParameter { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    #[test]
    fn no_sessions_is_an_error() {
        assert_eq!(fit(small_config(), &[]), Err(ClusterError::NoSessions));
    }

    #[test]
    fn mismatched_columns_are_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let sessions = [random_session(&mut rng, 100), Array2::zeros((100, 5))];
        assert_eq!(
            fit(small_config(), &sessions),
            Err(ClusterError::DimensionMismatch {
                session: 1,
                expected: 4,
                found: 5
            })
        );
    }

    #[test]
    fn velocity_column_out_of_range_is_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let sessions = [random_session(&mut rng, 100)];
        let config = ClusterConfig {
            velocity_columns: vec![2, 4],
            ..small_config()
        };
        assert_eq!(
            fit(config, &sessions),
            Err(ClusterError::VelocityColumnOutOfRange { column: 4, dims: 4 })
        );
    }

    #[test]
    fn nan_features_are_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut session = random_session(&mut rng, 100);
        session[(42, 3)] = f32::NAN;
        assert_eq!(
            fit(small_config(), &[session]),
            Err(ClusterError::NonFinite {
                session: 0,
                frame: 42,
                column: 3
            })
        );
    }

    #[test]
    fn a_session_shorter_than_the_minimum_segment_is_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let sessions = [random_session(&mut rng, 100), random_session(&mut rng, 8)];
        assert_eq!(
            fit(small_config(), &sessions),
            Err(ClusterError::SessionTooShort {
                session: 1,
                frames: 8,
                min_segment_frames: 9
            })
        );
    }

    #[test]
    fn more_classes_than_initial_segments_is_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // 12 frames cannot be cut into two segments of at least 9: one
        // initial segment, fewer than the 3 classes.
        let sessions = [random_session(&mut rng, 12)];
        assert_eq!(
            fit(small_config(), &sessions),
            Err(ClusterError::TooFewSegments {
                classes: 3,
                segments: 1
            })
        );
    }
}
