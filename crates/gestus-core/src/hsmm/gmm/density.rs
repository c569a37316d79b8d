//! [`Gmm`]: a validated mixture with its factors precomputed lane-wise, so
//! that ln p(x) (eq. 3–5) is O(K·d²), stack-only and allocation-free.

use serde::{Deserialize, Serialize};

use super::error::GmmError;
use super::lanes::{lower_triangle, pack_lanes, whitened_norm2, Lanes, LogSumExp, LANES};
use super::mixture::{Covariance, Mixture, MAX_DIMS};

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
    pub(super) fn blocks(&self) -> impl Iterator<Item = (&[Lanes], usize)> {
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
    pub(super) fn block_log_densities(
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
