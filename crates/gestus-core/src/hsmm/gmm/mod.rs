//! Gaussian mixture models for the HSMM emissions (paper §4.2, eq. 3–10):
//! EM fitting, allocation-free log-density evaluation, and the conditional
//! GMM of one block of variables given another.
//!
//! - `fit`: [`GmmConfig`] → [`GmmParams`] (checked once, linfa style) →
//!   [`GmmParams::fit`]: EM for a K-component mixture with diagonal (eq. 3)
//!   or full (eq. 4–5) covariances, giving a [`Gmm`] and a [`FitReport`].
//! - `mixture`: [`Mixture`]: the plain, serialisable parameters (`Vec<f64>`, no −∞)
//!   with [`Mixture::validate`] for files from outside, and
//!   [`Mixture::select`] for the marginal over a subset of dimensions
//!   (a Gaussian's marginal is its sub-blocks, so a mixture's is too).
//! - `density`: [`Gmm`], a validated mixture with the inverse Cholesky factors and
//!   log-normalisers precomputed, so [`Gmm::log_density`] is O(K·d²),
//!   stack-only and allocation-free.
//! - `conditional`: [`ConditionalGmm`], p(x_t | x_g) from a joint mixture, eq. (6)–(10):
//!   occupancies from the marginal of the given block (eq. 7), per-component
//!   regression matrices Σ_tg Σ_gg⁻¹ (eq. 9) and the inverse Cholesky
//!   factors of the conditional covariances Σ_tt − Σ_tg Σ_gg⁻¹ Σ_gt (eq. 10)
//!   precomputed at construction.
//! - `lanes`: the lane-wise kernels both densities share (four components
//!   at a time, bit for bit the one-component formula).
//!
//! Delay: none (a density of one frame).
//!
//! # Choices where the paper is silent
//! - **Initialisation**: k-means++ (seeded ChaCha8, best of
//!   `kmeans_restarts` by inertia; the crate's own [`crate::kmeans`])
//!   on the data standardised per dimension, then one M-step from the hard
//!   labels.
//! - **Variance floor**: `variance_floor_ratio` (default 10⁻³) times each
//!   dimension's variance in a reference set — by default the data being
//!   fitted; the emission layer passes the variance pooled over all classes,
//!   so a class in which a dimension is constant is still floored on the
//!   scale of the whole corpus — and never below [`ABSOLUTE_VARIANCE_FLOOR`].
//!   Diagonal covariances are clamped to the floor (the constrained M-step).
//!   For full covariances, the analogue: in coordinates scaled by the
//!   square root of the floor, eigenvalues below 1 are raised to 1. A
//!   component wider than the floor in every direction is left untouched
//!   (a ridge Σ + diag(floor) would bias every component, badly so when
//!   the reference variance is dominated by the spread between components),
//!   and a degenerate one — a constant dimension, two perfectly correlated
//!   ones — becomes positive definite with exactly the floor along its
//!   degenerate directions.
//! - **Tiny data**: a mixture needs at least as many frames as dimensions;
//!   with n frames in d dimensions K is reduced to ⌊n / d⌋ when K·d > n
//!   (logged, and reported in [`FitReport::initial_components`]).
//! - **Lost support**: after an M-step, a component whose responsibility
//!   mass is below d frames (its covariance would be mostly floor: a spike)
//!   is re-seeded at the frame the mixture explains worst, with the
//!   reference variance as a broad diagonal covariance; at most K re-seeds
//!   per fit, after which such components are dropped (K shrinks; see
//!   [`FitReport`]). At initialisation such a component keeps its k-means
//!   mean with the broad covariance.
//! - **Stopping**: after `max_iterations` M-steps, or when the mean
//!   per-frame log-likelihood changes by at most `relative_tolerance` of its
//!   magnitude (not counted on an iteration that re-seeded or dropped).
//! - Log-sum-exp everywhere: densities never leave the log domain, so a
//!   point far from every component gets a very negative but finite value.
//!
//! # Why by hand, and nalgebra
//! linfa-clustering 0.8.1 has a GMM, but it is built on ndarray 0.16 (gestus
//! uses 0.17 and the array types do not interoperate), it offers only full
//! covariances (its `GmmCovarType` has the single variant `Full`), its
//! `predict` allocates output arrays per call, and it has no conditional
//! density — the part of eq. (6)–(10) this project needs most. No other kept
//! Rust crate fits; EM for a mixture is short.
//!
//! nalgebra's `DMatrix` does the Cholesky factorisations, triangular
//! inverses and the block algebra of eq. (9)–(10) at fit/load time. Dynamic
//! rather than `SMatrix` because the dimensions are runtime values (3, 6, 9
//! and the 1–3 given affect dimensions of the conditional subsets): const
//! generics would need one monomorphised type per size and an enum over them
//! through the emission layer, while the serialised form is `Vec<f64>`
//! anyway. The per-frame path uses only the precomputed factors and stack
//! arrays.

pub(crate) mod conditional;
pub(crate) mod density;
pub(crate) mod error;
pub(crate) mod fit;
mod lanes;
pub(crate) mod mixture;

pub use conditional::ConditionalGmm;
pub use density::Gmm;
pub use error::GmmError;
pub use fit::{FitReport, GmmConfig, GmmParams, ABSOLUTE_VARIANCE_FLOOR};
pub use mixture::{Covariance, Mixture, MAX_DIMS, WEIGHT_SUM_TOLERANCE};

#[cfg(test)]
pub(crate) mod tests;
