//! EM for a K-component mixture with diagonal (eq. 3) or full (eq. 4–5)
//! covariances: [`GmmConfig`] → [`GmmParams`] (checked once) →
//! [`GmmParams::fit`], giving a [`Gmm`] and a [`FitReport`]. The choices
//! the paper leaves open are in the parent module's doc.

use nalgebra::DMatrix;
use ndarray::{Array2, ArrayView2, Axis};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::density::Gmm;
use super::error::GmmError;
use super::lanes::log_sum_exp;
use super::mixture::{Covariance, Mixture, MAX_DIMS};
use crate::exp::exp_in_place;
use crate::kmeans::kmeans;

/// Smallest variance floor, in the data's squared units, for dimensions
/// whose reference variance is zero.
pub const ABSOLUTE_VARIANCE_FLOOR: f64 = 1e-9;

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
