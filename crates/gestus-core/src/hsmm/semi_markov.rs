//! The semi-Markov chain of the HSMM, Π, A and D (paper §3.1, eq. 1), in the
//! log domain; the emissions B are in `emission`.

use ndarray::{Array1, Array2, ArrayView1, ArrayView2};

/// Longest gesture segment, frames (D_max = 5 s at 40 fps).
pub const D_MAX_FRAMES: usize = 200;

/// Why an HSMM is not valid.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum HsmmError {
    #[error("HSMM: {0}")]
    Invalid(String),
}

/// Π, A and D of an HSMM, in the log domain. (The model bundle stores
/// probabilities; see `model`.)
#[derive(Clone, Debug, PartialEq)]
pub struct Hsmm {
    /// log Π, length M.
    log_initial: Array1<f64>,
    /// log A, M × M, −∞ on the diagonal.
    log_transition: Array2<f64>,
    /// log d_i(τ), M × D_MAX: column `τ − 1` is duration τ frames.
    log_duration: Array2<f64>,
    /// log S_i(τ) = log P(duration ≥ τ), M × D_MAX: column `τ − 1`.
    log_survival: Array2<f64>,
}

fn log(p: f64) -> f64 {
    if p > 0.0 {
        p.ln()
    } else {
        f64::NEG_INFINITY
    }
}

impl Hsmm {
    /// An HSMM from probabilities: `initial` (M), `transition` (M × M, zero
    /// diagonal, rows summing to 1), `duration` (M × D, rows summing to 1).
    /// Everything is checked (sums within 1e-6, no negative or non-finite
    /// entry, dimensions).
    pub fn new(
        initial: ArrayView1<'_, f64>,
        transition: ArrayView2<'_, f64>,
        duration: ArrayView2<'_, f64>,
    ) -> Result<Self, HsmmError> {
        let m = initial.len();
        let bad = |s: String| Err(HsmmError::Invalid(s));
        if m == 0 {
            return bad("no states".into());
        }
        if transition.dim() != (m, m) {
            return bad(format!("A is {:?}, want {m} × {m}", transition.dim()));
        }
        if duration.nrows() != m || duration.ncols() == 0 {
            return bad(format!("D is {:?}, want {m} rows", duration.dim()));
        }
        let check_pmf = |name: &str, row: ArrayView1<'_, f64>| -> Result<(), HsmmError> {
            if row.iter().any(|&p| !(p.is_finite() && p >= 0.0)) {
                return Err(HsmmError::Invalid(format!(
                    "{name} has a negative or non-finite entry"
                )));
            }
            let sum: f64 = row.sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(HsmmError::Invalid(format!("{name} sums to {sum}, not 1")));
            }
            Ok(())
        };
        check_pmf("Π", initial)?;
        for i in 0..m {
            if m > 1 {
                check_pmf(&format!("row {i} of A"), transition.row(i))?;
            }
            if m > 1 && transition[[i, i]] != 0.0 {
                return bad(format!(
                    "A[{i},{i}] = {} (an HSMM has no self-transitions)",
                    transition[[i, i]]
                ));
            }
            check_pmf(&format!("duration pmf of class {i}"), duration.row(i))?;
        }
        let log_duration = duration.mapv(log);
        let mut log_survival = Array2::zeros(duration.dim());
        for i in 0..m {
            // S(τ) = Σ_{u ≥ τ} d(u), summed from the tail for accuracy.
            let mut tail = 0.0;
            for t in (0..duration.ncols()).rev() {
                tail += duration[[i, t]];
                log_survival[[i, t]] = log(tail.min(1.0));
            }
        }
        Ok(Hsmm {
            log_initial: initial.mapv(log),
            log_transition: if m > 1 {
                transition.mapv(log)
            } else {
                Array2::from_elem((1, 1), f64::NEG_INFINITY)
            },
            log_duration,
            log_survival,
        })
    }

    /// Number of states M.
    pub fn states(&self) -> usize {
        self.log_initial.len()
    }

    /// Longest duration D, frames.
    pub fn max_duration_frames(&self) -> usize {
        self.log_duration.ncols()
    }

    pub fn log_initial(&self) -> ArrayView1<'_, f64> {
        self.log_initial.view()
    }

    /// log a_ij, row `i` = from state `i`.
    pub fn log_transition(&self) -> ArrayView2<'_, f64> {
        self.log_transition.view()
    }

    /// log d_i(τ) at `[i, τ − 1]`.
    pub fn log_duration(&self) -> ArrayView2<'_, f64> {
        self.log_duration.view()
    }

    /// log P(duration_i ≥ τ) at `[i, τ − 1]`.
    pub fn log_survival(&self) -> ArrayView2<'_, f64> {
        self.log_survival.view()
    }
}
