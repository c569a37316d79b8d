//! Gaussian mixture models for the HSMM emissions (paper §4.2, eq. 3–10):
//! EM fitting, allocation-free log-density evaluation, and the conditional
//! GMM of one block of variables given another.
//!
//! - [`GmmConfig`] → [`GmmParams`] (checked once, linfa style) →
//!   [`GmmParams::fit`]: EM for a K-component mixture with diagonal (eq. 3)
//!   or full (eq. 4–5) covariances, giving a [`Gmm`] and a [`FitReport`].
//! - [`Mixture`]: the plain, serialisable parameters (`Vec<f64>`, no −∞)
//!   with [`Mixture::validate`] for files from outside, and
//!   [`Mixture::select`] for the marginal over a subset of dimensions
//!   (a Gaussian's marginal is its sub-blocks, so a mixture's is too).
//! - [`Gmm`]: a validated mixture with the inverse Cholesky factors and
//!   log-normalisers precomputed, so [`Gmm::log_density`] is O(K·d²),
//!   stack-only and allocation-free.
//! - [`ConditionalGmm`]: p(x_t | x_g) from a joint mixture, eq. (6)–(10):
//!   occupancies from the marginal of the given block (eq. 7), per-component
//!   regression matrices Σ_tg Σ_gg⁻¹ (eq. 9) and the inverse Cholesky
//!   factors of the conditional covariances Σ_tt − Σ_tg Σ_gg⁻¹ Σ_gt (eq. 10)
//!   precomputed at construction.
//!
//! # Choices where the paper is silent
//! - **Initialisation**: k-means++ (seeded ChaCha8, best of
//!   `kmeans_restarts` by inertia; the crate's own k-means from `cluster`)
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
//!
//! # Lane-wise evaluation, bit for bit
//! [`Gmm`] and [`ConditionalGmm`] store their precomputed parameters in
//! blocks of four components, each quantity one row of four values, so
//! every step of a density runs over four components at once and the
//! compiler vectorises it (SSE2 suffices; no target features). Each
//! component's own arithmetic is the one-at-a-time formula's, operation for
//! operation and in the same order (dot products start from −0.0 like
//! `Iterator::sum`), so every component's log density is the same to the
//! bit as that formula's — the tests keep it as the reference.
//!
//! # Log-sum-exp, one vector `exp` per block
//! The log-sum-exp over the components takes them a block of four at a
//! time: the block's largest valid term, then one `crate::exp` of the four
//! (term − maximum), the lanes summed pairwise and added to the running sum
//! — rescaled, by one scalar `exp`, only when a later block has a larger
//! maximum. With K ≤ 4 (the default model) a class's density costs one
//! vector `exp` instead of K − 1 scalar ones; the `p|ahat` emissions (40
//! classes, numerator and denominator) take 80 per frame instead of about
//! 240 of glibc's. That `exp` is within 2 ulp of glibc's (see its module),
//! gives exactly 1 for the largest term, exactly 0 for −∞ and for terms
//! more than 708 below the largest (which could not change a sum ≥ 1
//! anyway); an all-−∞ block adds nothing, so a density every component
//! rules out is −∞. The order of the additions differs from the
//! one-term-at-a-time sum, so values move in the last bits from before;
//! the reference densities in the tests use the same log-sum-exp, and the
//! offline (`EmissionModel::log_likelihoods`) and streaming paths call the
//! same functions, so they stay equal to the bit. EM's responsibilities use
//! the same `exp`. `ln` stays the platform's.

use nalgebra::DMatrix;
use ndarray::{Array2, ArrayView2, Axis};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::exp::{exp, exp_in_place, exp_lanes};
use crate::kmeans::kmeans;

/// The largest dimension a mixture may have ([f^a f^p] is 9-D).
pub const MAX_DIMS: usize = 9;
/// Smallest variance floor, in the data's squared units, for dimensions
/// whose reference variance is zero.
pub const ABSOLUTE_VARIANCE_FLOOR: f64 = 1e-9;
/// How far the weights of a valid mixture may sum from 1.
pub const WEIGHT_SUM_TOLERANCE: f64 = 1e-6;
/// How far a full covariance may be from symmetric, relative to the larger
/// of the two entries (and 1).
const SYMMETRY_TOLERANCE: f64 = 1e-9;
/// ln 2π.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The covariance form of every component of a mixture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Covariance {
    /// Variances only (eq. 3).
    Diagonal,
    /// Full symmetric positive-definite matrices (eq. 4–5).
    Full,
}

/// Why a mixture could not be fitted or is not valid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GmmError {
    /// A fitting parameter is out of range.
    #[error("invalid GMM parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The field of [`GmmConfig`].
        name: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
    /// A mixture's parameters are inconsistent (dimensions, weights,
    /// covariances that are not positive definite, non-finite values).
    #[error("invalid Gaussian mixture: {0}")]
    InvalidMixture(String),
    /// The data cannot be fitted: wrong dimensions, too few frames, a
    /// non-finite value.
    #[error("GMM data: {0}")]
    InvalidData(String),
}

fn invalid_mixture(reason: impl Into<String>) -> GmmError {
    GmmError::InvalidMixture(reason.into())
}

/// Unchecked EM settings. Check them into [`GmmParams`] with
/// [`GmmConfig::check`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GmmConfig {
    /// K, mixture components (the paper does not give its value).
    pub components: usize,
    /// Diagonal or full covariances.
    pub covariance: Covariance,
    /// EM iterations (M-steps), at most.
    pub max_iterations: usize,
    /// Stop when the mean per-frame log-likelihood changes by at most this
    /// fraction of its magnitude.
    pub relative_tolerance: f64,
    /// Variance floor, as a fraction of each dimension's reference variance.
    pub variance_floor_ratio: f64,
    /// k-means++ restarts for the initialisation; the lowest inertia wins.
    pub kmeans_restarts: usize,
    /// Lloyd iterations per k-means run, at most.
    pub kmeans_max_iterations: usize,
    /// Seed of every random choice (ChaCha8).
    pub seed: u64,
}

impl Default for GmmConfig {
    fn default() -> Self {
        GmmConfig {
            components: 4,
            covariance: Covariance::Diagonal,
            max_iterations: 200,
            relative_tolerance: 1e-7,
            variance_floor_ratio: 1e-3,
            kmeans_restarts: 3,
            kmeans_max_iterations: 50,
            seed: 0,
        }
    }
}

/// Checked EM settings: build with [`GmmConfig::check`].
#[derive(Clone, Debug, PartialEq)]
pub struct GmmParams {
    config: GmmConfig,
}

fn invalid_parameter(name: &'static str, reason: &str) -> GmmError {
    GmmError::InvalidParameter {
        name,
        reason: reason.into(),
    }
}

impl GmmConfig {
    /// Validates the settings.
    pub fn check(self) -> Result<GmmParams, GmmError> {
        if self.components == 0 {
            return Err(invalid_parameter("components", "must be at least 1"));
        }
        if self.max_iterations == 0 {
            return Err(invalid_parameter("max_iterations", "must be at least 1"));
        }
        if !(self.relative_tolerance.is_finite() && self.relative_tolerance >= 0.0) {
            return Err(invalid_parameter(
                "relative_tolerance",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.variance_floor_ratio.is_finite() && self.variance_floor_ratio > 0.0) {
            return Err(invalid_parameter(
                "variance_floor_ratio",
                "must be finite and > 0",
            ));
        }
        if self.kmeans_restarts == 0 {
            return Err(invalid_parameter("kmeans_restarts", "must be at least 1"));
        }
        if self.kmeans_max_iterations == 0 {
            return Err(invalid_parameter(
                "kmeans_max_iterations",
                "must be at least 1",
            ));
        }
        Ok(GmmParams { config: self })
    }
}

/// What happened during one fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    /// Frames fitted.
    pub frames: usize,
    /// K as configured.
    pub requested_components: usize,
    /// K after the tiny-data reduction (⌊frames / dims⌋ when smaller).
    pub initial_components: usize,
    /// K at the end, after any dropped components.
    pub components: usize,
    /// Components re-seeded after losing their support.
    pub reseeded: usize,
    /// Components dropped after losing their support with no re-seed left.
    pub dropped: usize,
    /// M-steps run.
    pub iterations: usize,
    /// Whether the relative-tolerance test stopped EM (not the cap).
    pub converged: bool,
    /// Mean per-frame log-likelihood of the data under the result.
    pub mean_log_likelihood: f64,
}

/// The parameters of a Gaussian mixture in plain form, as stored in model
/// files: K = `weights.len()` components in `dims` dimensions. Check one
/// read from outside with [`Mixture::validate`] (or build a [`Gmm`], which
/// does).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mixture {
    /// d, 1..=[`MAX_DIMS`].
    pub dims: usize,
    /// The form of `covariances`.
    pub covariance: Covariance,
    /// Component weights, positive, summing to 1.
    pub weights: Vec<f64>,
    /// K × d means, row-major.
    pub means: Vec<f64>,
    /// K × d variances (diagonal) or K × d × d symmetric positive-definite
    /// matrices, row-major (full).
    pub covariances: Vec<f64>,
}

