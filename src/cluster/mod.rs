//! Gesture clustering (training side, paper §3.1): the parallel-branch HMM
//! that cuts the mocap arm-feature stream into gesture segments, each
//! labelled with one of M gesture classes (the paper settles on M = 40, §5.2).
//! The segments and labels are what the HSMM (A, Π, D, B) and the unit
//! selection pool are trained on.
//!
//! Input: one feature matrix per session, T frames × D columns on the 40 fps
//! clock — for the mocap stage, 12 joint rotation components (rad) then their
//! 12 velocities (rad/s), see [`ARM_VELOCITY_COLUMNS`]. Output
//! ([`ClusterFit`]): segments `(session, start_frame, end_frame, class)` that
//! tile every session, the trained [`ClusterModel`] and the total
//! log-likelihood of every decoding pass.
//!
//! # The model
//! M branches, one per gesture class, each a left-to-right chain of S states
//! with a diagonal-covariance Gaussian emission. Within a branch a state loops
//! on itself or moves to the next; from the last state of any branch the
//! model enters the first state of any branch (itself included) with the
//! branch-entry probabilities π, which also start every session. A segment is
//! one pass through a branch. The paper leaves the branch topology open; the
//! choices made here:
//!
//! - **States per branch**: S = 8 by default; configurable. A branch's
//!   states are a piecewise-constant approximation of a gesture's whole
//!   trajectory in joint-angle space (preparation, stroke, hold,
//!   retraction, each moving phase needing a few states). With too few
//!   states each state must span a wide stretch of a large gesture, and the
//!   likelihood then rewards spending two branches on one large gesture
//!   (its rise and its fall) over separating two similar small gestures:
//!   with S = 4, EM started from the planted segments of the synthetic
//!   corpus ended at a *lower* log-likelihood than such a phase split on
//!   one of six seeds — no search can fix that. With the split–merge moves
//!   below, S = 4 gave ARI 0.78–0.98 over six corpus seeds, S = 8 gives
//!   0.93–0.99 over twelve. The cost is linear in S (decoding is
//!   O(T · M · S · D)).
//! - **Branch-to-branch transitions** are a single vector π rather than an
//!   M × M matrix: the clustering only has to segment, the HSMM learns the
//!   class-to-class statistics afterwards, and the vector lets Viterbi take
//!   the cross-branch maximum once per frame, O(T · (M·S + M)) per session.
//! - **Minimum duration** is structural: every state visit lasts at least
//!   d = ⌈min_segment_frames / S⌉ frames (a forced chain of d tied frames,
//!   decoded with sliding emission sums, see `viterbi.rs`), so no decoded
//!   segment is shorter than S · d ≥ `min_segment_frames` (12 frames, 0.3 s,
//!   asked for by default: shorter than a gesture stroke, longer than a
//!   transition; with S = 8 it rounds up to 16 frames, 0.4 s, still below
//!   the shortest planted beat). There is no maximum in decoding; the
//!   HSMM's D_max = 5 s truncation is the next stage's business. A branch
//!   may re-enter itself; [`ClusterFit::gestures`] joins such passes into
//!   one gesture, which is what the HSMM and the duration checks use.
//! - **Variance floor**: a fraction (1 % by default) of each column's global
//!   variance, so the floor is scale-free across rad and rad/s columns.
//!
//! # Initialisation
//! Each session is cut at prominent local minima of smoothed arm speed (norm
//! of the velocity columns; a minimum must be deeper than a fraction of the
//! session's speed spread, so noise during a held pose does not cut),
//! keeping segments between the minimum and `init_max_segment_frames`
//! (200 frames = the paper's D_max); each segment is summarised by
//! time-order-free statistics of its standardised features (per pose column
//! mean, min and max; per velocity column mean magnitude — the cuts also
//! fall at stroke apexes, and this puts both halves of a stroke in one class
//! so re-estimation can re-join them; a resampled trajectory does not);
//! k-means++ (seeded, best of a few restarts) groups the summaries into M
//! classes, and each segment is split evenly over its branch's S states to
//! give the first estimates.
//!
//! # Re-estimation and stopping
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
//! Hard EM settles in local optima. On gesture data they are of one kind:
//! one gesture's phases (its rise and its fall) decoded as two consecutive
//! segments of two classes, while two other gestures share a class. Two
//! remedies, both judged by the log-likelihood alone:
//!
//! - **Split–merge moves** after EM (after Ueda et al. 2000, SMEM; see
//!   `moves.rs`): a move merges two classes — *pooling* them, or *joining*
//!   each segment of one with the directly following segment of the other
//!   (the phase split's cure) — and splits a third into the emptied class
//!   with 2-means on its segment summaries. Moves are ranked by the
//!   predicted change of the emission log-likelihood under Gaussians
//!   refitted to the proposed alignment (SMEM's merge and split criteria,
//!   for hard assignments); the best `SPLIT_MERGE_CANDIDATES` (3) are run
//!   through EM in order and the first that raises the log-likelihood is
//!   kept. Rounds continue while a move is kept, up to
//!   `split_merge_rounds` (10; stopping at 3 lowered one corpus seed's ARI
//!   from 0.96 to 0.87).
//! - **Restarts** from different initialisations (`restarts`, 2), keeping
//!   the best: a single fit lowered the worst of twelve seeds from 0.925 to
//!   0.865.
//!
//! Before this, merge-the-closest-pair moves that re-seeded the emptied
//! class from the largest scatter gave ARI 0.76–0.99 over six corpus seeds
//! (M = K = 8): after the merge the largest-scatter class was the merged
//! one, which was split again. Remaining imperfection (corpus seed 3): the
//! preparation of the left-arm raise is decoded as the end of the
//! preceding gesture or as a minimum-length left beat (ARI 0.925, the
//! raise's mean duration −21 %); absorbing such pieces into the following
//! gesture as a move raised the log-likelihood but did not remove it.
//!
//! # Libraries
//! k-means is written here (`kmeans.rs` says why); progress uses indicatif,
//! parallelism rayon, randomness ChaCha8 (stable across platforms). The HMM,
//! its decoder and the adjusted Rand index are this module's own.

mod ari;
mod error;
mod fit;
mod init;
mod input;
mod model;
mod moves;
mod params;
mod viterbi;

pub use crate::segment::GestureSegment;
pub use ari::adjusted_rand_index;
pub use error::ClusterError;
pub use fit::ClusterFit;
pub use model::ClusterModel;
pub use params::{ClusterConfig, ClusterParams, ARM_VELOCITY_COLUMNS};
pub use viterbi::Decoding;
// The k-means moved to the crate root; this path stays for its older users.
pub(crate) use crate::kmeans;
