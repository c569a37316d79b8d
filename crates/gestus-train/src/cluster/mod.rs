//! Gesture clustering (training side, paper §3.1): the parallel-branch HMM
//! that cuts the mocap arm-feature stream into gesture segments, each
//! labelled with one of M gesture classes (the paper settles on M = 40, §5.2).
//! The segments and labels are what the HSMM (A, Π, D, B) and the unit
//! selection pool are trained on. Offline: no streaming delay.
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
//!   (its rise and its fall) over separating two similar small gestures.
//!   The cost is linear in S (decoding is O(T · M · S · D)).
//! - **Branch-to-branch transitions** are a single vector π rather than an
//!   M × M matrix: the clustering only has to segment, the HSMM learns the
//!   class-to-class statistics afterwards, and the vector lets Viterbi take
//!   the cross-branch maximum once per frame, O(T · (M·S + M)) per session.
//! - **Minimum duration** is structural: every state visit lasts at least
//!   d = ⌈min_segment_frames / S⌉ frames (a forced chain of d tied frames,
//!   decoded with sliding emission sums, see `viterbi.rs`), so no decoded
//!   segment is shorter than S · d ≥ `min_segment_frames` (12 frames, 0.3 s,
//!   by default: shorter than a gesture stroke, longer than a transition;
//!   with S = 8 it rounds up to 16 frames, 0.4 s). There is no maximum in
//!   decoding; the HSMM's D_max = 5 s truncation is the next stage's
//!   business. A branch may re-enter itself; [`ClusterFit::gestures`] joins
//!   such passes into one gesture, which is what the HSMM uses.
//! - **Variance floor**: a fraction (1 % by default) of each column's global
//!   variance, so the floor is scale-free across rad and rad/s columns.
//!
//! # Fitting
//! Sessions are cut at prominent minima of arm speed and the segments
//! grouped by k-means++ on order-free summaries (`init.rs`); hard EM
//! (Viterbi decoding, re-estimation) refines the alignment (`fit.rs`);
//! split–merge moves leave the local optima hard EM settles in (`moves.rs`);
//! a few restarts from different initialisations keep the best fit. Every
//! random choice is seeded, and the sessions' decodings are combined in
//! session order, so a seed gives the same result on any number of threads.
//!
//! # Libraries
//! k-means is the crate's own ([`gestus_core::kmeans`] says why); progress uses
//! indicatif, parallelism rayon, randomness ChaCha8 (stable across
//! platforms). The HMM, its decoder and the adjusted Rand index are this
//! module's own.

mod ari;
mod error;
mod fit;
mod init;
mod input;
mod model;
mod moves;
mod params;
mod viterbi;

pub use ari::adjusted_rand_index;
pub use error::ClusterError;
pub use fit::ClusterFit;
pub use model::ClusterModel;
pub use params::{ClusterConfig, ClusterParams, ARM_VELOCITY_COLUMNS};
pub use viterbi::Decoding;
