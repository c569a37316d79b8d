//! Offline Viterbi decoding of a whole sequence, eq. (2): the best
//! segmentation into (class, start, duration) with the last segment
//! right-censored (see the parent module). O(T·(M² + M·D)) time, O(T·M)
//! memory for the backpointers. Delay: the whole sequence.

use std::sync::Arc;

use ndarray::ArrayView2;

use super::error::DecodeError;
use super::lattice::{trace_back, Lattice};
use super::tables::LatticeTables;
use crate::hsmm::semi_markov::Hsmm;

/// One decoded gesture segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    pub class: usize,
    pub start_frame: usize,
    pub duration_frames: usize,
}

/// The best path: its segments in order, the class of every frame and its
/// log score (log Π + Σ log A + Σ log d, the last segment with log S, plus
/// the emissions).
#[derive(Clone, Debug, PartialEq)]
pub struct ViterbiPath {
    pub segments: Vec<Segment>,
    pub labels: Vec<usize>,
    pub log_score: f64,
}

/// Decodes `log_emissions` (T × M, `[t, i]` = log b_i(f_t)). T = 0 gives an
/// empty path of score 0.
pub fn viterbi(
    hsmm: &Hsmm,
    log_emissions: ArrayView2<'_, f64>,
) -> Result<ViterbiPath, DecodeError> {
    let (frames, m) = log_emissions.dim();
    if m != hsmm.states() {
        return Err(DecodeError::WrongLength {
            frame: 0,
            got: m,
            want: hsmm.states(),
        });
    }
    if frames == 0 {
        return Ok(ViterbiPath {
            segments: Vec::new(),
            labels: Vec::new(),
            log_score: 0.0,
        });
    }
    let mut lattice = Lattice::new(Arc::new(LatticeTables::new(hsmm)));
    let mut duration_back = vec![0u32; frames * m];
    let mut entry_from = vec![0u32; frames * m];
    let mut row = vec![0.0; m];
    for t in 0..frames {
        let view = log_emissions.row(t);
        let scores = match view.as_slice() {
            Some(s) => s,
            None => {
                row.iter_mut().zip(view).for_each(|(r, &v)| *r = v);
                &row
            }
        };
        lattice
            .step(
                scores,
                t + 1 == frames,
                &mut duration_back[t * m..(t + 1) * m],
                &mut entry_from[t * m..(t + 1) * m],
            )
            .map_err(|e| match e {
                DecodeError::ImpossibleFrame { .. } => DecodeError::NoPath,
                other => other,
            })?;
    }
    let open = lattice.open().ok_or(DecodeError::NoPath)?;
    let mut segments = Vec::new();
    trace_back(
        open,
        frames - 1,
        0,
        |s| {
            (
                &duration_back[s * m..(s + 1) * m],
                &entry_from[s * m..(s + 1) * m],
            )
        },
        |class, start_frame, duration_frames| {
            segments.push(Segment {
                class,
                start_frame,
                duration_frames,
            })
        },
    );
    segments.reverse();
    let mut labels = Vec::with_capacity(frames);
    for s in &segments {
        labels.extend(std::iter::repeat_n(s.class, s.duration_frames));
    }
    Ok(ViterbiPath {
        segments,
        labels,
        log_score: open.log_score,
    })
}
