//! ε-support-vector regression with an RBF kernel (§4.1, §5.1; the paper
//! uses libsvm, its reference \[46\]): the trained model ([`SvrModel`], plain
//! vectors for the model bundle) and its SMO solver ([`fit`]).
//!
//! Written by hand rather than taken from `linfa-svm`, which holds the
//! whole dense n × n kernel matrix. The solver follows libsvm's `Solver`
//! for ε-SVR (Chang & Lin 2011, §4.1.2; Fan, Chen & Lin 2005 for the
//! working set):
//! - the dual over 2n variables α = [α⁺; α⁻] with signs y = [+1…; −1…],
//!   `min ½ αᵀQα + pᵀα`, `yᵀα = 0`, `0 ≤ α ≤ C`, where `Q_ij = y_i y_j
//!   K(x_i, x_j)` and `p = [ε − y; ε + y]`;
//! - WSS2: `i` maximises the violation `−y_i ∇_i`, `j` minimises the
//!   second-order objective decrease `−(grad_diff)² / quad_coef`;
//! - stop when the maximal violation `m(α) − M(α) < tolerance` (libsvm's
//!   `-e`, default 10⁻³); no shrinking (it changes only the speed);
//! - kernel rows in an LRU cache bounded by `kernel_cache_mb`;
//! - bias from the free support vectors' mean, or the middle of the
//!   feasible interval if none is free (libsvm's `calculate_rho`).
//!
//! The prediction is `f(x) = Σ_s coef_s · exp(−γ‖x_s − x‖²) + bias`; its cost
//! is linear in the number of support vectors. [`SvrSet`] evaluates several
//! SVRs at one input with one kernel row: the affect SVRs are trained on the
//! same frames, so their support vectors mostly coincide, and each distinct
//! one's kernel value is computed once (support vectors stored
//! dimension-major so that the distance loop vectorises), then each model
//! sums its own terms in its own order — bit for bit [`SvrModel::predict`].
//!
//! Every kernel value — prediction, [`SvrSet`] and the solver's kernel
//! cache — is `exp` by `crate::exp`, four at a time: within 2 ulp of
//! glibc's scalar `exp`, exactly 0 for `γ‖x − s‖² > 708`. Each lane's
//! value does not depend on its neighbours, so one (γ, x, s) has the same
//! kernel value, to the bit, in training, in [`SvrModel::predict`] and in
//! [`SvrSet::predict`].
//!
//! Delay: 0 frames (a per-frame function of its input).

use multiversion::multiversion;
use serde::{Deserialize, Serialize};

use super::error::AffectError;
use crate::exp::{exp_in_place, exp_lanes, LANES};

/// libsvm's τ: the curvature used when a pair's is not positive.
const TAU: f64 = 1e-12;

/// A trained ε-SVR in plain form (what the model bundle stores).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SvrModel {
    /// Input dimension.
    pub dims: usize,
    /// γ of the RBF kernel `exp(−γ‖x − x'‖²)`, per squared input unit.
    pub gamma: f64,
    /// Added to the kernel sum (libsvm's −ρ).
    pub bias: f64,
    /// Support vectors, row-major, `dual_coef.len() × dims`.
    pub support_vectors: Vec<f64>,
    /// `α⁺ − α⁻` of each support vector, in `[−C, C]`.
    pub dual_coef: Vec<f64>,
}

/// Solver settings; checked by the affect stage's params.
#[derive(Clone, Debug, PartialEq)]
pub struct SvrSettings {
    /// Penalty C.
    pub c: f64,
    /// Half-width ε of the insensitive tube.
    pub epsilon: f64,
    /// γ of the RBF kernel.
    pub gamma: f64,
    /// Stopping tolerance on the maximal KKT violation.
    pub tolerance: f64,
    /// Memory for cached kernel rows, MB (at least two rows are kept).
    pub kernel_cache_mb: usize,
    /// Iteration limit; past it training fails rather than return a
    /// solution that is not optimal.
    pub max_iterations: usize,
}

