//! Streaming unit selection and playback (paper §3.3, §4.4): the unit plays
//! against the predicted duration, and the rest of it is re-timed when the
//! decoder's duration changes. One committed label in, one pose out;
//! no allocation after [`StreamingAnimator::new`]. Delay: 0 frames beyond the
//! decoder's lag.
//!
//! - **A new segment** starts when the committed class differs from the
//!   previous frame's (the HSMM has no self-transitions). Its unit is chosen
//!   at once by [`select_next`]: eq. (17)'s step with the previous unit fixed,
//!   against the predicted duration `1 + remaining_frames` and the current
//!   frame's affect (the future part of the segment's affect is not known
//!   yet; the affect estimator is already smoothed over seconds).
//! - **Re-timing.** The unit's playback position (phase, source frames)
//!   advances each frame by the rest of the unit over the frames predicted to
//!   remain, `Δphase = (n − 1 − phase)/(remaining_frames + 1)`, kept within
//!   [`MIN_PLAYBACK_RATE`]–[`MAX_PLAYBACK_RATE`] (0.8–1.25× the recorded
//!   speed, [`super::resample`] says why), so a change of prediction changes
//!   the playback speed from the current phase on and never the pose already
//!   reached: no jump. With an exact prediction this is the offline
//!   animator's [`super::resample::play_phase`]. A prediction that collapses
//!   (remaining 0 mid-unit) plays on at 1.25× until the next boundary's blend
//!   takes over; a unit that ends with [`CHAIN_MIN_FRAMES`] or more of its
//!   segment predicted to remain is followed by the next unit of the class
//!   ([`select_next`] after it, against the frames remaining; blended in
//!   like a new segment), else it holds its last pose.
//! - **Smoothing and rest** as in [`super::smooth`]: a new unit blends in
//!   from the last pose sent with [`BlendWindow::BOUNDARY`]; silence
//!   (`speech_active == false`) blends to the rest pose with
//!   [`BlendWindow::REST`], and back out when speech resumes. The unit keeps
//!   its timing while silent. The stream starts from the rest pose.
//!
//! [`predicted_remaining_frames`] turns the fixed-lag decoder's committed
//! label and provisional segment into the `remaining_frames` input.

use std::sync::Arc;

use super::error::AnimationError;
use super::pool::UnitPool;
use super::pose::{identity_pose, Pose};
use super::resample::{sample_into, CHAIN_MIN_FRAMES, MAX_PLAYBACK_RATE, MIN_PLAYBACK_RATE};
use super::select::{select_next, LabelTarget};
use super::smooth::{BlendWindow, Blender};
use crate::hsmm::decode::{Committed, Provisional};

/// What the animator needs for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnimatorInput {
    /// The committed class of the frame being animated.
    pub class: usize,
    /// Predicted frames of its segment after this one (≥ 0).
    pub remaining_frames: f64,
    /// Whether the input speaks at this frame; false settles to rest.
    pub speech_active: bool,
    /// The input's [A, V, D] at this frame.
    pub affect: [f64; 3],
}

/// The frames after `committed.frame` that its segment is predicted to last,
/// from the decoder's best partial path at `latest_frame` (the frame just
/// pushed; the provisional describes it). Both come from the same path: if
/// its open segment began at or before the committed frame, the committed
/// frame is in it and `expected_remaining` is added to the frames between
/// them; otherwise the committed frame's segment ended just before the open
/// segment began.
pub fn predicted_remaining_frames(
    committed: Committed,
    provisional: &Provisional,
    latest_frame: usize,
) -> f64 {
    let gap = latest_frame.saturating_sub(committed.frame);
    if provisional.elapsed_frames > gap {
        gap as f64 + provisional.expected_remaining_frames.max(0.0)
    } else {
        (gap - provisional.elapsed_frames) as f64
    }
}

/// The unit being played.
#[derive(Clone, Copy, Debug)]
struct Playing {
    unit: usize,
    phase_frames: f64,
}

/// The streaming animator; see the module doc.
#[derive(Clone, Debug)]
pub struct StreamingAnimator {
    pool: Arc<UnitPool>,
    blender: Blender,
    playing: Option<Playing>,
    last_class: Option<usize>,
    was_active: bool,
    source: Pose,
    frames: u64,
}

impl StreamingAnimator {
    /// An animator over `pool`, at the rest pose.
    pub fn new(pool: Arc<UnitPool>) -> Self {
        let blender = Blender::new(pool.bones(), pool.rest_pose());
        StreamingAnimator {
            pool,
            blender,
            playing: None,
            last_class: None,
            was_active: false,
            source: identity_pose(),
            frames: 0,
        }
    }

    /// The pool.
    pub fn pool(&self) -> &UnitPool {
        &self.pool
    }

    /// Frames animated since the start (or the last reset).
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The unit playing now, if any.
    pub fn current_unit(&self) -> Option<usize> {
        self.playing.map(|p| p.unit)
    }

    /// Animates one frame and returns its pose (`pool().bones()` slots used).
    /// A non-finite `remaining_frames` or affect is refused and changes
    /// nothing; an unknown class plays its fallback (see [`UnitPool`]).
    pub fn push(&mut self, input: &AnimatorInput) -> Result<&Pose, AnimationError> {
        if !input.remaining_frames.is_finite() {
            return Err(AnimationError::NotFinite {
                what: "remaining_frames",
            });
        }
        if input.affect.iter().any(|a| !a.is_finite()) {
            return Err(AnimationError::NotFinite { what: "affect" });
        }
        let remaining = input.remaining_frames.max(0.0);
        let new_segment = self.last_class != Some(input.class);
        let played_out = self.playing.is_some_and(|p| {
            p.phase_frames >= (self.pool.duration_frames(p.unit) - 1) as f64
                && remaining + 1.0 >= CHAIN_MIN_FRAMES as f64
        });
        let playing = match self.playing {
            Some(p) if !new_segment && !played_out => {
                let end = (self.pool.duration_frames(p.unit) - 1) as f64;
                Playing {
                    unit: p.unit,
                    phase_frames: (p.phase_frames
                        + ((end - p.phase_frames) / (remaining + 1.0))
                            .clamp(MIN_PLAYBACK_RATE, MAX_PLAYBACK_RATE))
                    .min(end),
                }
            }
            _ => {
                let target = LabelTarget {
                    class: input.class,
                    duration_frames: 1 + remaining.round().min(u32::MAX as f64) as usize,
                    affect: input.affect,
                };
                let (unit, _) = select_next(&self.pool, self.playing.map(|p| p.unit), &target);
                Playing {
                    unit,
                    phase_frames: 0.0,
                }
            }
        };
        self.playing = Some(playing);
        self.last_class = Some(input.class);
        let active = input.speech_active;
        let boundary = if active != self.was_active {
            Some(BlendWindow::REST)
        } else if active && (new_segment || played_out) {
            Some(BlendWindow::BOUNDARY)
        } else {
            None
        };
        self.was_active = active;
        if active {
            sample_into(
                &self.pool,
                playing.unit,
                playing.phase_frames,
                &mut self.source,
            );
        } else {
            self.source = *self.pool.rest_pose();
        }
        self.frames += 1;
        Ok(self.blender.push(&self.source, boundary))
    }

    /// The last pose sent (the rest pose before the first frame).
    pub fn pose(&self) -> &Pose {
        self.blender.last()
    }

    /// Forgets the stream: back at the rest pose, no unit playing.
    pub fn reset(&mut self) {
        *self = StreamingAnimator::new(Arc::clone(&self.pool));
    }
}