/// Inverse lower Cholesky factor (row-major, d × d) and log-determinant of a
/// symmetric positive-definite matrix given row-major; `None` if it is not
/// positive definite.
fn inverse_cholesky(matrix: DMatrix<f64>) -> Option<(DMatrix<f64>, f64)> {
    let d = matrix.nrows();
    let lower = nalgebra::Cholesky::new(matrix)?.unpack();
    let mut log_det = 0.0;
    for j in 0..d {
        let l = lower[(j, j)];
        if !(l.is_finite() && l > 0.0) {
            return None;
        }
        log_det += 2.0 * l.ln();
    }
    let inverse = lower.solve_lower_triangular(&DMatrix::identity(d, d))?;
    inverse
        .iter()
        .all(|v| v.is_finite())
        .then_some((inverse, log_det))
}

/// `matrix` row-major into `out`.
fn push_row_major(matrix: &DMatrix<f64>, out: &mut Vec<f64>) {
    for r in 0..matrix.nrows() {
        out.extend(matrix.row(r).iter());
    }
}

impl Mixture {
    /// K.
    pub fn components(&self) -> usize {
        self.weights.len()
    }

    /// The mean of component `k`.
    pub fn mean(&self, k: usize) -> &[f64] {
        &self.means[k * self.dims..(k + 1) * self.dims]
    }

    /// Entry (r, c) of component `k`'s covariance, whatever its form.
    pub fn covariance_entry(&self, k: usize, r: usize, c: usize) -> f64 {
        let d = self.dims;
        match self.covariance {
            Covariance::Diagonal if r == c => self.covariances[k * d + r],
            Covariance::Diagonal => 0.0,
            Covariance::Full => self.covariances[(k * d + r) * d + c],
        }
    }

    /// Component `k`'s covariance restricted to `dims` (rows and columns).
    fn covariance_block(&self, k: usize, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
        DMatrix::from_fn(rows.len(), cols.len(), |r, c| {
            self.covariance_entry(k, rows[r], cols[c])
        })
    }

    /// Checks everything a model file could get wrong: dimensions and
    /// lengths, finite values, positive weights summing to 1 (within
    /// [`WEIGHT_SUM_TOLERANCE`]), positive variances, symmetric
    /// positive-definite full covariances. Never panics.
    pub fn validate(&self) -> Result<(), GmmError> {
        self.factorise().map(|_| ())
    }

    /// Per component: the inverse Cholesky factor of the covariance (d
    /// entries for diagonal, d × d row-major for full) and the log-normaliser
    /// ln w_k − ½(d ln 2π + ln |Σ_k|). Validates on the way.
    fn factorise(&self) -> Result<(Vec<f64>, Vec<f64>), GmmError> {
        let (d, k) = (self.dims, self.components());
        if !(1..=MAX_DIMS).contains(&d) {
            return Err(invalid_mixture(format!(
                "{d} dimensions (1..={MAX_DIMS} supported)"
            )));
        }
        if k == 0 {
            return Err(invalid_mixture("no components"));
        }
        if self.means.len() != k * d {
            return Err(invalid_mixture(format!(
                "{} mean entries for {k} components × {d} dimensions",
                self.means.len()
            )));
        }
        let per_component = match self.covariance {
            Covariance::Diagonal => d,
            Covariance::Full => d * d,
        };
        if self.covariances.len() != k * per_component {
            return Err(invalid_mixture(format!(
                "{} covariance entries for {k} {:?} components in {d} dimensions (want {})",
                self.covariances.len(),
                self.covariance,
                k * per_component
            )));
        }
        let all = || {
            self.weights
                .iter()
                .chain(&self.means)
                .chain(&self.covariances)
        };
        if !all().all(|v| v.is_finite()) {
            return Err(invalid_mixture("a non-finite parameter"));
        }
        if let Some(k) = self.weights.iter().position(|&w| w <= 0.0) {
            return Err(invalid_mixture(format!(
                "weight {k} is {} (must be > 0)",
                self.weights[k]
            )));
        }
        let sum: f64 = self.weights.iter().sum();
        if (sum - 1.0).abs() > WEIGHT_SUM_TOLERANCE {
            return Err(invalid_mixture(format!("weights sum to {sum}, not 1")));
        }
        let mut inverse_factors = Vec::with_capacity(k * per_component);
        let mut log_norms = Vec::with_capacity(k);
        for c in 0..k {
            let block = &self.covariances[c * per_component..(c + 1) * per_component];
            let log_det = match self.covariance {
                Covariance::Diagonal => {
                    if let Some(j) = block.iter().position(|&v| v <= 0.0) {
                        return Err(invalid_mixture(format!(
                            "component {c}: variance {j} is {} (must be > 0)",
                            block[j]
                        )));
                    }
                    inverse_factors.extend(block.iter().map(|v| 1.0 / v.sqrt()));
                    block.iter().map(|v| v.ln()).sum::<f64>()
                }
                Covariance::Full => {
                    for r in 0..d {
                        for s in 0..r {
                            let (a, b) = (block[r * d + s], block[s * d + r]);
                            if (a - b).abs() > SYMMETRY_TOLERANCE * a.abs().max(b.abs()).max(1.0) {
                                return Err(invalid_mixture(format!(
                                    "component {c}: covariance is not symmetric at ({r}, {s})"
                                )));
                            }
                        }
                    }
                    let (inverse, log_det) = inverse_cholesky(DMatrix::from_row_slice(d, d, block))
                        .ok_or_else(|| {
                            invalid_mixture(format!(
                                "component {c}: covariance is not positive definite"
                            ))
                        })?;
                    push_row_major(&inverse, &mut inverse_factors);
                    log_det
                }
            };
            log_norms.push(self.weights[c].ln() - 0.5 * (d as f64 * LN_2PI + log_det));
        }
        Ok((inverse_factors, log_norms))
    }

    /// The marginal mixture over `dims` (in that order): same weights, the
    /// selected entries of each mean and sub-block of each covariance.
    pub fn select(&self, dims: &[usize]) -> Result<Mixture, GmmError> {
        if dims.is_empty() || dims.iter().any(|&j| j >= self.dims) {
            return Err(invalid_mixture(format!(
                "cannot select dimensions {dims:?} of a {}-D mixture",
                self.dims
            )));
        }
        let k = self.components();
        let means = (0..k)
            .flat_map(|c| dims.iter().map(move |&j| self.mean(c)[j]))
            .collect();
        let covariances = match self.covariance {
            Covariance::Diagonal => (0..k)
                .flat_map(|c| dims.iter().map(move |&j| self.covariance_entry(c, j, j)))
                .collect(),
            Covariance::Full => (0..k)
                .flat_map(|c| {
                    dims.iter().flat_map(move |&r| {
                        dims.iter().map(move |&s| self.covariance_entry(c, r, s))
                    })
                })
                .collect(),
        };
        Ok(Mixture {
            dims: dims.len(),
            covariance: self.covariance,
            weights: self.weights.clone(),
            means,
            covariances,
        })
    }
}

/// Log-sum-exp accumulated one block of [`LANES`] terms at a time, so that
/// no buffer of K terms is needed: the running maximum and the sum of
/// exp(term − maximum). A block costs one vector `exp` (see the module doc).
#[derive(Clone, Copy)]
struct LogSumExp {
    max: f64,
    sum: f64,
}

impl LogSumExp {
    const EMPTY: LogSumExp = LogSumExp {
        max: f64::NEG_INFINITY,
        sum: 0.0,
    };

    /// Adds the first `n` of `terms`; −∞ terms add nothing.
    #[inline(always)]
    fn add_block(&mut self, terms: &Lanes, n: usize) {
        let mut block_max = f64::NEG_INFINITY;
        for &t in &terms[..n] {
            if t > block_max {
                block_max = t;
            }
        }
        // A block with a NaN and no finite term goes on, so that the NaN
        // reaches the value.
        if block_max == f64::NEG_INFINITY && terms[..n].iter().all(|&t| t == f64::NEG_INFINITY) {
            return;
        }
        let max = self.max.max(block_max);
        // exp(0) = 1 exactly for the largest term, −∞ and the lanes past n
        // give exactly 0.
        let e = exp_lanes(std::array::from_fn(|l| {
            if l < n {
                terms[l] - max
            } else {
                f64::NEG_INFINITY
            }
        }));
        if max > self.max && self.max != f64::NEG_INFINITY {
            self.sum *= exp(self.max - max);
        }
        self.sum += (e[0] + e[1]) + (e[2] + e[3]);
        self.max = max;
    }

    fn value(self) -> f64 {
        self.max + self.sum.ln()
    }
}

/// ln Σ exp(terms), [`LANES`] terms at a time in order: the same value, to
/// the bit, as the lane-wise densities' [`LogSumExp`] over the same terms.
fn log_sum_exp(terms: &[f64]) -> f64 {
    let mut total = LogSumExp::EMPTY;
    for chunk in terms.chunks(LANES) {
        let mut block = [f64::NEG_INFINITY; LANES];
        block[..chunk.len()].copy_from_slice(chunk);
        total.add_block(&block, chunk.len());
    }
    total.value()
}

