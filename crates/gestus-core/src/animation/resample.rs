//! A unit stretched or compressed to a duration (paper §3.3: "resampled to
//! fit the synthesized duration τ̂"), by quaternion slerp between the two
//! nearest source frames, at 40 fps. Not Euler interpolation: slerp follows
//! the shortest rotation between frames whatever the Euler order. Delay: 0.
//!
//! Slerp is evaluated as `a·(a⁻¹b)^t` through the rotation vector
//! (`scale_rotation`), exact at any angle, rather than with
//! [`crate::mocap::slerp`], whose normalised-lerp fallback below
//! ~3.6° is not constant-speed — and consecutive mocap frames at 40 fps are
//! mostly closer than that.
//!
//! Output frame k of d maps to the source position
//! `phase = k·(n − 1)/(d − 1)` (frames, n the unit's length), so the first
//! and last output frames are the unit's first and last poses exactly; a
//! one-frame output is the first pose. That is the paper's resampling, and
//! [`resample`] does it.
//!
//! **The animators play at near the unit's own speed** ([`play_phase`]):
//! the rate `(n − 1)/(d − 1)` source frames per output frame is kept within
//! [`MIN_PLAYBACK_RATE`]–[`MAX_PLAYBACK_RATE`] (0.8–1.25× the recorded
//! speed). A unit longer than its segment is cut by the next boundary's
//! blend rather than compressed (compressed up to 4×, short decoded segments
//! made strokes 1.5–2.5× faster than people's); a shorter one plays out
//! and, with [`CHAIN_MIN_FRAMES`] or more of its segment left, is followed
//! by another unit of the same class (people repeat a beat rather than
//! freeze: holding the last pose left the arms still for half the frames
//! once segments lasted 1–1.5 s), else holds its last pose. Streaming plays
//! the same positions through [`sample_into`] with a phase it advances
//! itself.

use nalgebra::UnitQuaternion;

use super::pool::UnitPool;
use super::pose::{identity_pose, Pose};

/// The slowest playback, source frames per output frame.
pub const MIN_PLAYBACK_RATE: f64 = 0.8;
/// The fastest playback, source frames per output frame.
pub const MAX_PLAYBACK_RATE: f64 = 1.25;
/// A unit that has played out with at least this many frames of its
/// segment left is followed by another unit of the segment's class (0.4 s,
/// the clustering's shortest gesture); with fewer it holds its last pose.
pub const CHAIN_MIN_FRAMES: usize = 16;

/// The source position (frames) at which the animators play output frame
/// `k` of a `duration_frames` segment from a unit of `unit_frames` frames:
/// [`phase_at`]'s rate clamped to the playback range, held at the unit's
/// last frame once reached.
pub fn play_phase(k: usize, duration_frames: usize, unit_frames: usize) -> f64 {
    let last = unit_frames.saturating_sub(1) as f64;
    let rate = if duration_frames <= 1 {
        MAX_PLAYBACK_RATE
    } else {
        last / (duration_frames - 1) as f64
    };
    (k as f64 * rate.clamp(MIN_PLAYBACK_RATE, MAX_PLAYBACK_RATE)).min(last)
}

/// The source position (frames) of output frame `k` of `duration_frames`
/// for a unit of `unit_frames` frames.
pub fn phase_at(k: usize, duration_frames: usize, unit_frames: usize) -> f64 {
    if duration_frames <= 1 {
        0.0
    } else {
        (k * (unit_frames - 1)) as f64 / (duration_frames - 1) as f64
    }
}

/// The unit's pose at source position `phase_frames` (clamped to the unit),
/// written into `out`'s first `pool.bones()` slots.
pub fn sample_into(pool: &UnitPool, unit: usize, phase_frames: f64, out: &mut Pose) {
    let last = pool.duration_frames(unit) - 1;
    let phase = phase_frames.clamp(0.0, last as f64);
    let i = (phase.floor() as usize).min(last);
    let frac = phase - i as f64;
    let a = pool.pose(unit, i);
    if frac == 0.0 || i == last {
        out[..a.len()].copy_from_slice(a);
        return;
    }
    let b = pool.pose(unit, i + 1);
    for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
        *o = x * scale_rotation(&(x.inverse() * y), frac);
    }
}

/// The unit resampled to `duration_frames` frames (0 gives none).
pub fn resample(pool: &UnitPool, unit: usize, duration_frames: usize) -> Vec<Pose> {
    let n = pool.duration_frames(unit);
    (0..duration_frames)
        .map(|k| {
            let mut pose = identity_pose();
            sample_into(pool, unit, phase_at(k, duration_frames, n), &mut pose);
            pose
        })
        .collect()
}

/// The rotation `offset^w` (the same axis, `w` times the angle, the short
/// way), exactly.
pub(crate) fn scale_rotation(offset: &UnitQuaternion<f64>, w: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(offset.scaled_axis() * w)
}