impl SvrModel {
    /// The regression value at `x` (`x.len() == dims`, not checked here:
    /// [`SvrModel::validate`] and the caller's input checks do that).
    pub fn predict(&self, x: &[f64]) -> f64 {
        let mut sum = self.bias;
        // Four kernel values per `exp_lanes`, summed in support-vector order.
        for (svs, coefs) in self
            .support_vectors
            .chunks(LANES * self.dims)
            .zip(self.dual_coef.chunks(LANES))
        {
            let mut arguments = [0.0; LANES];
            for (a, sv) in arguments.iter_mut().zip(svs.chunks_exact(self.dims)) {
                *a = -self.gamma * squared_distance(sv, x);
            }
            for (&coef, kernel) in coefs.iter().zip(exp_lanes(arguments)) {
                sum += coef * kernel;
            }
        }
        sum
    }

    /// Support vectors kept.
    pub fn support_vector_count(&self) -> usize {
        self.dual_coef.len()
    }

    /// Checks shapes and that every number is finite; `what` names the
    /// model in the error.
    pub fn validate(&self, what: &'static str) -> Result<(), AffectError> {
        let bad = |problem: String| Err(AffectError::InvalidModel { what, problem });
        if self.dims == 0 {
            return bad("input dimension is 0".into());
        }
        if self.support_vectors.len() != self.dual_coef.len() * self.dims {
            return bad(format!(
                "{} support-vector values for {} coefficients of dimension {}",
                self.support_vectors.len(),
                self.dual_coef.len(),
                self.dims
            ));
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0) {
            return bad(format!(
                "gamma = {} must be finite and positive",
                self.gamma
            ));
        }
        if !self.bias.is_finite() {
            return bad("bias is not finite".into());
        }
        if let Some(i) = self
            .support_vectors
            .iter()
            .chain(&self.dual_coef)
            .position(|v| !v.is_finite())
        {
            return bad(format!(
                "value {i} of the support vectors/coefficients is not finite"
            ));
        }
        Ok(())
    }
}

/// Several SVRs evaluated at the same input, sharing the kernel values of
/// their common support vectors (see the module doc). Allocates in `new`
/// only; [`SvrSet::predict`] gives exactly what each model's
/// [`SvrModel::predict`] gives.
#[derive(Clone, Debug)]
pub struct SvrSet {
    dims: usize,
    /// The distinct (γ, support vector) pairs, dimension-major: value `d` of
    /// pair `u` at `[d · len + u]`.
    columns: Vec<f64>,
    /// −γ of each distinct pair.
    neg_gamma: Vec<f64>,
    /// Per model: its bias, and for each of its support vectors in order the
    /// index of its pair and its coefficient.
    models: Vec<(f64, Vec<(u32, f64)>)>,
    /// Distinct pairs.
    len: usize,
}

impl SvrSet {
    /// The set of `models`, which must share one input dimension (the
    /// caller validates them).
    pub fn new(models: &[&SvrModel]) -> SvrSet {
        let dims = models.first().map_or(1, |m| m.dims);
        let mut index = std::collections::HashMap::new();
        let mut rows: Vec<&[f64]> = Vec::new();
        let mut neg_gamma = Vec::new();
        let members = models
            .iter()
            .map(|m| {
                let terms = m
                    .support_vectors
                    .chunks_exact(dims)
                    .zip(&m.dual_coef)
                    .map(|(sv, &coef)| {
                        let key: Vec<u64> = std::iter::once(m.gamma)
                            .chain(sv.iter().copied())
                            .map(f64::to_bits)
                            .collect();
                        let u = *index.entry(key).or_insert_with(|| {
                            rows.push(sv);
                            neg_gamma.push(-m.gamma);
                            rows.len() - 1
                        });
                        (u as u32, coef)
                    })
                    .collect();
                (m.bias, terms)
            })
            .collect();
        let len = rows.len();
        let mut columns = vec![0.0; dims * len];
        for (u, row) in rows.iter().enumerate() {
            for (d, &v) in row.iter().enumerate() {
                columns[d * len + u] = v;
            }
        }
        SvrSet {
            dims,
            columns,
            neg_gamma,
            models: members,
            len,
        }
    }

    /// Distinct support vectors over all models: the length of the kernel
    /// row [`SvrSet::predict`] needs.
    pub fn distinct_support_vectors(&self) -> usize {
        self.len
    }

    /// Every model's regression value at `x` (`x.len()` the shared
    /// dimension), written to `out` in model order. `kernel` is the
    /// caller's scratch of [`SvrSet::distinct_support_vectors`] values, so
    /// one set serves any number of streams.
    pub fn predict(&self, x: &[f64], kernel: &mut [f64], out: &mut [f64]) {
        predict_set(self, x, kernel, out)
    }