/// Components per block of the lane-wise layout (see [`Gmm`]): one vector
/// `exp` per block.
const LANES: usize = crate::exp::LANES;
/// One value per component of a block.
type Lanes = [f64; LANES];

/// Packs per-component rows (K rows of `row_len` values, component-major)
/// into blocks of [`LANES`] components: block b is `row_len` [`Lanes`], entry
/// i of component b·LANES + l at `[b · row_len + i][l]`. Lanes past K are
/// zero (evaluated, finite, never read).
fn pack_lanes(rows: &[f64], row_len: usize) -> Vec<Lanes> {
    let k = rows.len() / row_len;
    let mut out = vec![[0.0; LANES]; k.div_ceil(LANES) * row_len];
    for (c, row) in rows.chunks_exact(row_len).enumerate() {
        let block = &mut out[c / LANES * row_len..(c / LANES + 1) * row_len];
        for (lanes, v) in block.iter_mut().zip(row) {
            lanes[c % LANES] = *v;
        }
    }
    out
}

/// The lower triangle of the row-major d × d `matrix`, row by row.
fn lower_triangle(matrix: &[f64], d: usize, out: &mut Vec<f64>) {
    for r in 0..d {
        out.extend_from_slice(&matrix[r * d..=r * d + r]);
    }
}

/// ‖L⁻¹ v‖² in every lane, for L⁻¹ given by [`lower_triangle`] (d(d+1)/2
/// rows) and v by d rows. Each row's dot product starts from −0.0, as
/// `Iterator::sum` of f64 does, so the result is the same bit for bit as one
/// component at a time.
fn whitened_norm2(lower: &[Lanes], v: &[Lanes]) -> Lanes {
    let mut norm2 = [0.0; LANES];
    let mut entries = lower.iter();
    for r in 0..v.len() {
        let mut z = [-0.0; LANES];
        for (a, b) in entries.by_ref().take(r + 1).zip(&v[..=r]) {
            for l in 0..LANES {
                z[l] += a[l] * b[l];
            }
        }
        for l in 0..LANES {
            norm2[l] += z[l] * z[l];
        }
    }
    norm2
}

/// A validated Gaussian mixture ready for evaluation. Serialises as its
/// [`Mixture`]; deserialising validates and refactorises.
///
/// The precomputed form is lane-wise: blocks of `LANES` (4) components, each
/// quantity of a block a row of one value per component, so every step of
/// the evaluation runs over the components of a block at once (the compiler
/// vectorises it, SSE2 suffices) while each component's own arithmetic is
/// that of the one-at-a-time formula, in the same order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Mixture", into = "Mixture")]
pub struct Gmm {
    mixture: Mixture,
    /// Per block: d rows of μ_k; the factor, d rows of 1/σ_j (diagonal) or
    /// the d(d+1)/2 lower-triangle entries of L⁻¹ with Σ = L Lᵀ, row by row
    /// (full); one row of ln w_k − ½(d ln 2π + ln |Σ_k|).
    lanes: Vec<Lanes>,
}

impl TryFrom<Mixture> for Gmm {
    type Error = GmmError;

    fn try_from(mixture: Mixture) -> Result<Gmm, GmmError> {
        Gmm::new(mixture)
    }
}

impl From<Gmm> for Mixture {
    fn from(gmm: Gmm) -> Mixture {
        gmm.mixture
    }
}

impl Gmm {
    /// Validates `mixture` ([`Mixture::validate`]) and precomputes its
    /// factors.
    pub fn new(mixture: Mixture) -> Result<Gmm, GmmError> {
        let (inverse_factors, log_norms) = mixture.factorise()?;
        let d = mixture.dims;
        let per_component = inverse_factors.len() / log_norms.len();
        let mut rows = Vec::new();
        for (c, log_norm) in log_norms.iter().enumerate() {
            rows.extend_from_slice(mixture.mean(c));
            let factor = &inverse_factors[c * per_component..(c + 1) * per_component];
            match mixture.covariance {
                Covariance::Diagonal => rows.extend_from_slice(factor),
                Covariance::Full => lower_triangle(factor, d, &mut rows),
            }
            rows.push(*log_norm);
        }
        let lanes = pack_lanes(&rows, rows.len() / log_norms.len());
        Ok(Gmm { mixture, lanes })
    }

    /// The parameters.
    pub fn mixture(&self) -> &Mixture {
        &self.mixture
    }

    /// d.
    pub fn dims(&self) -> usize {
        self.mixture.dims
    }

    /// K.
    pub fn components(&self) -> usize {
        self.mixture.components()
    }

    /// The blocks of [`Gmm::lanes`], each with its number of components.
    fn blocks(&self) -> impl Iterator<Item = (&[Lanes], usize)> {
        let k = self.components();
        let row_len = self.lanes.len() / k.div_ceil(LANES);
        self.lanes
            .chunks_exact(row_len)
            .enumerate()
            .map(move |(b, block)| (block, (k - b * LANES).min(LANES)))
    }

    /// ln(w_k N(x; μ_k, Σ_k)) of one block's components, with x − μ_k left
    /// in `centred` (d rows) for the conditional's regression. Inlined so
    /// that callers with a constant d get every loop unrolled.
    #[inline(always)]
    fn block_log_densities(
        &self,
        block: &[Lanes],
        x: &[f64],
        centred: &mut [Lanes; MAX_DIMS],
    ) -> Lanes {
        let d = x.len();
        let (means, rest) = block.split_at(d);
        let (factor, log_norm) = rest.split_at(rest.len() - 1);
        for ((c, m), xi) in centred.iter_mut().zip(means).zip(x) {
            for l in 0..LANES {
                c[l] = xi - m[l];
            }
        }
        let norm2 = match self.mixture.covariance {
            Covariance::Diagonal => {
                let mut norm2 = [-0.0; LANES];
                for (c, s) in centred[..d].iter().zip(factor) {
                    for l in 0..LANES {
                        norm2[l] += (c[l] * s[l]) * (c[l] * s[l]);
                    }
                }
                norm2
            }
            Covariance::Full => whitened_norm2(factor, &centred[..d]),
        };
        std::array::from_fn(|l| log_norm[0][l] - 0.5 * norm2[l])
    }

    fn check_point(&self, x: &[f64]) {
        let d = self.dims();
        assert_eq!(x.len(), d, "point of {} dims for a {d}-D mixture", x.len());
    }

    /// ln(w_k N(x; μ_k, Σ_k)) for every component k into `out` (length K).
    /// `x` has [`Gmm::dims`] entries. O(K·d²) (O(K·d) diagonal),
    /// allocation-free.
    pub fn component_log_densities(&self, x: &[f64], out: &mut [f64]) {
        self.check_point(x);
        assert_eq!(out.len(), self.components(), "one output per component");
        let mut centred = [[0.0; LANES]; MAX_DIMS];
        for ((block, n), out) in self.blocks().zip(out.chunks_mut(LANES)) {
            let terms = self.block_log_densities(block, x, &mut centred);
            out.copy_from_slice(&terms[..n]);
        }
    }

    /// ln(w_k N(x; μ_k, Σ_k)). `x` has [`Gmm::dims`] entries. O(d²) (O(d)
    /// diagonal), allocation-free.
    pub fn component_log_density(&self, k: usize, x: &[f64]) -> f64 {
        self.check_point(x);
        let (block, _) = self.blocks().nth(k / LANES).expect("component index");
        let mut centred = [[0.0; LANES]; MAX_DIMS];
        self.block_log_densities(block, x, &mut centred)[k % LANES]
    }

    /// ln p(x), eq. (3)/(4), by log-sum-exp over the components: finite for
    /// any finite `x`. O(K·d²), allocation-free.
    // Inlined where it is called, so the AVX2 build of the caller covers it.
    #[inline(always)]
    pub fn log_density(&self, x: &[f64]) -> f64 {
        self.check_point(x);
        // The emission structures' dimensions as constants (see
        // `block_log_densities`).
        match x.len() {
            3 => self.log_density_of(&x[..3]),
            6 => self.log_density_of(&x[..6]),
            9 => self.log_density_of(&x[..9]),
            _ => self.log_density_of(x),
        }
    }

    #[inline(always)]
    fn log_density_of(&self, x: &[f64]) -> f64 {
        let mut total = LogSumExp::EMPTY;
        let mut centred = [[0.0; LANES]; MAX_DIMS];
        for (block, n) in self.blocks() {
            let terms = self.block_log_densities(block, x, &mut centred);
            total.add_block(&terms, n);
        }
        total.value()
    }
}

/// One component's sufficient statistics during fitting; `covariance` is a
/// full d × d row-major square (only the diagonal is filled for diagonal
/// mixtures).
struct ComponentEstimate {
    mass: f64,
    mean: [f64; MAX_DIMS],
    covariance: [f64; MAX_DIMS * MAX_DIMS],
}

