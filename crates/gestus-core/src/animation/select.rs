//! Unit selection (paper §3.3, §4.4, eq. 16–17): one pool unit per decoded
//! gesture label, minimising the accumulated joint distortion
//! `Σ_l R = Σ_l R_ω + R_τ + R_a`.
//!
//! The three distortions of candidate n for label l, raw:
//! - `R_ω`: the transition from the previous label's unit j to n — per arm
//!   bone the geodesic angle (radians) between j's end pose and n's start
//!   pose, squared, averaged over bones (the paper's "mean squared difference
//!   between the joint angles at the transition"; the geodesic angle is the
//!   joint-angle difference that does not depend on an Euler order). 0 for
//!   the first label, which has no previous unit.
//! - `R_τ`: `|duration(n) − τ̂_l|`, frames.
//! - `R_a`: the mean over A, V, D of the squared difference between n's
//!   annotated mean affect and the input's affect averaged over label l's
//!   frames.
//!
//! **Min–max normalisation** (each term mapped to [0, 1], 0 where the set
//! has a single value): `R_τ` and `R_a` over label l's candidate set;
//! `R_ω` over all candidate *pairs* (j, n) of labels l − 1 and l. The bounds
//! depend on the labels only, never on the choice, so the DP below is exact.
//!
//! Offline ([`select_units`]): eq. (17) by dynamic programming with
//! back-pointers, O(Σ_l K_{l−1}·K_l) time for K_l candidates of label l (at
//! most the pool's cap per class). Ties go to the lower candidate position.
//! Streaming ([`select_next`]): eq. (17)'s step with the previous unit fixed —
//! the same terms and the same normalisation, minimised over n alone. No
//! allocation.
//!
//! Written by hand (this project's own). Delay: offline, the whole sequence;
//! streaming, 0 frames.

use super::pool::UnitPool;
use super::pose::geodesic_rad;

/// What label l asks of its unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelTarget {
    /// The decoded class ℓ̂_l (an unknown class falls back as
    /// [`UnitPool::resolve_class`] says).
    pub class: usize,
    /// The decoded (or predicted) duration τ̂_l, frames.
    pub duration_frames: usize,
    /// The input's [A, V, D] averaged over the label's frames.
    pub affect: [f64; 3],
}

/// The units chosen offline and their accumulated distortion.
#[derive(Clone, Debug, PartialEq)]
pub struct Selection {
    /// One pool unit per label.
    pub units: Vec<usize>,
    /// `Σ_l R` of that choice (eq. 17's minimum).
    pub total_cost: f64,
}

/// Raw `R_ω`: mean over bones of the squared geodesic angle (rad²) from
/// `prev`'s end pose to `next`'s start pose.
pub fn transition_cost(pool: &UnitPool, prev: usize, next: usize) -> f64 {
    let (a, b) = (pool.end_pose(prev), pool.start_pose(next));
    a.iter()
        .zip(b)
        .map(|(x, y)| geodesic_rad(x, y).powi(2))
        .sum::<f64>()
        / pool.bones() as f64
}

/// Raw `R_τ`, frames.
pub fn duration_cost(pool: &UnitPool, unit: usize, duration_frames: usize) -> f64 {
    pool.duration_frames(unit).abs_diff(duration_frames) as f64
}

/// Raw `R_a`: mean squared A/V/D difference.
pub fn affect_cost(pool: &UnitPool, unit: usize, affect: &[f64; 3]) -> f64 {
    let m = pool.mean_affect(unit);
    m.iter()
        .zip(affect)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        / 3.0
}

/// Min–max bounds of a set of raw values.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    min: f64,
    max: f64,
}

impl Bounds {
    fn of(values: impl Iterator<Item = f64>) -> Self {
        values.fold(
            Bounds {
                min: f64::INFINITY,
                max: f64::NEG_INFINITY,
            },
            |b, v| Bounds {
                min: b.min.min(v),
                max: b.max.max(v),
            },
        )
    }

    /// `v` mapped to [0, 1]; 0 when all values are (nearly) equal.
    fn normalise(self, v: f64) -> f64 {
        let span = self.max - self.min;
        if span > 1e-12 {
            (v - self.min) / span
        } else {
            0.0
        }
    }
}

/// The normalised `R_τ + R_a` of every candidate of `target`, in candidate
/// order, written through `out`.
fn unary_costs(pool: &UnitPool, target: &LabelTarget, mut out: impl FnMut(usize, f64)) {
    let cands = pool.candidates(target.class);
    let dur = Bounds::of(
        cands
            .iter()
            .map(|&n| duration_cost(pool, n, target.duration_frames)),
    );
    let aff = Bounds::of(cands.iter().map(|&n| affect_cost(pool, n, &target.affect)));
    for (i, &n) in cands.iter().enumerate() {
        out(
            i,
            dur.normalise(duration_cost(pool, n, target.duration_frames))
                + aff.normalise(affect_cost(pool, n, &target.affect)),
        );
    }
}