    #[inline(always)]
    fn predict_inline(&self, x: &[f64], kernel: &mut [f64], out: &mut [f64]) {
        let len = self.len;
        let k = &mut kernel[..len];
        k.fill(0.0);
        // ‖x_s − x‖², summed over the dimensions in order as
        // `squared_distance` does.
        for (column, &xd) in self.columns.chunks_exact(len.max(1)).zip(&x[..self.dims]) {
            for (acc, &v) in k.iter_mut().zip(column) {
                let diff = v - xd;
                *acc += diff * diff;
            }
        }
        for (acc, &g) in k.iter_mut().zip(&self.neg_gamma) {
            *acc *= g;
        }
        exp_in_place(k);
        for (o, (bias, terms)) in out.iter_mut().zip(&self.models) {
            let mut sum = *bias;
            for &(u, coef) in terms {
                sum += coef * k[u as usize];
            }
            *o = sum;
        }
    }
}

fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Kernel rows `K(x_i, ·)` over the n training points, least recently used
/// evicted first.
struct KernelCache<'a> {
    x: &'a [f64],
    dims: usize,
    n: usize,
    gamma: f64,
    /// `slots × n` values.
    rows: Vec<f64>,
    /// Which point's row each slot holds.
    slot_point: Vec<Option<usize>>,
    slot_used: Vec<u64>,
    point_slot: Vec<Option<usize>>,
    clock: u64,
}

impl<'a> KernelCache<'a> {
    fn new(x: &'a [f64], dims: usize, gamma: f64, cache_mb: usize) -> Self {
        let n = x.len() / dims;
        let slots = (cache_mb * 1024 * 1024 / (8 * n.max(1))).clamp(2, n.max(2));
        KernelCache {
            x,
            dims,
            n,
            gamma,
            rows: vec![0.0; slots * n],
            slot_point: vec![None; slots],
            slot_used: vec![0; slots],
            point_slot: vec![None; n],
            clock: 0,
        }
    }

    /// The slot holding point `i`'s row, computing it if needed.
    fn load(&mut self, i: usize) -> usize {
        self.clock += 1;
        if let Some(s) = self.point_slot[i] {
            self.slot_used[s] = self.clock;
            return s;
        }
        let s = (0..self.slot_used.len())
            .min_by_key(|&s| self.slot_used[s])
            .unwrap_or(0);
        if let Some(old) = self.slot_point[s] {
            self.point_slot[old] = None;
        }
        let xi = &self.x[i * self.dims..(i + 1) * self.dims];
        let row = &mut self.rows[s * self.n..(s + 1) * self.n];
        for (k, xk) in self.x.chunks_exact(self.dims).enumerate() {
            row[k] = -self.gamma * squared_distance(xi, xk);
        }
        exp_in_place(row);
        self.slot_point[s] = Some(i);
        self.point_slot[i] = Some(s);
        self.slot_used[s] = self.clock;
        s
    }

    fn row(&self, slot: usize) -> &[f64] {
        &self.rows[slot * self.n..(slot + 1) * self.n]
    }
}

