//! Checks and statistics of the input feature sessions, taken once before
//! any fitting starts.

use ndarray::{Array1, ArrayView2};

use super::error::ClusterError;
use super::model::GlobalStats;

/// Checks one session against the expected column count and minimum length.
pub(super) fn validate_session(
    session: usize,
    features: ArrayView2<'_, f32>,
    dims: usize,
    min_segment_frames: usize,
) -> Result<(), ClusterError> {
    if features.ncols() != dims {
        return Err(ClusterError::DimensionMismatch {
            session,
            expected: dims,
            found: features.ncols(),
        });
    }
    if features.nrows() < min_segment_frames {
        return Err(ClusterError::SessionTooShort {
            session,
            frames: features.nrows(),
            min_segment_frames,
        });
    }
    for (frame, row) in features.rows().into_iter().enumerate() {
        if let Some(column) = row.iter().position(|x| !x.is_finite()) {
            return Err(ClusterError::NonFinite {
                session,
                frame,
                column,
            });
        }
    }
    Ok(())
}

/// Per-column mean and population variance over every frame of every session.
pub(super) fn global_stats(sessions: &[ArrayView2<'_, f32>], dims: usize) -> GlobalStats {
    let mut sum = Array1::<f64>::zeros(dims);
    let mut square = Array1::<f64>::zeros(dims);
    let mut n = 0usize;
    for features in sessions {
        for row in features.rows() {
            for (d, &x) in row.iter().enumerate() {
                let x = f64::from(x);
                sum[d] += x;
                square[d] += x * x;
            }
        }
        n += features.nrows();
    }
    let mean = sum / n as f64;
    let variance = (square / n as f64 - &mean * &mean).mapv(|v| v.max(0.0));
    GlobalStats { mean, variance }
}
