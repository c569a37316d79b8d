//! The whole animation of a decoded sequence, offline (paper §3.3, §4.4):
//! unit selection by exact DP over all segments (eq. 17), each unit
//! played by slerp at near its own speed over its segment
//! ([`super::resample::play_phase`]) and, when it plays out with
//! [`CHAIN_MIN_FRAMES`] of its segment left, followed by [`select_next`]'s
//! unit of the same class for the rest (the streaming animator's rule, so
//! the two agree), boundaries smoothed by the
//! causal exponential blend, silent frames settled to the rest pose. Delay:
//! the whole sequence (the selection needs every label).
//!
//! Input: the decoder's segments (they must tile frames 0..T in order), the
//! input's [A, V, D] per frame (T of them; averaged over each segment for
//! `R_a`) and a per-frame speech-active flag (T of them). A silent frame
//! sends the rest pose (blended in and out with [`BlendWindow::REST`]); its
//! segment's unit keeps its timing, so speech that resumes inside a segment
//! picks the unit up where it would have been.

use super::error::AnimationError;
use super::pool::UnitPool;
use super::pose::{identity_pose, Pose};
use super::resample::{play_phase, sample_into, CHAIN_MIN_FRAMES};
use super::select::{select_next, select_units, LabelTarget, Selection};
use super::smooth::{BlendWindow, Blender};
use crate::hsmm::decode::Segment;

/// The result of [`animate_offline`].
#[derive(Clone, Debug)]
pub struct OfflineAnimation {
    /// The unit chosen per segment and the DP's total distortion.
    pub selection: Selection,
    /// One pose per frame.
    pub poses: Vec<Pose>,
    /// The decoded class per frame.
    pub classes: Vec<usize>,
}

/// Animates decoded `segments`; see the module doc.
pub fn animate_offline(
    pool: &UnitPool,
    segments: &[Segment],
    affect: &[[f32; 3]],
    speech_active: &[bool],
) -> Result<OfflineAnimation, AnimationError> {
    let mut frames = 0;
    for (index, s) in segments.iter().enumerate() {
        if s.start_frame != frames || s.duration_frames == 0 {
            return Err(AnimationError::BadSegments {
                index,
                start_frame: s.start_frame,
                expected: frames,
            });
        }
        frames += s.duration_frames;
    }
    for (what, got) in [
        ("affect", affect.len()),
        ("speech_active", speech_active.len()),
    ] {
        if got != frames {
            return Err(AnimationError::FrameCount {
                what,
                got,
                want: frames,
            });
        }
    }
    if affect.iter().flatten().any(|a| !a.is_finite()) {
        return Err(AnimationError::NotFinite { what: "affect" });
    }
    let labels: Vec<LabelTarget> = segments
        .iter()
        .map(|s| {
            let window = &affect[s.start_frame..s.start_frame + s.duration_frames];
            let mut mean = [0.0; 3];
            for a in window {
                for (m, x) in mean.iter_mut().zip(a) {
                    *m += f64::from(*x) / window.len() as f64;
                }
            }
            LabelTarget {
                class: s.class,
                duration_frames: s.duration_frames,
                affect: mean,
            }
        })
        .collect();
    let selection = select_units(pool, &labels);
    let mut blender = Blender::new(pool.bones(), pool.rest_pose());
    let mut poses = Vec::with_capacity(frames);
    let mut classes = Vec::with_capacity(frames);
    let mut source = identity_pose();
    let mut was_active = false;
    for ((s, &first), label) in segments.iter().zip(&selection.units).zip(&labels) {
        // The unit playing and the segment frame it started at.
        let (mut unit, mut start) = (first, 0);
        let mut phase = 0.0;
        for k in 0..s.duration_frames {
            let left = s.duration_frames - k;
            let chained = k > 0
                && phase >= (pool.duration_frames(unit) - 1) as f64
                && left >= CHAIN_MIN_FRAMES;
            if chained {
                let target = LabelTarget {
                    duration_frames: left,
                    ..*label
                };
                unit = select_next(pool, Some(unit), &target).0;
                start = k;
            }
            phase = play_phase(
                k - start,
                s.duration_frames - start,
                pool.duration_frames(unit),
            );
            let active = speech_active[s.start_frame + k];
            let boundary = if active != was_active {
                Some(BlendWindow::REST)
            } else if active && (k == 0 || chained) {
                Some(BlendWindow::BOUNDARY)
            } else {
                None
            };
            if active {
                sample_into(pool, unit, phase, &mut source);
            } else {
                source = *pool.rest_pose();
            }
            poses.push(*blender.push(&source, boundary));
            classes.push(s.class);
            was_active = active;
        }
    }
    Ok(OfflineAnimation {
        selection,
        poses,
        classes,
    })
}