/// The M-step from responsibilities `resp` (n × K): mass, mean and floored
/// covariance of each component.
fn m_step(
    data: &Array2<f64>,
    resp: &Array2<f64>,
    covariance: Covariance,
    floor: &[f64],
) -> Vec<ComponentEstimate> {
    let d = data.ncols();
    (0..resp.ncols())
        .map(|k| {
            let weights = resp.column(k);
            let mass: f64 = weights.sum();
            let mut mean = [0.0; MAX_DIMS];
            let mut cov = [0.0; MAX_DIMS * MAX_DIMS];
            if mass > 0.0 {
                for (x, &w) in data.rows().into_iter().zip(weights) {
                    for (m, xi) in mean.iter_mut().zip(x) {
                        *m += w * xi;
                    }
                }
                mean[..d].iter_mut().for_each(|m| *m /= mass);
                for (x, &w) in data.rows().into_iter().zip(weights) {
                    let mut c = [0.0; MAX_DIMS];
                    for j in 0..d {
                        c[j] = x[j] - mean[j];
                    }
                    match covariance {
                        Covariance::Diagonal => {
                            for j in 0..d {
                                cov[j * d + j] += w * c[j] * c[j];
                            }
                        }
                        Covariance::Full => {
                            for r in 0..d {
                                for s in 0..=r {
                                    cov[r * d + s] += w * c[r] * c[s];
                                }
                            }
                        }
                    }
                }
                for r in 0..d {
                    for s in 0..=r {
                        cov[r * d + s] /= mass;
                        cov[s * d + r] = cov[r * d + s];
                    }
                }
            }
            match covariance {
                Covariance::Diagonal => {
                    for j in 0..d {
                        cov[j * d + j] = cov[j * d + j].max(floor[j]);
                    }
                }
                Covariance::Full => floor_full_covariance(&mut cov, d, floor),
            }
            ComponentEstimate {
                mass,
                mean,
                covariance: cov,
            }
        })
        .collect()
}

/// Raises the eigenvalues of the d × d row-major covariance `cov`, taken in
/// coordinates scaled by √floor, to at least 1 (see the module doc).
fn floor_full_covariance(cov: &mut [f64; MAX_DIMS * MAX_DIMS], d: usize, floor: &[f64]) {
    let scale: Vec<f64> = floor.iter().map(|f| f.sqrt()).collect();
    let scaled = DMatrix::from_fn(d, d, |r, c| cov[r * d + c] / (scale[r] * scale[c]));
    let eigen = nalgebra::SymmetricEigen::new(scaled);
    if eigen.eigenvalues.iter().all(|&l| l >= 1.0) {
        return;
    }
    let raised = eigen.eigenvalues.map(|l| l.max(1.0));
    let floored =
        &eigen.eigenvectors * DMatrix::from_diagonal(&raised) * eigen.eigenvectors.transpose();
    for r in 0..d {
        for c in 0..d {
            cov[r * d + c] = 0.5 * (floored[(r, c)] + floored[(c, r)]) * scale[r] * scale[c];
        }
    }
}

/// Packs component estimates into a [`Gmm`], weights ∝ `mass` renormalised.
fn build(
    components: &[ComponentEstimate],
    d: usize,
    covariance: Covariance,
) -> Result<Gmm, GmmError> {
    let total: f64 = components.iter().map(|c| c.mass).sum();
    let mut mixture = Mixture {
        dims: d,
        covariance,
        weights: components.iter().map(|c| c.mass / total).collect(),
        means: Vec::new(),
        covariances: Vec::new(),
    };
    for c in components {
        mixture.means.extend_from_slice(&c.mean[..d]);
        match covariance {
            Covariance::Diagonal => mixture
                .covariances
                .extend((0..d).map(|j| c.covariance[j * d + j])),
            Covariance::Full => mixture
                .covariances
                .extend_from_slice(&c.covariance[..d * d]),
        }
    }
    Gmm::new(mixture)
}

/// A broad diagonal covariance: the reference variances (floored).
fn broad_covariance(variance: &[f64]) -> [f64; MAX_DIMS * MAX_DIMS] {
    let d = variance.len();
    let mut cov = [0.0; MAX_DIMS * MAX_DIMS];
    for (j, v) in variance.iter().enumerate() {
        cov[j * d + j] = *v;
    }
    cov
}

/// The E-step: responsibilities into `resp` (n × K, reshaped if K changed),
/// each frame's log-likelihood into `frame_log_likelihood`; returns the
/// mean log-likelihood.
fn e_step(
    gmm: &Gmm,
    data: &Array2<f64>,
    resp: &mut Array2<f64>,
    frame_log_likelihood: &mut [f64],
) -> f64 {
    let k = gmm.components();
    if resp.ncols() != k {
        *resp = Array2::zeros((data.nrows(), k));
    }
    let mut total = 0.0;
    for ((x, mut r), ll) in data
        .rows()
        .into_iter()
        .zip(resp.rows_mut())
        .zip(frame_log_likelihood.iter_mut())
    {
        let x = x.as_slice().expect("standard layout");
        let terms = r.as_slice_mut().expect("standard layout");
        gmm.component_log_densities(x, terms);
        *ll = log_sum_exp(terms);
        terms.iter_mut().for_each(|v| *v -= *ll);
        exp_in_place(terms);
        total += *ll;
    }
    total / data.nrows() as f64
}

/// Per-column population variance of `data`.
fn column_variances(data: &Array2<f64>) -> Vec<f64> {
    data.var_axis(Axis(0), 0.0).to_vec()
}

impl GmmParams {
    /// The settings as given.
    pub fn config(&self) -> &GmmConfig {
        &self.config
    }

    /// The same settings with another seed.
    pub fn with_seed(&self, seed: u64) -> GmmParams {
        let mut config = self.config.clone();
        config.seed = seed;
        GmmParams { config }
    }

    /// Fits a mixture to the rows of `data` (n frames × d, n ≥ d), flooring
    /// variances relative to the data's own per-dimension variance.
    pub fn fit(&self, data: ArrayView2<'_, f64>) -> Result<(Gmm, FitReport), GmmError> {
        let data = data.as_standard_layout().into_owned();
        let variance = column_variances(&data);
        self.fit_owned(data, &variance)
    }

    /// Fits as [`GmmParams::fit`], flooring variances relative to
    /// `reference_variance` (one per column, ≥ 0) instead.
    pub fn fit_with_reference_variance(
        &self,
        data: ArrayView2<'_, f64>,
        reference_variance: &[f64],
    ) -> Result<(Gmm, FitReport), GmmError> {
        if reference_variance.len() != data.ncols()
            || reference_variance
                .iter()
                .any(|v| !(v.is_finite() && *v >= 0.0))
        {
            return Err(GmmError::InvalidData(format!(
                "reference variance {reference_variance:?} for {} columns",
                data.ncols()
            )));
        }
        self.fit_owned(data.as_standard_layout().into_owned(), reference_variance)
    }