/// Bounds of raw `R_ω` over all candidate pairs of two consecutive labels'
/// classes (computed once per class pair and kept in the pool).
fn transition_bounds(pool: &UnitPool, prev_class: usize, next_class: usize) -> Bounds {
    let (min, max) = pool.transition_bounds(prev_class, next_class, || {
        let (prev, next) = (pool.candidates(prev_class), pool.candidates(next_class));
        let b = Bounds::of(
            prev.iter()
                .flat_map(|&j| next.iter().map(move |&n| transition_cost(pool, j, n))),
        );
        (b.min, b.max)
    });
    Bounds { min, max }
}

/// Computes every class pair's transition bounds now instead of at the
/// first unit boundary that needs them: a server does this once at start,
/// so its first sessions do not pay for it (at M = 40 and 64 candidates a
/// class, 1 600 pairs of up to 4 096 geodesic distances, CPU that would
/// otherwise land on the first sessions' frames).
pub fn fill_transition_bounds(pool: &UnitPool) {
    for prev in 0..pool.classes() {
        for next in 0..pool.classes() {
            transition_bounds(pool, prev, next);
        }
    }
}

/// Eq. (17) over the whole label sequence: the exact minimum of `Σ_l R`.
/// An empty sequence selects nothing at cost 0.
pub fn select_units(pool: &UnitPool, labels: &[LabelTarget]) -> Selection {
    let Some(first) = labels.first() else {
        return Selection {
            units: Vec::new(),
            total_cost: 0.0,
        };
    };
    let mut phi = vec![0.0; pool.candidates(first.class).len()];
    unary_costs(pool, first, |i, r| phi[i] = r);
    // back[l][i]: the position among label l − 1's candidates before
    // candidate i of label l.
    let mut back: Vec<Vec<usize>> = Vec::with_capacity(labels.len());
    back.push(Vec::new());
    let mut unary = Vec::new();
    for pair in labels.windows(2) {
        let (prev, next) = (
            pool.candidates(pair[0].class),
            pool.candidates(pair[1].class),
        );
        let omega = transition_bounds(pool, pair[0].class, pair[1].class);
        unary.clear();
        unary.resize(next.len(), 0.0);
        unary_costs(pool, &pair[1], |i, r| unary[i] = r);
        let mut new_phi = Vec::with_capacity(next.len());
        let mut pointers = Vec::with_capacity(next.len());
        for (i, &n) in next.iter().enumerate() {
            let (mut best, mut arg) = (f64::INFINITY, 0);
            for (k, &j) in prev.iter().enumerate() {
                let v = phi[k] + omega.normalise(transition_cost(pool, j, n));
                if v < best {
                    (best, arg) = (v, k);
                }
            }
            new_phi.push(best + unary[i]);
            pointers.push(arg);
        }
        phi = new_phi;
        back.push(pointers);
    }
    let (mut pos, total_cost) =
        phi.iter()
            .enumerate()
            .fold((0, f64::INFINITY), |(a, best), (i, &v)| {
                if v < best {
                    (i, v)
                } else {
                    (a, best)
                }
            });
    let mut units = vec![0; labels.len()];
    for l in (0..labels.len()).rev() {
        units[l] = pool.candidates(labels[l].class)[pos];
        if l > 0 {
            pos = back[l][pos];
        }
    }
    Selection { units, total_cost }
}

/// The accumulated distortion `Σ_l R` of a given choice of units (one per
/// label, each among its label's candidates), with the normalisation above.
pub fn sequence_cost(pool: &UnitPool, labels: &[LabelTarget], units: &[usize]) -> f64 {
    let mut total = 0.0;
    for (l, (target, &unit)) in labels.iter().zip(units).enumerate() {
        let cands = pool.candidates(target.class);
        let pos = cands.iter().position(|&n| n == unit);
        unary_costs(pool, target, |i, r| {
            if Some(i) == pos {
                total += r;
            }
        });
        if l > 0 {
            total += transition_bounds(pool, labels[l - 1].class, target.class)
                .normalise(transition_cost(pool, units[l - 1], unit));
        }
    }
    total
}

/// Eq. (17)'s step for streaming: the unit for `target` that minimises `R`
/// given the previous label's unit `prev` (None at the start), with the
/// normalisation of the offline DP; returns it and its `R`. No allocation.
pub fn select_next(pool: &UnitPool, prev: Option<usize>, target: &LabelTarget) -> (usize, f64) {
    let next = pool.candidates(target.class);
    let omega = prev.map(|j| (j, transition_bounds(pool, pool.class_of(j), target.class)));
    let (mut best, mut arg) = (f64::INFINITY, next[0]);
    unary_costs(pool, target, |i, r| {
        let n = next[i];
        let v = r + omega.map_or(0.0, |(j, b)| b.normalise(transition_cost(pool, j, n)));
        if v < best {
            (best, arg) = (v, n);
        }
    });
    (arg, best)
}
