//! [`ConditionalGmm`]: p(x_t | x_g) from a joint mixture, eq. (6)–(10),
//! with the regressions and conditional covariances factorised at
//! construction and the density evaluated lane-wise like [`Gmm`]'s.

use super::density::Gmm;
use super::error::{invalid_mixture, GmmError};
use super::lanes::{lower_triangle, pack_lanes, whitened_norm2, Lanes, LogSumExp, LANES};
use super::mixture::{inverse_cholesky, push_row_major, Mixture, LN_2PI, MAX_DIMS};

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
