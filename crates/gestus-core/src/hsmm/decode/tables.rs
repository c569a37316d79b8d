//! The model's side of the lattice of eq. (2): Π, A, log d and log S laid
//! out by window row and slot tile, with each tile's largest log d and log S
//! precomputed for the tile skipping of `lattice`.

use crate::hsmm::semi_markov::Hsmm;

/// Entry points per slot tile: one cache line of f64.
pub(super) const TILE_SLOTS: usize = 8;

/// The model's side of the recursion, laid out for it: read-only, so one
/// copy serves every stream of a model ([`super::fixed_lag::DecoderTables`]).
///
/// Window row `r` (0 ..D) is the entry point `D − r` frames back, so
/// duration τ = D − r; the tables are indexed by window row.
#[derive(Debug)]
pub(super) struct LatticeTables {
    pub(super) states: usize,
    pub(super) max_duration_frames: usize,
    pub(super) log_initial: Vec<f64>,
    /// log a_ji at `[j·M + i]`.
    pub(super) log_transition: Vec<f64>,
    /// log d_i(D − r) at `[i·(D + TILE_SLOTS) + r]`, −∞ past row D − 1 (a
    /// short last tile's unused slots read it).
    pub(super) log_duration: Vec<f64>,
    /// log S_i(D − r), laid out like `log_duration`.
    pub(super) log_survival: Vec<f64>,
    /// `[r·M + i]`: the max of `log_duration` over rows `r .. r +
    /// TILE_SLOTS` of state `i` (fewer at the end).
    pub(super) log_duration_max: Vec<f64>,
    /// The same for `log_survival`.
    pub(super) log_survival_max: Vec<f64>,
    /// The larger of the two: one test finds every tile that may reach
    /// either maximum.
    pub(super) log_either_max: Vec<f64>,
}

impl LatticeTables {
    pub fn new(hsmm: &Hsmm) -> Self {
        let m = hsmm.states();
        let d = hsmm.max_duration_frames();
        let by_state = |table: ndarray::ArrayView2<'_, f64>| -> Vec<f64> {
            (0..m)
                .flat_map(|i| {
                    (0..d + TILE_SLOTS).map(move |r| {
                        if r < d {
                            table[[i, d - r - 1]]
                        } else {
                            f64::NEG_INFINITY
                        }
                    })
                })
                .collect()
        };
        let tile_max = |by_state: &[f64]| -> Vec<f64> {
            (0..d)
                .flat_map(|r| {
                    (0..m).map(move |i| {
                        by_state[i * (d + TILE_SLOTS) + r
                            ..i * (d + TILE_SLOTS) + (r + TILE_SLOTS).min(d)]
                            .iter()
                            .copied()
                            .fold(f64::NEG_INFINITY, f64::max)
                    })
                })
                .collect()
        };
        let log_duration = by_state(hsmm.log_duration());
        let log_survival = by_state(hsmm.log_survival());
        let (log_duration_max, log_survival_max) =
            (tile_max(&log_duration), tile_max(&log_survival));
        LatticeTables {
            states: m,
            max_duration_frames: d,
            log_initial: hsmm.log_initial().to_vec(),
            log_transition: hsmm.log_transition().iter().copied().collect(),
            log_either_max: log_duration_max
                .iter()
                .zip(&log_survival_max)
                .map(|(&d, &s)| d.max(s))
                .collect(),
            log_duration_max,
            log_survival_max,
            log_duration,
            log_survival,
        }
    }

    /// State `i`'s `log_duration` (or `log_survival`) from window row `r`.
    #[inline(always)]
    pub(super) fn from_row(table: &[f64], d: usize, i: usize, r: usize) -> &[f64] {
        &table[i * (d + TILE_SLOTS) + r..(i + 1) * (d + TILE_SLOTS)]
    }
}