/// Fits an ε-SVR to `n` points `x` (row-major, `n × dims`) and targets `y`.
/// Inputs must be finite and non-empty (the affect stage checks them).
pub fn fit(
    x: &[f64],
    dims: usize,
    y: &[f64],
    settings: &SvrSettings,
) -> Result<SvrModel, AffectError> {
    let n = y.len();
    if n == 0 || dims == 0 || x.len() != n * dims {
        return Err(AffectError::EmptyTrainingSet);
    }
    let c = settings.c;
    let mut cache = KernelCache::new(x, dims, settings.gamma, settings.kernel_cache_mb);
    // Variable t < n is α⁺_t (sign +1), t ≥ n is α⁻_{t−n} (sign −1).
    let sign = |t: usize| if t < n { 1.0 } else { -1.0 };
    let mut alpha = vec![0.0f64; 2 * n];
    let mut grad: Vec<f64> = (0..2 * n)
        .map(|t| {
            if t < n {
                settings.epsilon - y[t]
            } else {
                settings.epsilon + y[t - n]
            }
        })
        .collect();
    // K(x, x) = 1 for the RBF kernel, so every diagonal entry of Q is 1.
    let q_diag = 1.0;
    let mut iterations = 0usize;
    loop {
        // WSS2, first index: the maximal violator.
        let mut g_max = f64::NEG_INFINITY;
        let mut i_sel = None;
        for t in 0..2 * n {
            let v = if t < n {
                (alpha[t] < c).then(|| -grad[t])
            } else {
                (alpha[t] > 0.0).then(|| grad[t])
            };
            if let Some(v) = v {
                if v >= g_max {
                    g_max = v;
                    i_sel = Some(t);
                }
            }
        }
        let Some(i) = i_sel else { break };
        let yi = sign(i);
        let si = cache.load(i % n);
        // Second index: the largest second-order decrease.
        let mut g_max2 = f64::NEG_INFINITY;
        let mut j_sel = None;
        let mut obj_diff_min = f64::INFINITY;
        {
            let ki = cache.row(si);
            for t in 0..2 * n {
                let (movable, grad_diff, yt_g) = if t < n {
                    (alpha[t] > 0.0, g_max + grad[t], grad[t])
                } else {
                    (alpha[t] < c, g_max - grad[t], -grad[t])
                };
                if !movable {
                    continue;
                }
                g_max2 = g_max2.max(yt_g);
                if grad_diff > 0.0 {
                    // Q_it · y_i = y_t K(i, t); quad = Q_ii + Q_tt − 2 y_i y_t Q_it.
                    let quad = 2.0 * q_diag - 2.0 * ki[t % n];
                    let quad = if quad > 0.0 { quad } else { TAU };
                    let obj_diff = -(grad_diff * grad_diff) / quad;
                    if obj_diff <= obj_diff_min {
                        obj_diff_min = obj_diff;
                        j_sel = Some(t);
                    }
                }
            }
        }
        let j = match j_sel {
            Some(j) if g_max + g_max2 >= settings.tolerance => j,
            _ => break,
        };
        iterations += 1;
        if iterations > settings.max_iterations {
            return Err(AffectError::NotConverged {
                iterations: settings.max_iterations,
            });
        }
        let yj = sign(j);
        let sj = cache.load(j % n);
        let si = cache.load(i % n);
        let (ki, kj) = (cache.row(si), cache.row(sj));
        let q_ij = yi * yj * ki[j % n];
        let (old_i, old_j) = (alpha[i], alpha[j]);
        // libsvm's two-variable update, clipped to the box.
        if yi != yj {
            let quad = 2.0 * q_diag + 2.0 * q_ij;
            let quad = if quad > 0.0 { quad } else { TAU };
            let delta = (-grad[i] - grad[j]) / quad;
            let diff = alpha[i] - alpha[j];
            alpha[i] += delta;
            alpha[j] += delta;
            if diff > 0.0 {
                if alpha[j] < 0.0 {
                    alpha[j] = 0.0;
                    alpha[i] = diff;
                }
            } else if alpha[i] < 0.0 {
                alpha[i] = 0.0;
                alpha[j] = -diff;
            }
            if diff > 0.0 {
                if alpha[i] > c {
                    alpha[i] = c;
                    alpha[j] = c - diff;
                }
            } else if alpha[j] > c {
                alpha[j] = c;
                alpha[i] = c + diff;
            }
        } else {
            let quad = 2.0 * q_diag - 2.0 * q_ij;
            let quad = if quad > 0.0 { quad } else { TAU };
            let delta = (grad[i] - grad[j]) / quad;
            let sum = alpha[i] + alpha[j];
            alpha[i] -= delta;
            alpha[j] += delta;
            if sum > c {
                if alpha[i] > c {
                    alpha[i] = c;
                    alpha[j] = sum - c;
                }
            } else if alpha[j] < 0.0 {
                alpha[j] = 0.0;
                alpha[i] = sum;
            }
            if sum > c {
                if alpha[j] > c {
                    alpha[j] = c;
                    alpha[i] = sum - c;
                }
            } else if alpha[i] < 0.0 {
                alpha[i] = 0.0;
                alpha[j] = sum;
            }
        }
        // ∇_t += Q_ti Δα_i + Q_tj Δα_j, with Q_ti = y_t y_i K(t, i).
        let wi = yi * (alpha[i] - old_i);
        let wj = yj * (alpha[j] - old_j);
        let (g_plus, g_minus) = grad.split_at_mut(n);
        for k in 0..n {
            let a = wi * ki[k] + wj * kj[k];
            g_plus[k] += a;
            g_minus[k] -= a;
        }
    }
    Ok(solution(x, dims, &alpha, &grad, c, settings.gamma))
}

