//! A small k-means (Lloyd iterations, k-means++ seeding, best of several
//! restarts), shared by the training side (`cluster`: the initial grouping of
//! segment summaries) and the core (`hsmm::gmm`: the initialisation of the
//! emission mixtures).
//!
//! Written here rather than taken from linfa-clustering because its current
//! release (0.8) is built on ndarray 0.16 while gestus uses ndarray 0.17, and
//! the two array types do not interoperate; the algorithm is thirty lines.

use ndarray::{Array2, ArrayView1, ArrayView2};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

fn squared_distance(a: ArrayView1<'_, f64>, b: ArrayView1<'_, f64>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Index of the nearest centre (first on ties) and its squared distance.
fn nearest(point: ArrayView1<'_, f64>, centres: &Array2<f64>) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (c, centre) in centres.rows().into_iter().enumerate() {
        let distance = squared_distance(point, centre);
        if distance < best.1 {
            best = (c, distance);
        }
    }
    best
}

/// k-means++ seeding: each next centre is drawn with probability
/// proportional to its squared distance from the nearest chosen centre.
fn seed_centres(data: ArrayView2<'_, f64>, k: usize, rng: &mut ChaCha8Rng) -> Array2<f64> {
    let n = data.nrows();
    let mut centres = Array2::zeros((k, data.ncols()));
    centres.row_mut(0).assign(&data.row(rng.random_range(0..n)));
    let mut distances: Vec<f64> = data
        .rows()
        .into_iter()
        .map(|p| squared_distance(p, centres.row(0)))
        .collect();
    for c in 1..k {
        let total: f64 = distances.iter().sum();
        let chosen = if total > 0.0 {
            let mut target = rng.random::<f64>() * total;
            let mut chosen = n - 1;
            for (i, &d) in distances.iter().enumerate() {
                if target < d {
                    chosen = i;
                    break;
                }
                target -= d;
            }
            chosen
        } else {
            rng.random_range(0..n)
        };
        centres.row_mut(c).assign(&data.row(chosen));
        for (distance, p) in distances.iter_mut().zip(data.rows()) {
            *distance = distance.min(squared_distance(p, centres.row(c)));
        }
    }
    centres
}

/// One Lloyd run from k-means++ seeds: labels and inertia.
fn lloyd(
    data: ArrayView2<'_, f64>,
    k: usize,
    max_iterations: usize,
    rng: &mut ChaCha8Rng,
) -> (Vec<usize>, f64) {
    let n = data.nrows();
    let mut centres = seed_centres(data, k, rng);
    let mut labels = vec![usize::MAX; n];
    let mut distances = vec![0.0; n];
    for _ in 0..max_iterations {
        let mut changed = false;
        for (i, p) in data.rows().into_iter().enumerate() {
            let (c, d) = nearest(p, &centres);
            changed |= labels[i] != c;
            labels[i] = c;
            distances[i] = d;
        }
        let mut counts = vec![0usize; k];
        for &c in &labels {
            counts[c] += 1;
        }
        // An empty cluster takes the point farthest from its centre (taken
        // from a cluster of at least two, so none is emptied in turn).
        for c in 0..k {
            if counts[c] == 0 {
                let far = (0..n)
                    .filter(|&i| counts[labels[i]] > 1)
                    .max_by(|&a, &b| distances[a].total_cmp(&distances[b]).then(b.cmp(&a)));
                if let Some(i) = far {
                    counts[labels[i]] -= 1;
                    counts[c] = 1;
                    labels[i] = c;
                    distances[i] = 0.0;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
        centres.fill(0.0);
        for (p, &c) in data.rows().into_iter().zip(&labels) {
            let mut centre = centres.row_mut(c);
            centre += &p;
        }
        for (mut centre, &count) in centres.rows_mut().into_iter().zip(&counts) {
            if count > 0 {
                centre /= count as f64;
            }
        }
    }
    let inertia = data
        .rows()
        .into_iter()
        .zip(&labels)
        .map(|(p, &c)| squared_distance(p, centres.row(c)))
        .sum();
    (labels, inertia)
}

/// Clusters the rows of `data` (n ≥ k ≥ 1) into `k` non-empty groups; the
/// labels of the restart with the lowest inertia.
pub fn kmeans(
    data: ArrayView2<'_, f64>,
    k: usize,
    restarts: usize,
    max_iterations: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<usize> {
    let mut best: Option<(Vec<usize>, f64)> = None;
    for _ in 0..restarts {
        let (labels, inertia) = lloyd(data, k, max_iterations, rng);
        if best.as_ref().is_none_or(|(_, b)| inertia < *b) {
            best = Some((labels, inertia));
        }
    }
    best.map(|(labels, _)| labels).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;
    use rand::SeedableRng;

    #[test]
    fn separates_two_obvious_groups() {
        let data = array![
            [0.0, 0.0],
            [0.1, 0.0],
            [0.0, 0.1],
            [10.0, 10.0],
            [10.1, 10.0]
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let labels = kmeans(data.view(), 2, 3, 50, &mut rng);
        assert_eq!(labels[0], labels[1]);
        assert_eq!(labels[0], labels[2]);
        assert_eq!(labels[3], labels[4]);
        assert_ne!(labels[0], labels[3]);
    }

    #[test]
    fn every_cluster_is_used_even_with_duplicates() {
        let data = array![[1.0], [1.0], [1.0], [1.0]];
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut labels = kmeans(data.view(), 3, 2, 20, &mut rng);
        labels.sort_unstable();
        labels.dedup();
        assert_eq!(labels, vec![0, 1, 2]);
    }
}