    fn fit_owned(
        &self,
        data: Array2<f64>,
        reference_variance: &[f64],
    ) -> Result<(Gmm, FitReport), GmmError> {
        let config = &self.config;
        let (n, d) = data.dim();
        if !(1..=MAX_DIMS).contains(&d) {
            return Err(GmmError::InvalidData(format!(
                "{d} columns (1..={MAX_DIMS} supported)"
            )));
        }
        if n < d {
            return Err(GmmError::InvalidData(format!(
                "{n} frames, fewer than the {d} dimensions"
            )));
        }
        if let Some(((frame, column), _)) = data.indexed_iter().find(|(_, v)| !v.is_finite()) {
            return Err(GmmError::InvalidData(format!(
                "non-finite value at frame {frame}, column {column}"
            )));
        }
        let floor: Vec<f64> = reference_variance
            .iter()
            .map(|v| (v * config.variance_floor_ratio).max(ABSOLUTE_VARIANCE_FLOOR))
            .collect();
        let broad_variance: Vec<f64> = reference_variance
            .iter()
            .zip(&floor)
            .map(|(v, f)| v.max(*f))
            .collect();
        let initial_components = config.components.min(n / d);
        if initial_components < config.components {
            tracing::info!(
                "GMM: {n} frames in {d} dimensions support at most {initial_components} \
                 of the {} components requested",
                config.components
            );
        }
        let min_mass = d as f64;

        // k-means++ on standardised data, then an M-step from hard labels.
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut standardised = data.clone();
        for (mut column, v) in standardised.columns_mut().into_iter().zip(&broad_variance) {
            column /= v.sqrt();
        }
        let labels = kmeans(
            standardised.view(),
            initial_components,
            config.kmeans_restarts,
            config.kmeans_max_iterations,
            &mut rng,
        );
        let mut resp = Array2::zeros((n, initial_components));
        for (i, &label) in labels.iter().enumerate() {
            resp[[i, label]] = 1.0;
        }
        let mut components = m_step(&data, &resp, config.covariance, &floor);
        for c in components.iter_mut().filter(|c| c.mass < min_mass) {
            c.covariance = broad_covariance(&broad_variance);
        }
        let mut gmm = build(&components, d, config.covariance)?;

        let mut frame_log_likelihood = vec![0.0; n];
        let mut mean_log_likelihood = e_step(&gmm, &data, &mut resp, &mut frame_log_likelihood);
        let (mut reseeds_left, mut reseeded, mut dropped) = (config.components, 0, 0);
        let (mut iterations, mut converged) = (0, false);
        while iterations < config.max_iterations {
            iterations += 1;
            let mut components = m_step(&data, &resp, config.covariance, &floor);
            let mut changed = false;
            let mut taken: Vec<usize> = Vec::new();
            let mut c = 0;
            while c < components.len() {
                if components[c].mass >= min_mass {
                    c += 1;
                    continue;
                }
                changed = true;
                if reseeds_left == 0 || components.len() == 1 {
                    components.remove(c);
                    dropped += 1;
                    continue;
                }
                // Re-seed at the worst-explained frame not yet taken this round.
                let worst = (0..n)
                    .filter(|i| !taken.contains(i))
                    .min_by(|&a, &b| {
                        frame_log_likelihood[a]
                            .total_cmp(&frame_log_likelihood[b])
                            .then(a.cmp(&b))
                    })
                    .unwrap_or(0);
                taken.push(worst);
                let estimate = &mut components[c];
                estimate.mean = [0.0; MAX_DIMS];
                for (m, x) in estimate.mean.iter_mut().zip(data.row(worst)) {
                    *m = *x;
                }
                estimate.covariance = broad_covariance(&broad_variance);
                estimate.mass = n as f64 / initial_components as f64;
                reseeds_left -= 1;
                reseeded += 1;
                c += 1;
            }
            if components.is_empty() {
                // Every component lost its support (only possible with
                // re-seeds used up): keep one over all the data.
                components = m_step(&data, &Array2::ones((n, 1)), config.covariance, &floor);
            }
            gmm = build(&components, d, config.covariance)?;
            let next = e_step(&gmm, &data, &mut resp, &mut frame_log_likelihood);
            let small_change = (next - mean_log_likelihood).abs()
                <= config.relative_tolerance * mean_log_likelihood.abs();
            mean_log_likelihood = next;
            if small_change && !changed {
                converged = true;
                break;
            }
        }
        let report = FitReport {
            frames: n,
            requested_components: config.components,
            initial_components,
            components: gmm.components(),
            reseeded,
            dropped,
            iterations,
            converged,
            mean_log_likelihood,
        };
        Ok((gmm, report))
    }
}

/// The conditional density of the `target` dimensions of a joint mixture
/// given its `given` dimensions, eq. (6)–(10):
///
/// p(x_t | x_g) = Σ_k P(k | x_g) N(x_t; X_k(x_g), Y_k), with
/// P(k | x_g) ∝ w_k N(x_g; μ_g,k, Σ_gg,k) (eq. 7),
/// X_k = μ_t,k + Σ_tg,k Σ_gg,k⁻¹ (x_g − μ_g,k) (eq. 9),
/// Y_k = Σ_tt,k − Σ_tg,k Σ_gg,k⁻¹ Σ_gt,k (eq. 10).
///
/// Dimensions of the joint in neither set are marginalised out (their rows
/// and columns are simply not selected). Serialisable through its joint
/// [`Mixture`] and the two index lists.
#[derive(Clone, Debug, PartialEq)]
pub struct ConditionalGmm {
    joint: Mixture,
    given: Vec<usize>,
    target: Vec<usize>,
    /// The marginal over `given`: numerator and denominator of eq. (7).
    given_marginal: Gmm,
    /// Lane-wise as in [`Gmm`], the blocks matching `given_marginal`'s: t
    /// rows of μ_t,k; t × g rows of Σ_tg,k Σ_gg,k⁻¹ (row-major); the
    /// t(t+1)/2 lower-triangle entries of L⁻¹ with Y_k = L Lᵀ; one row of
    /// −½(t ln 2π + ln |Y_k|).
    lanes: Vec<Lanes>,
}

/// One component's part of eq. (9)–(10), as computed at construction.
pub(crate) struct ConditionalComponent {
    /// μ_t,k.
    pub(crate) target_mean: Vec<f64>,
    /// Σ_tg,k Σ_gg,k⁻¹, t × g row-major.
    pub(crate) regression: Vec<f64>,
    /// L⁻¹ with Y_k = L Lᵀ, t × t row-major, lower triangular.
    pub(crate) inverse_factor: Vec<f64>,
    /// −½(t ln 2π + ln |Y_k|).
    pub(crate) log_norm: f64,
}

/// Eq. (9)–(10) for every component of a validated `joint`, with `given`
/// and `target` checked disjoint and in range.
pub(crate) fn conditional_components(
    joint: &Mixture,
    given: &[usize],
    target: &[usize],
) -> Result<Vec<ConditionalComponent>, GmmError> {
    let t = target.len();
    (0..joint.components())
        .map(|c| {
            let given_cov = joint.covariance_block(c, given, given);
            let given_target_cov = joint.covariance_block(c, given, target);
            let target_cov = joint.covariance_block(c, target, target);
            let not_pd =
                || invalid_mixture(format!("component {c}: Σ_gg is not positive definite"));
            // Σ_gg⁻¹ Σ_gt (g × t) = (Σ_tg Σ_gg⁻¹)ᵀ.
            let solved = nalgebra::Cholesky::new(given_cov)
                .ok_or_else(not_pd)?
                .solve(&given_target_cov);
            let regression = solved.transpose();
            let mut conditional_cov = target_cov - &regression * &given_target_cov;
            conditional_cov = (&conditional_cov + conditional_cov.transpose()) * 0.5;
            let (inverse, log_det) = inverse_cholesky(conditional_cov).ok_or_else(|| {
                invalid_mixture(format!(
                    "component {c}: conditional covariance is not positive definite"
                ))
            })?;
            let mut component = ConditionalComponent {
                target_mean: target.iter().map(|&j| joint.mean(c)[j]).collect(),
                regression: Vec::new(),
                inverse_factor: Vec::new(),
                log_norm: -0.5 * (t as f64 * LN_2PI + log_det),
            };
            push_row_major(&regression, &mut component.regression);
            push_row_major(&inverse, &mut component.inverse_factor);
            Ok(component)
        })
        .collect()
}

impl ConditionalGmm {
    /// Builds the conditional of `target` given `given` (disjoint, non-empty
    /// lists of dimensions of `joint`); validates `joint` on the way.
    pub fn new(joint: Mixture, given: &[usize], target: &[usize]) -> Result<Self, GmmError> {
        joint.validate()?;
        let d = joint.dims;
        let in_range = |list: &[usize]| !list.is_empty() && list.iter().all(|&j| j < d);
        let mut all: Vec<usize> = given.iter().chain(target).copied().collect();
        all.sort_unstable();
        all.dedup();
        if !in_range(given) || !in_range(target) || all.len() != given.len() + target.len() {
            return Err(invalid_mixture(format!(
                "cannot condition dimensions {target:?} on {given:?} of a {d}-D mixture"
            )));
        }
        let given_marginal = Gmm::new(joint.select(given)?)?;
        let t = target.len();
        let mut rows = Vec::new();
        for component in conditional_components(&joint, given, target)? {
            rows.extend_from_slice(&component.target_mean);
            rows.extend_from_slice(&component.regression);
            lower_triangle(&component.inverse_factor, t, &mut rows);
            rows.push(component.log_norm);
        }
        let lanes = pack_lanes(&rows, rows.len() / joint.components());
        Ok(ConditionalGmm {
            joint,
            given: given.to_vec(),
            target: target.to_vec(),
            given_marginal,
            lanes,
        })
    }

    /// The joint mixture it was built from.
    pub fn joint(&self) -> &Mixture {
        &self.joint
    }

    /// The conditioning dimensions (of the joint).
    pub fn given(&self) -> &[usize] {
        &self.given
    }

    /// The modelled dimensions (of the joint).
    pub fn target(&self) -> &[usize] {
        &self.target
    }

