use super::conditional::{conditional_components, ConditionalComponent};
use super::lanes::log_sum_exp;
use super::mixture::push_row_major;
use super::*;
use nalgebra::DMatrix;
use ndarray::Array2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
