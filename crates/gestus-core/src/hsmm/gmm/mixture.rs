//! The stored form of a Gaussian mixture ([`Mixture`]: plain `Vec<f64>`
//! parameters, as in model files), its validation and factorisation
//! (inverse Cholesky factors and log-normalisers, by nalgebra), and its
//! marginals ([`Mixture::select`]: a Gaussian's marginal is its sub-blocks,
//! so a mixture's is too).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::error::{invalid_mixture, GmmError};

/// The largest dimension a mixture may have ([f^a f^p] is 9-D).
pub const MAX_DIMS: usize = 9;
/// How far the weights of a valid mixture may sum from 1.
pub const WEIGHT_SUM_TOLERANCE: f64 = 1e-6;
/// How far a full covariance may be from symmetric, relative to the larger
/// of the two entries (and 1).
const SYMMETRY_TOLERANCE: f64 = 1e-9;
/// ln 2π.
pub(super) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The covariance form of every component of a mixture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Covariance {
    /// Variances only (eq. 3).
    Diagonal,
    /// Full symmetric positive-definite matrices (eq. 4–5).
    Full,
}

/// The parameters of a Gaussian mixture in plain form, as stored in model
/// files: K = `weights.len()` components in `dims` dimensions. Check one
/// read from outside with [`Mixture::validate`] (or build a [`Gmm`](super::density::Gmm), which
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
pub(super) fn inverse_cholesky(matrix: DMatrix<f64>) -> Option<(DMatrix<f64>, f64)> {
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
pub(super) fn push_row_major(matrix: &DMatrix<f64>, out: &mut Vec<f64>) {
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
    pub(super) fn covariance_block(
        &self,
        k: usize,
        rows: &[usize],
        cols: &[usize],
    ) -> DMatrix<f64> {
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
    pub(super) fn factorise(&self) -> Result<(Vec<f64>, Vec<f64>), GmmError> {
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