    /// ln p(x_t | x_g), eq. (6), with `x` a point in the joint's
    /// coordinates (entries outside `given` and `target` are ignored).
    /// O(K·(g² + t·g + t²)), allocation-free.
    // Inlined where it is called, so the AVX2 build of the caller covers it.
    #[inline(always)]
    pub fn log_density(&self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.joint.dims, "point of the wrong dimension");
        let (g, t) = (self.given.len(), self.target.len());
        let mut x_given = [0.0; MAX_DIMS];
        for (v, &j) in x_given.iter_mut().zip(&self.given) {
            *v = x[j];
        }
        let mut x_target = [0.0; MAX_DIMS];
        for (v, &j) in x_target.iter_mut().zip(&self.target) {
            *v = x[j];
        }
        // The emission structures' dimensions as constants, so that every
        // loop unrolls (see `Gmm::block_log_densities`).
        match (g, t) {
            (1, 6) => self.log_density_of(&x_given[..1], &x_target[..6]),
            (2, 6) => self.log_density_of(&x_given[..2], &x_target[..6]),
            (3, 6) => self.log_density_of(&x_given[..3], &x_target[..6]),
            _ => self.log_density_of(&x_given[..g], &x_target[..t]),
        }
    }

    /// ln p(x_t | x_g) from the gathered blocks.
    #[inline(always)]
    fn log_density_of(&self, x_given: &[f64], x_target: &[f64]) -> f64 {
        let (g, t) = (x_given.len(), x_target.len());
        let row_len = self.lanes.len() / self.joint.components().div_ceil(LANES);
        let mut numerator = LogSumExp::EMPTY;
        let mut denominator = LogSumExp::EMPTY;
        let mut centred_given = [[0.0; LANES]; MAX_DIMS];
        let mut residual = [[0.0; LANES]; MAX_DIMS];
        for ((given_block, n), block) in self
            .given_marginal
            .blocks()
            .zip(self.lanes.chunks_exact(row_len))
        {
            let occupancy =
                self.given_marginal
                    .block_log_densities(given_block, x_given, &mut centred_given);
            let (means, rest) = block.split_at(t);
            let (regression, rest) = rest.split_at(t * g);
            let (factor, log_norm) = rest.split_at(rest.len() - 1);
            // Residual x_t − X_k, with X_k from eq. (9).
            for (((res, xi), m), row) in residual
                .iter_mut()
                .zip(x_target)
                .zip(means)
                .zip(regression.chunks_exact(g))
            {
                let mut shift = [-0.0; LANES];
                for (a, c) in row.iter().zip(&centred_given[..g]) {
                    for l in 0..LANES {
                        shift[l] += a[l] * c[l];
                    }
                }
                for l in 0..LANES {
                    res[l] = xi - m[l] - shift[l];
                }
            }
            let norm2 = whitened_norm2(factor, &residual[..t]);
            let joint: Lanes =
                std::array::from_fn(|l| occupancy[l] + log_norm[0][l] - 0.5 * norm2[l]);
            denominator.add_block(&occupancy, n);
            numerator.add_block(&joint, n);
        }
        numerator.value() - denominator.value()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::RngExt;

    /// A standard normal draw (Box–Muller).
    pub(crate) fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
        let u: f64 = 1.0 - rng.random::<f64>();
        let v: f64 = rng.random::<f64>();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    /// n draws from a mixture (full or diagonal), as rows.
    pub(crate) fn sample(mixture: &Mixture, n: usize, rng: &mut ChaCha8Rng) -> Array2<f64> {
        let d = mixture.dims;
        let factors: Vec<DMatrix<f64>> = (0..mixture.components())
            .map(|k| {
                let cov = DMatrix::from_fn(d, d, |r, c| mixture.covariance_entry(k, r, c));
                nalgebra::Cholesky::new(cov).expect("PD").unpack()
            })
            .collect();
        let mut out = Array2::zeros((n, d));
        for mut row in out.rows_mut() {
            let mut u = rng.random::<f64>();
            let mut k = 0;
            while k + 1 < mixture.components() && u >= mixture.weights[k] {
                u -= mixture.weights[k];
                k += 1;
            }
            let z = nalgebra::DVector::from_fn(d, |_, _| standard_normal(rng));
            let x = &factors[k] * z;
            for j in 0..d {
                row[j] = mixture.mean(k)[j] + x[j];
            }
        }
        out
    }

    /// A random symmetric positive-definite d × d matrix, row-major.
    pub(crate) fn random_spd(d: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let a = DMatrix::from_fn(d, d, |_, _| standard_normal(rng));
        let m = &a * a.transpose() / d as f64 + DMatrix::identity(d, d) * 0.2;
        let mut out = Vec::new();
        push_row_major(&m, &mut out);
        out
    }

    /// A random K-component full-covariance mixture in d dimensions.
    pub(crate) fn random_full_mixture(d: usize, k: usize, rng: &mut ChaCha8Rng) -> Mixture {
        let raw: Vec<f64> = (0..k).map(|_| 0.2 + rng.random::<f64>()).collect();
        let total: f64 = raw.iter().sum();
        Mixture {
            dims: d,
            covariance: Covariance::Full,
            weights: raw.iter().map(|w| w / total).collect(),
            means: (0..k * d).map(|_| 2.0 * standard_normal(rng)).collect(),
            covariances: (0..k).flat_map(|_| random_spd(d, rng)).collect(),
        }
    }

    fn params(components: usize, covariance: Covariance, seed: u64) -> GmmParams {
        GmmConfig {
            components,
            covariance,
            seed,
            ..GmmConfig::default()
        }
        .check()
        .unwrap()
    }

    /// For each true component, the index of the fitted one with the nearest
    /// mean.
    fn match_components(truth: &Mixture, fitted: &Mixture) -> Vec<usize> {
        (0..truth.components())
            .map(|k| {
                (0..fitted.components())
                    .min_by(|&a, &b| {
                        let dist = |c: usize| -> f64 {
                            truth
                                .mean(k)
                                .iter()
                                .zip(fitted.mean(c))
                                .map(|(x, y)| (x - y) * (x - y))
                                .sum()
                        };
                        dist(a).total_cmp(&dist(b))
                    })
                    .unwrap()
            })
            .collect()
    }

    fn assert_recovers(truth: &Mixture, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let data = sample(truth, 6000, &mut rng);
        let k = truth.components();
        let p = params(k, truth.covariance, seed);
        let (gmm, report) = p.fit(data.view()).unwrap();
        assert!(report.converged, "{report:?}");
        let fitted = gmm.mixture();
        assert_eq!(fitted.components(), k);
        let matched = match_components(truth, fitted);
        let mut sorted = matched.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(
            sorted.len(),
            k,
            "two true components matched one: {matched:?}"
        );
        let d = truth.dims;
        for (t, &f) in matched.iter().enumerate() {
            assert!(
                (truth.weights[t] - fitted.weights[f]).abs() < 0.03,
                "weight {t}: {} vs {}",
                truth.weights[t],
                fitted.weights[f]
            );
            for j in 0..d {
                let (a, b) = (truth.mean(t)[j], fitted.mean(f)[j]);
                assert!((a - b).abs() < 0.12, "mean {t}/{j}: {a} vs {b}");
                for s in 0..d {
                    let (a, b) = (
                        truth.covariance_entry(t, j, s),
                        fitted.covariance_entry(f, j, s),
                    );
                    let scale =
                        (truth.covariance_entry(t, j, j) * truth.covariance_entry(t, s, s)).sqrt();
                    assert!(
                        (a - b).abs() < 0.12 * scale,
                        "covariance {t}/({j},{s}): {a} vs {b}"
                    );
                }
            }
        }
        // Same seed, same result, bit for bit.
        let (again, _) = p.fit(data.view()).unwrap();
        assert_eq!(again.mixture(), fitted);
    }

    /// ‖L⁻¹ v‖² for the lower-triangular row-major `inverse_factor` (d × d),
    /// one row at a time.
    fn reference_whitened_norm2(inverse_factor: &[f64], v: &[f64]) -> f64 {
        let d = v.len();
        let mut norm2 = 0.0;
        for r in 0..d {
            let row = &inverse_factor[r * d..r * d + r + 1];
            let z: f64 = row.iter().zip(&v[..=r]).map(|(a, b)| a * b).sum();
            norm2 += z * z;
        }
        norm2
    }

    /// Eq. (3)–(5) one component at a time from the flat factors of
    /// [`Mixture::factorise`]: the formula the lane-wise [`Gmm`] must equal
    /// bit for bit.
    pub(crate) struct ReferenceGmm {
        mixture: Mixture,
        inverse_factors: Vec<f64>,
        log_norms: Vec<f64>,
    }

    impl ReferenceGmm {
        pub(crate) fn new(mixture: &Mixture) -> ReferenceGmm {
            let (inverse_factors, log_norms) = mixture.factorise().unwrap();
            ReferenceGmm {
                mixture: mixture.clone(),
                inverse_factors,
                log_norms,
            }
        }

        pub(crate) fn component_log_density(&self, k: usize, x: &[f64]) -> f64 {
            let d = self.mixture.dims;
            let centred: Vec<f64> = x
                .iter()
                .zip(self.mixture.mean(k))
                .map(|(a, m)| a - m)
                .collect();
            let norm2 = match self.mixture.covariance {
                Covariance::Diagonal => centred
                    .iter()
                    .zip(&self.inverse_factors[k * d..(k + 1) * d])
                    .map(|(c, s)| (c * s) * (c * s))
                    .sum(),
                Covariance::Full => reference_whitened_norm2(
                    &self.inverse_factors[k * d * d..(k + 1) * d * d],
                    &centred,
                ),
            };
            self.log_norms[k] - 0.5 * norm2
        }

        pub(crate) fn log_density(&self, x: &[f64]) -> f64 {
            let terms: Vec<f64> = (0..self.mixture.components())
                .map(|k| self.component_log_density(k, x))
                .collect();
            log_sum_exp(&terms)
        }
    }

    /// Eq. (6)–(10) one component at a time from
    /// [`conditional_components`]: the formula the lane-wise
    /// [`ConditionalGmm`] must equal bit for bit.
    pub(crate) struct ReferenceConditional {
        given: Vec<usize>,
        target: Vec<usize>,
        marginal: ReferenceGmm,
        components: Vec<ConditionalComponent>,
    }

    impl ReferenceConditional {
        pub(crate) fn new(joint: &Mixture, given: &[usize], target: &[usize]) -> Self {
            ReferenceConditional {
                given: given.to_vec(),
                target: target.to_vec(),
                marginal: ReferenceGmm::new(&joint.select(given).unwrap()),
                components: conditional_components(joint, given, target).unwrap(),
            }
        }

        pub(crate) fn log_density(&self, x: &[f64]) -> f64 {
            let x_given: Vec<f64> = self.given.iter().map(|&j| x[j]).collect();
            let mut numerator = Vec::new();
            let mut denominator = Vec::new();
            for (k, component) in self.components.iter().enumerate() {
                let occupancy = self.marginal.component_log_density(k, &x_given);
                denominator.push(occupancy);
                let centred_given: Vec<f64> = x_given
                    .iter()
                    .zip(self.marginal.mixture.mean(k))
                    .map(|(a, m)| a - m)
                    .collect();
                let residual: Vec<f64> = (0..self.target.len())
                    .map(|r| {
                        let row = &component.regression[r * self.given.len()..];
                        let shift: f64 = row.iter().zip(&centred_given).map(|(a, b)| a * b).sum();
                        x[self.target[r]] - component.target_mean[r] - shift
                    })
                    .collect();
                let norm2 = reference_whitened_norm2(&component.inverse_factor, &residual);
                numerator.push(occupancy + component.log_norm - 0.5 * norm2);
            }
            log_sum_exp(&numerator) - log_sum_exp(&denominator)
        }
    }

    /// Exact f64 equality, bit for bit (−0.0 ≠ 0.0).
    pub(crate) fn assert_same(a: f64, b: f64, what: &str) {
        assert!(a.to_bits() == b.to_bits(), "{what}: {a:e} vs {b:e}");
    }

    /// A random K-component diagonal mixture in d dimensions.
    fn random_diagonal_mixture(d: usize, k: usize, rng: &mut ChaCha8Rng) -> Mixture {
        let mut mixture = random_full_mixture(d, k, rng);
        mixture.covariance = Covariance::Diagonal;
        mixture.covariances = (0..k * d).map(|_| 0.05 + rng.random::<f64>()).collect();
        mixture
    }

    #[test]
    fn lane_wise_evaluation_equals_the_one_component_formula_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let prosody: Vec<usize> = (3..9).collect();
        let mut splits: Vec<(Vec<usize>, Vec<usize>)> =
            [&[0, 1, 2][..], &[0], &[1], &[2], &[0, 1], &[0, 2], &[1, 2]]
                .iter()
                .map(|given| (given.to_vec(), prosody.clone()))
                .collect();
        // Out of order, with dimensions marginalised out; one target.
        splits.push((vec![4, 0], vec![8, 2, 6]));
        splits.push(((0..8).collect(), vec![8]));
        // K across one, several and partly filled blocks of lanes.
        for k in 1..=9 {
            let joint = random_full_mixture(9, k, &mut rng);
            let diagonal = random_diagonal_mixture(6, k, &mut rng);
            let gmms = [
                Gmm::new(joint.clone()).unwrap(),
                Gmm::new(joint.select(&prosody).unwrap()).unwrap(),
                Gmm::new(diagonal.clone()).unwrap(),
            ];
            let references = [
                ReferenceGmm::new(&joint),
                ReferenceGmm::new(&joint.select(&prosody).unwrap()),
                ReferenceGmm::new(&diagonal),
            ];
            let conditionals: Vec<(ConditionalGmm, ReferenceConditional)> = splits
                .iter()
                .map(|(given, target)| {
                    (
                        ConditionalGmm::new(joint.clone(), given, target).unwrap(),
                        ReferenceConditional::new(&joint, given, target),
                    )
                })
                .collect();
            let mut terms = vec![0.0; k];
            for i in 0..60 {
                let scale = [3.0, 1e3, 1e6, 1e12][i % 4];
                let x: Vec<f64> = (0..9).map(|_| scale * standard_normal(&mut rng)).collect();
                for (gmm, reference) in gmms.iter().zip(&references) {
                    let x = &x[..gmm.dims()];
                    let what = format!("K = {k}, {}-D {:?}", gmm.dims(), gmm.mixture().covariance);
                    assert_same(gmm.log_density(x), reference.log_density(x), &what);
                    gmm.component_log_densities(x, &mut terms);
                    for (c, &term) in terms.iter().enumerate() {
                        let expected = reference.component_log_density(c, x);
                        assert_same(term, expected, &what);
                        assert_same(gmm.component_log_density(c, x), expected, &what);
                    }
                }
                for (conditional, reference) in &conditionals {
                    let what = format!(
                        "K = {k}, {:?} given {:?}",
                        conditional.target(),
                        conditional.given()
                    );
                    let value = conditional.log_density(&x);
                    assert!(value.is_finite(), "{what}: {value}");
                    assert_same(value, reference.log_density(&x), &what);
                }
            }
        }
    }

    #[test]
    fn em_recovers_a_planted_diagonal_mixture() {
        let truth = Mixture {
            dims: 3,
            covariance: Covariance::Diagonal,
            weights: vec![0.5, 0.3, 0.2],
            means: vec![0.0, 0.0, 0.0, 8.0, -6.0, 2.0, -7.0, 6.0, 9.0],
            covariances: vec![1.0, 0.5, 2.0, 0.3, 1.5, 1.0, 2.0, 1.0, 0.4],
        };
        assert_recovers(&truth, 11);
    }

    #[test]
    fn em_recovers_a_planted_full_mixture() {
        let truth = Mixture {
            dims: 3,
            covariance: Covariance::Full,
            weights: vec![0.6, 0.4],
            means: vec![0.0, 0.0, 0.0, 7.0, 7.0, -7.0],
            covariances: vec![
                1.0, 0.7, 0.2, 0.7, 1.0, -0.3, 0.2, -0.3, 0.8, //
                0.5, -0.3, 0.0, -0.3, 1.2, 0.5, 0.0, 0.5, 1.0,
            ],
        };
        assert_recovers(&truth, 5);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut three = random_full_mixture(4, 3, &mut rng);
        // Spread the means so the planted components are well separated.
        three.means.iter_mut().for_each(|m| *m *= 5.0);
        assert_recovers(&three, 8);
    }

    #[test]
    fn log_sum_exp_in_blocks_agrees_with_the_platform_exp_and_handles_the_edges() {
        // Against the sum with glibc's exp, relative to the overall maximum,
        // for K across one and several blocks, with the maximum in a later
        // block (the rescale) and with −∞ terms among them.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for k in 1..=13 {
            for trial in 0..200 {
                let spread = [1.0, 30.0, 800.0][trial % 3];
                let mut terms: Vec<f64> = (0..k)
                    .map(|_| spread * standard_normal(&mut rng) - 50.0)
                    .collect();
                if trial % 5 == 0 && k > 1 {
                    terms[trial % k] = f64::NEG_INFINITY;
                }
                let max = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let expected = max + terms.iter().map(|t| (t - max).exp()).sum::<f64>().ln();
                let value = log_sum_exp(&terms);
                assert!(
                    (value - expected).abs() <= 1e-14 * expected.abs().max(1.0),
                    "K = {k}: {value} vs {expected} for {terms:?}"
                );
            }
        }
        // One term: itself, exactly (its exp is exactly 1).
        assert_same(log_sum_exp(&[-3.25]), -3.25, "one term");
        // Equal terms: max + ln K.
        assert_same(
            log_sum_exp(&[-2.0; 4]),
            -2.0 + 4f64.ln(),
            "four equal terms",
        );
        let inf = f64::NEG_INFINITY;
        assert_eq!(log_sum_exp(&[]), inf);
        assert_eq!(log_sum_exp(&[inf; 6]), inf);
        // An all-−∞ block adds nothing, before or after a finite one.
        assert_same(
            log_sum_exp(&[inf, inf, inf, inf, -1.0]),
            -1.0,
            "−∞ block first",
        );
        assert_same(
            log_sum_exp(&[-1.0, inf, inf, inf, inf, inf]),
            -1.0,
            "−∞ block last",
        );
        // Terms far below the maximum add exactly nothing.
        assert_same(log_sum_exp(&[0.5, -1e4, -800.0]), 0.5, "far terms");
        assert!(log_sum_exp(&[-1.0, f64::NAN]).is_nan());
        assert!(log_sum_exp(&[inf, f64::NAN]).is_nan());
        assert!(log_sum_exp(&[-1.0, -2.0, -3.0, -4.0, f64::NAN]).is_nan());
    }

    #[test]
    fn log_density_is_finite_far_from_every_component() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let full = Gmm::new(random_full_mixture(9, 4, &mut rng)).unwrap();
        let diagonal = Gmm::new(Mixture {
            dims: 2,
            covariance: Covariance::Diagonal,
            weights: vec![0.5, 0.5],
            means: vec![0.0, 0.0, 1.0, 1.0],
            covariances: vec![1e-4, 1e-4, 1e-4, 1e-4],
        })
        .unwrap();
        for scale in [1e3, 1e6, 1e12] {
            let far = [scale; 9];
            let lf = full.log_density(&far);
            let ld = diagonal.log_density(&far[..2]);
            assert!(lf.is_finite() && lf < -1e3, "{lf}");
            assert!(ld.is_finite() && ld < -1e3, "{ld}");
        }
        // Near the components, the log-sum-exp agrees with the naive sum.
        let x = [0.01, 0.015];
        let naive = (0..2)
            .map(|k| diagonal.component_log_density(k, &x).exp())
            .sum::<f64>()
            .ln();
        assert!((diagonal.log_density(&x) - naive).abs() < 1e-12);
    }

    #[test]
    fn variance_floor_holds_on_a_constant_dimension() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut data = Array2::zeros((400, 3));
        for (i, mut row) in data.rows_mut().into_iter().enumerate() {
            row[0] = standard_normal(&mut rng) + if i % 2 == 0 { 5.0 } else { -5.0 };
            row[1] = 2.5; // constant
            row[2] = standard_normal(&mut rng);
        }
        for covariance in [Covariance::Diagonal, Covariance::Full] {
            let (gmm, _) = params(2, covariance, 0).fit(data.view()).unwrap();
            for k in 0..gmm.components() {
                let v = gmm.mixture().covariance_entry(k, 1, 1);
                assert!(v >= ABSOLUTE_VARIANCE_FLOOR && v.is_finite(), "{v}");
            }
            let on = gmm.log_density(&[5.0, 2.5, 0.0]);
            let off = gmm.log_density(&[5.0, 3.5, 0.0]);
            assert!(on.is_finite() && off.is_finite() && off < on, "{on} {off}");
            // A reference variance of 1 floors the constant dimension at 1e-3.
            let (floored, _) = params(2, covariance, 0)
                .fit_with_reference_variance(data.view(), &[1.0, 1.0, 1.0])
                .unwrap();
            for k in 0..floored.components() {
                let v = floored.mixture().covariance_entry(k, 1, 1);
                assert!((v - 1e-3).abs() < 1e-12, "{v}");
            }
        }
    }

    #[test]
    fn tiny_data_reduces_components_and_constant_data_fits() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let data = Array2::from_shape_fn((13, 6), |_| standard_normal(&mut rng));
        let (gmm, report) = params(4, Covariance::Full, 0).fit(data.view()).unwrap();
        assert_eq!(report.initial_components, 2);
        assert!(gmm.components() <= 2);
        let constant = Array2::from_elem((50, 2), 1.0);
        let (gmm, _) = params(3, Covariance::Diagonal, 0)
            .fit(constant.view())
            .unwrap();
        assert!(gmm.log_density(&[1.0, 1.0]).is_finite());
        let few = Array2::zeros((2, 3));
        assert!(matches!(
            params(1, Covariance::Diagonal, 0).fit(few.view()),
            Err(GmmError::InvalidData(_))
        ));
    }

    #[test]
    fn lost_components_are_reseeded_or_dropped() {
        // Two tight clusters and a far outlier, fitted with more components
        // than the data supports: the result is still a valid mixture.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut data = Array2::zeros((60, 2));
        for (i, mut row) in data.rows_mut().into_iter().enumerate() {
            let c = if i < 30 { 0.0 } else { 10.0 };
            row[0] = c + 0.1 * standard_normal(&mut rng);
            row[1] = c + 0.1 * standard_normal(&mut rng);
        }
        data[[59, 0]] = 1000.0;
        let (gmm, report) = params(6, Covariance::Full, 0).fit(data.view()).unwrap();
        assert!(report.reseeded + report.dropped > 0, "{report:?}");
        assert_eq!(
            report.components,
            report.initial_components - report.dropped
        );
        gmm.mixture().validate().unwrap();
    }

    #[test]
    fn config_check_rejects_bad_settings() {
        for config in [
            GmmConfig {
                components: 0,
                ..GmmConfig::default()
            },
            GmmConfig {
                variance_floor_ratio: 0.0,
                ..GmmConfig::default()
            },
            GmmConfig {
                relative_tolerance: f64::NAN,
                ..GmmConfig::default()
            },
            GmmConfig {
                max_iterations: 0,
                ..GmmConfig::default()
            },
        ] {
            assert!(matches!(
                config.check(),
                Err(GmmError::InvalidParameter { .. })
            ));
        }
    }

    /// Relative agreement in the log domain: |a − b| ≤ 1e-9 · max(|a|, 1).
    pub(crate) fn assert_close_log(a: f64, b: f64) {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1.0),
            "{a} vs {b} (difference {})",
            a - b
        );
    }

    #[test]
    fn conditional_is_joint_over_marginal() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let joint = random_full_mixture(9, 3, &mut rng);
        let target: Vec<usize> = (3..9).collect();
        let subsets: [&[usize]; 7] = [&[0, 1, 2], &[0], &[1], &[2], &[0, 1], &[0, 2], &[1, 2]];
        for given in subsets {
            let conditional = ConditionalGmm::new(joint.clone(), given, &target).unwrap();
            let both: Vec<usize> = given.iter().chain(&target).copied().collect();
            let joint_marginal = Gmm::new(joint.select(&both).unwrap()).unwrap();
            let given_marginal = Gmm::new(joint.select(given).unwrap()).unwrap();
            for _ in 0..50 {
                let x: Vec<f64> = (0..9).map(|_| 3.0 * standard_normal(&mut rng)).collect();
                let xb: Vec<f64> = both.iter().map(|&j| x[j]).collect();
                let xg: Vec<f64> = given.iter().map(|&j| x[j]).collect();
                let expected = joint_marginal.log_density(&xb) - given_marginal.log_density(&xg);
                assert_close_log(conditional.log_density(&x), expected);
            }
        }
    }

    #[test]
    fn conditional_rejects_overlapping_or_empty_blocks() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let joint = random_full_mixture(4, 2, &mut rng);
        assert!(ConditionalGmm::new(joint.clone(), &[0, 1], &[1, 2]).is_err());
        assert!(ConditionalGmm::new(joint.clone(), &[], &[1, 2]).is_err());
        assert!(ConditionalGmm::new(joint, &[0], &[4]).is_err());
    }

    #[test]
    fn validate_rejects_corrupt_mixtures() {
        let good = Mixture {
            dims: 2,
            covariance: Covariance::Full,
            weights: vec![0.25, 0.75],
            means: vec![0.0, 0.0, 1.0, 1.0],
            covariances: vec![1.0, 0.5, 0.5, 1.0, 2.0, 0.0, 0.0, 2.0],
        };
        good.validate().unwrap();
        let corrupt = |f: &dyn Fn(&mut Mixture)| {
            let mut m = good.clone();
            f(&mut m);
            m.validate().unwrap_err()
        };
        let cases: Vec<(&str, GmmError)> = vec![
            (
                "not positive definite",
                corrupt(&|m| m.covariances[1..3].copy_from_slice(&[2.0, 2.0])),
            ),
            ("not symmetric", corrupt(&|m| m.covariances[1] = 0.9)),
            ("sum to", corrupt(&|m| m.weights[0] = 0.2)),
            ("must be > 0", corrupt(&|m| m.weights = vec![-0.5, 1.5])),
            (
                "mean entries",
                corrupt(&|m| m.means.pop().map(drop).unwrap_or(())),
            ),
            (
                "covariance entries",
                corrupt(&|m| m.covariance = Covariance::Diagonal),
            ),
            ("dimensions", corrupt(&|m| m.dims = 0)),
            ("dimensions", corrupt(&|m| m.dims = 10)),
            ("non-finite", corrupt(&|m| m.means[0] = f64::NAN)),
            ("no components", corrupt(&|m| m.weights.clear())),
        ];
        for (needle, error) in cases {
            assert!(
                error.to_string().contains(needle),
                "{error} (expected “{needle}”)"
            );
        }
        let diagonal = Mixture {
            dims: 2,
            covariance: Covariance::Diagonal,
            weights: vec![1.0],
            means: vec![0.0, 0.0],
            covariances: vec![1.0, 0.0],
        };
        assert!(diagonal
            .validate()
            .unwrap_err()
            .to_string()
            .contains("variance 1"));
    }

    #[test]
    fn gmm_serialises_as_its_mixture_and_validates_on_load() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let gmm = Gmm::new(random_full_mixture(3, 2, &mut rng)).unwrap();
        let json = serde_json::to_string(&gmm).unwrap();
        let back: Gmm = serde_json::from_str(&json).unwrap();
        assert_eq!(back, gmm);
        let mut bad: serde_json::Value = serde_json::from_str(&json).unwrap();
        bad["weights"][0] = serde_json::json!(0.9);
        assert!(serde_json::from_value::<Gmm>(bad).is_err());
    }
}
