//! The training frames of the emissions: every frame of every gesture
//! segment, gathered by class.

use ndarray::{Array2, ArrayView2};

use super::error::EmissionError;
use crate::hsmm::{Structure, AFFECT_DIMS, JOINT_DIMS, PROSODY_DIMS};
use crate::segment::GestureSegment;

/// The training frames of one gesture class: row r of `prosody` and of
/// `affect` is the same frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ClassFrames {
    /// f^p per frame.
    pub prosody: Vec<[f32; PROSODY_DIMS]>,
    /// f^a per frame (annotated or estimated: the trainer's choice).
    pub affect: Vec<[f32; AFFECT_DIMS]>,
}

impl ClassFrames {
    /// Frames of the class.
    pub fn len(&self) -> usize {
        self.prosody.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prosody.is_empty()
    }

    /// The n × d matrix of the features `structure` is trained on.
    pub(super) fn features(&self, structure: Structure) -> Array2<f64> {
        let d = structure.mixture_dims();
        let mut out = Array2::zeros((self.len(), d));
        for ((mut row, p), a) in out
            .rows_mut()
            .into_iter()
            .zip(&self.prosody)
            .zip(&self.affect)
        {
            let mut joint = [0.0; JOINT_DIMS];
            for (x, v) in joint.iter_mut().zip(a.iter().chain(p)) {
                *x = f64::from(*v);
            }
            for (x, v) in row.iter_mut().zip(structure.features(&joint)) {
                *x = *v;
            }
        }
        out
    }
}

/// Gathers, per class `0..classes`, every frame of every segment of that
/// class: its row of the session's `prosody` (T × 6) and `affect` (T × 3 —
/// annotated, or the SVR's estimate to train on what synthesis sees).
pub fn frames_by_class(
    segments: &[GestureSegment],
    prosody: &[ArrayView2<'_, f32>],
    affect: &[ArrayView2<'_, f32>],
    classes: usize,
) -> Result<Vec<ClassFrames>, EmissionError> {
    let bad = |s: String| Err(EmissionError::InvalidFrames(s));
    if prosody.len() != affect.len() {
        return bad(format!(
            "{} prosody sessions but {} affect sessions",
            prosody.len(),
            affect.len()
        ));
    }
    for (s, (p, a)) in prosody.iter().zip(affect).enumerate() {
        if p.ncols() != PROSODY_DIMS || a.ncols() != AFFECT_DIMS {
            return bad(format!(
                "session {s}: prosody is {:?}, affect {:?} (want T × {PROSODY_DIMS}, T × {AFFECT_DIMS})",
                p.dim(),
                a.dim()
            ));
        }
    }
    let mut out = vec![ClassFrames::default(); classes];
    for segment in segments {
        let GestureSegment {
            session,
            start_frame,
            end_frame,
            class,
        } = *segment;
        if class >= classes || session >= prosody.len() {
            return bad(format!(
                "segment {segment:?}: class or session out of range ({classes} classes, {} sessions)",
                prosody.len()
            ));
        }
        let frames = prosody[session].nrows().min(affect[session].nrows());
        if start_frame > end_frame || end_frame > frames {
            return bad(format!(
                "segment {segment:?} runs past the session's {frames} frames"
            ));
        }
        let target = &mut out[class];
        for t in start_frame..end_frame {
            target
                .prosody
                .push(std::array::from_fn(|j| prosody[session][[t, j]]));
            target
                .affect
                .push(std::array::from_fn(|j| affect[session][[t, j]]));
        }
    }
    Ok(out)
}