/// The support vectors, coefficients and bias of a solved dual.
fn solution(x: &[f64], dims: usize, alpha: &[f64], grad: &[f64], c: f64, gamma: f64) -> SvrModel {
    let n = alpha.len() / 2;
    // libsvm's calculate_rho over y_t ∇_t.
    let (mut ub, mut lb) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut free, mut sum_free) = (0usize, 0.0);
    for t in 0..2 * n {
        let positive = t < n;
        let yg = if positive { grad[t] } else { -grad[t] };
        if alpha[t] >= c {
            if positive {
                lb = lb.max(yg);
            } else {
                ub = ub.min(yg);
            }
        } else if alpha[t] <= 0.0 {
            if positive {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else {
            free += 1;
            sum_free += yg;
        }
    }
    let rho = if free > 0 {
        sum_free / free as f64
    } else {
        (ub + lb) / 2.0
    };
    let mut support_vectors = Vec::new();
    let mut dual_coef = Vec::new();
    for k in 0..n {
        let coef = alpha[k] - alpha[k + n];
        if coef != 0.0 {
            support_vectors.extend_from_slice(&x[k * dims..(k + 1) * dims]);
            dual_coef.push(coef);
        }
    }
    SvrModel {
        dims,
        gamma,
        bias: -rho,
        support_vectors,
        dual_coef,
    }
}

/// [`SvrSet::predict`], compiled for AVX2 as well and chosen when the
/// CPU has it (see the crate doc: the same results bit for bit).
#[multiversion(targets("x86_64+avx2"))]
fn predict_set(s: &SvrSet, x: &[f64], kernel: &mut [f64], out: &mut [f64]) {
    s.predict_inline(x, kernel, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(gamma: f64) -> SvrSettings {
        SvrSettings {
            c: 10.0,
            epsilon: 0.1,
            gamma,
            tolerance: 1e-6,
            kernel_cache_mb: 1,
            max_iterations: 1_000_000,
        }
    }

    /// sin on [0, 2π], 200 points.
    fn sine() -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..200)
            .map(|i| i as f64 * 2.0 * std::f64::consts::PI / 199.0)
            .collect();
        let y = x.iter().map(|v| v.sin()).collect();
        (x, y)
    }

    #[test]
    fn sine_is_fit_within_the_tube() {
        let (x, y) = sine();
        let model = fit(&x, 1, &y, &settings(1.0)).unwrap();
        let worst = x
            .iter()
            .zip(&y)
            .map(|(&xi, &yi)| (model.predict(&[xi]) - yi).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 0.1 + 1e-3, "worst residual {worst}");
        // A smooth function inside a 0.1 tube needs few support vectors.
        assert!(
            model.support_vector_count() < 40,
            "{}",
            model.support_vector_count()
        );
        // Between the training points too.
        for i in 0..100 {
            let t = 0.05 + i as f64 * 0.062;
            assert!(
                (model.predict(&[t]) - t.sin()).abs() <= 0.1 + 5e-3,
                "at {t}"
            );
        }
    }

    #[test]
    fn kkt_conditions_hold_at_the_solution() {
        // Noisy targets so that some coefficients reach the bound C.
        let mut rng = crate::rng::SeededRng::new(3);
        let (x, y): (Vec<f64>, Vec<f64>) = (0..300)
            .map(|i| {
                let t = i as f64 / 30.0;
                (t, t.sin() + 0.5 * rng.normal())
            })
            .unzip();
        let s = SvrSettings {
            c: 1.0,
            ..settings(2.0)
        };
        let model = fit(&x, 1, &y, &s).unwrap();
        let sv: Vec<f64> = model.support_vectors.clone();
        let mut at_bound = 0;
        let mut free = 0;
        for (&xs, &coef) in sv.iter().zip(&model.dual_coef) {
            assert!(coef.abs() <= s.c + 1e-12, "|coef| {coef} > C");
            let k = x.iter().position(|&v| v == xs).unwrap();
            let r = y[k] - model.predict(&[xs]);
            if coef.abs() < s.c - 1e-9 {
                // Free: on the tube's edge, on the side of its sign.
                free += 1;
                assert!((r.abs() - s.epsilon).abs() < 1e-4, "free SV residual {r}");
                assert!(r * coef > 0.0);
            } else {
                // At the bound: on or outside the tube.
                at_bound += 1;
                assert!(r.abs() >= s.epsilon - 1e-4, "bounded SV residual {r}");
            }
        }
        assert!(free > 0 && at_bound > 0, "free {free}, at bound {at_bound}");
        // Points that are not support vectors lie inside the tube.
        for (&xi, &yi) in x.iter().zip(&y) {
            if !sv.contains(&xi) {
                assert!((yi - model.predict(&[xi])).abs() <= s.epsilon + 1e-4);
            }
        }
        // The equality constraint Σ (α⁺ − α⁻) = 0.
        assert!(model.dual_coef.iter().sum::<f64>().abs() < 1e-9);
    }

    #[test]
    fn training_is_deterministic_and_the_cache_size_does_not_matter() {
        let (x, y) = sine();
        let a = fit(&x, 1, &y, &settings(1.0)).unwrap();
        let b = fit(&x, 1, &y, &settings(1.0)).unwrap();
        let c = fit(
            &x,
            1,
            &y,
            &SvrSettings {
                kernel_cache_mb: 50,
                ..settings(1.0)
            },
        )
        .unwrap();
        assert_eq!(a, b);
        assert_eq!(a, c);
    }

    #[test]
    fn a_set_predicts_bit_for_bit_what_each_model_predicts() {
        // Three models on the same frames (shared support vectors) and a
        // fourth with another γ, which must not share kernel values.
        let mut rng = crate::rng::SeededRng::new(8);
        let x: Vec<f64> = (0..3 * 150).map(|_| rng.normal()).collect();
        let targets: Vec<Vec<f64>> = (0..3)
            .map(|a| {
                // Noisy, so that most frames are support vectors of each.
                x.chunks_exact(3)
                    .map(|p| (p[a] * 2.0).sin() + 0.5 * rng.normal())
                    .collect()
            })
            .collect();
        let mut models: Vec<SvrModel> = targets
            .iter()
            .map(|y| fit(&x, 3, y, &settings(0.5)).unwrap())
            .collect();
        models.push(fit(&x, 3, &targets[0], &settings(2.0)).unwrap());
        let refs: Vec<&SvrModel> = models.iter().collect();
        let set = SvrSet::new(&refs);
        let mut kernel = vec![0.0; set.distinct_support_vectors()];
        let per_model: usize = models.iter().map(|m| m.support_vector_count()).sum();
        let first_three: usize = models[..3].iter().map(|m| m.support_vector_count()).sum();
        let distinct = set.distinct_support_vectors();
        // At most 150 frames are shared among the first three; the fourth
        // shares none.
        assert!(
            distinct <= 150 + models[3].support_vector_count(),
            "{distinct}"
        );
        assert!(
            distinct < per_model - first_three / 2,
            "{distinct} of {per_model}"
        );
        let mut out = [0.0; 4];
        for probe in x
            .chunks_exact(3)
            .take(40)
            .chain([[9.0, -9.0, 0.5].as_slice()])
        {
            set.predict(probe, &mut kernel, &mut out);
            for (m, o) in models.iter().zip(out) {
                assert_eq!(m.predict(probe).to_bits(), o.to_bits());
            }
        }
    }

    #[test]
    fn validate_catches_bad_models() {
        let (x, y) = sine();
        let good = fit(&x, 1, &y, &settings(1.0)).unwrap();
        assert!(good.validate("m").is_ok());
        let mut m = good.clone();
        m.dual_coef.pop();
        assert!(matches!(
            m.validate("m"),
            Err(AffectError::InvalidModel { .. })
        ));
        let mut m = good.clone();
        m.support_vectors[0] = f64::NAN;
        assert!(m.validate("m").is_err());
        let mut m = good;
        m.gamma = 0.0;
        assert!(m.validate("m").is_err());
        assert_eq!(
            fit(&[], 1, &[], &settings(1.0)),
            Err(AffectError::EmptyTrainingSet)
        );
    }
}
