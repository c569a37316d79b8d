//! Smoothing across unit boundaries (paper §3.3, Fig. 1: "a smoothing
//! function … over a temporal window at gesture segment transition
//! boundaries") and the settle into the rest pose. Delay: 0 frames — the
//! blend is causal, it never looks ahead.
//!
//! At a boundary (a new unit starts, or the input turns silent or speaks
//! again) the gap between the last pose sent, `p`, and the new source's first
//! pose, `s₀`, is kept per bone as the offset `o = s₀⁻¹·p`, and frame k ≥ 1
//! after the boundary (k = 1 is the boundary frame itself) is sent as
//! `s_k · o^{w(k)}`: the new source's own motion, with the gap closing by
//! the minimum-jerk profile
//!
//! `w(k) = 1 − (10x³ − 15x⁴ + 6x⁵)`, `x = kΔ/W`, for `kΔ < W`, else 0,
//!
//! Δ = 25 ms. Defaults: between units W = 600 ms (24 frames); into and out of
//! rest W = 800 ms (32 frames), so the arms settle rather than snap. The
//! 600 ms was measured against real co-speech motion capture
//! (`docs/evaluation.md`): the blends between far-apart units were the
//! fastest 1 % of gestus's motion, and at 400 ms its hand speed p99 was
//! 1.07–1.54× a person's over both takes and lags (0.5 s: 0.95–1.40×;
//! 0.6 s: 0.87–1.30×). A window that grows with the gap (a peak speed of
//! 200–400 °/s) did no better.
//!
//! **The paper's exponential, replaced.** The paper names an exponential
//! smoothing function; its weight falls fastest at the boundary itself (a
//! quarter of the gap in the first 25 ms at τ = 100 ms), which against real
//! co-speech motion capture made every transition a square-edged stroke, the
//! fastest part of gestus's motion. A minimum-jerk profile (the velocity
//! profile of human point-to-point arm movements, Flash & Hogan 1985) starts
//! and ends at zero speed and closes the gap with a bell-shaped speed whose
//! peak is 1.875·gap/W.
//!
//! **Bound.** The geodesic distance is bi-invariant, so between consecutive
//! frames a bone of the blend moves at most `step(s) + |w(k) − w(k+1)|·gap`,
//! with `gap = angle(p, s₀)` and `step(s)` the source's own largest step. The
//! largest weight drop ([`BlendWindow::max_weight_step`]) is at mid-window:
//! 0.078 between units, 0.059 into rest, so a boundary moves a joint at most
//! `step(s) + max_k (w(k) − w(k+1))·gap` per frame instead of `gap`. Into rest
//! the source is still (`step = 0`), and the angle to rest is `w(k)·gap`:
//! decreasing, 0 after W, along the geodesic from the last pose to rest.
//!
//! **Speed limit.** That bound still lets a joint turn 0.078 × 160° = 12.5° in
//! one frame at a boundary between far-apart units. So after blending,
//! each bone turns from the last pose sent toward the blend's pose by at
//! most [`MAX_JOINT_SPEED_DEG_PER_S`] × 25 ms (along the geodesic,
//! `p·(p⁻¹q)^f` with the largest `f ≤ 1` that keeps to the limit). 720°/s
//! (18° per frame) is above nearly all of the gesture pool's own steps, so
//! played at its own speed a unit is all but untouched, and below the
//! ~1000°/s peak of fast voluntary elbow and shoulder movements, so no
//! joint turns faster than an arm can; what the limit holds back is made up
//! in the next frames (the pose lags its target and catches up; no extra
//! delay otherwise). Bit-identical whatever the chunking: it is a function
//! of the frames sent so far.

use nalgebra::UnitQuaternion;

use super::pose::{geodesic_rad, identity_pose, Pose};
use super::resample::scale_rotation;
use crate::clock::HOP_S;

/// The fastest a joint turns in the output, degrees per second (module
/// doc).
pub const MAX_JOINT_SPEED_DEG_PER_S: f64 = 720.0;

/// [`MAX_JOINT_SPEED_DEG_PER_S`] as radians per 25 ms frame.
fn max_step_rad() -> f64 {
    (MAX_JOINT_SPEED_DEG_PER_S * HOP_S).to_radians()
}

/// `to`, or the rotation `max_rad` from `from` along the geodesic towards
/// it if it is farther.
fn limit_step(
    from: &UnitQuaternion<f64>,
    to: &UnitQuaternion<f64>,
    max_rad: f64,
) -> UnitQuaternion<f64> {
    let angle = geodesic_rad(from, to);
    if angle <= max_rad {
        *to
    } else {
        from * scale_rotation(&(from.inverse() * to), max_rad / angle)
    }
}

/// The minimum-jerk profile 10x³ − 15x⁴ + 6x⁵ from 0 at `x = 0` to 1 at
/// `x = 1` (Flash & Hogan's point-to-point reach): a bell-shaped velocity,
/// zero velocity and acceleration at both ends. `x` outside [0, 1] is
/// clamped. The synthetic corpus's moves use it too.
pub fn min_jerk(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// A minimum-jerk blend window; see the module doc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlendWindow {
    /// W, seconds.
    pub window_s: f64,
}

impl BlendWindow {
    /// Between units: W = 600 ms.
    pub const BOUNDARY: BlendWindow = BlendWindow { window_s: 0.6 };
    /// Into and out of the rest pose: W = 800 ms.
    pub const REST: BlendWindow = BlendWindow { window_s: 0.8 };

    /// w(k) for frame k after the boundary (k = 0 is the last pose before
    /// it, weight 1).
    pub fn weight(&self, k: usize) -> f64 {
        let t_s = k as f64 * HOP_S;
        if t_s >= self.window_s || self.window_s <= 0.0 {
            return if k == 0 { 1.0 } else { 0.0 };
        }
        1.0 - min_jerk(t_s / self.window_s)
    }

    /// Frames after the boundary until the weight is 0.
    pub fn frames(&self) -> usize {
        (0..).find(|&k| k > 0 && self.weight(k) == 0.0).unwrap_or(1)
    }

    /// The largest drop of w between consecutive frames.
    pub fn max_weight_step(&self) -> f64 {
        (0..self.frames())
            .map(|k| self.weight(k) - self.weight(k + 1))
            .fold(0.0, f64::max)
    }
}

/// The per-frame blender shared by the offline and streaming animators.
#[derive(Clone, Debug)]
pub(crate) struct Blender {
    bones: usize,
    offset: Pose,
    /// Frames since the boundary; the blend is over once `window.weight` is 0.
    age_frames: usize,
    window: BlendWindow,
    last: Pose,
}

impl Blender {
    /// A blender whose "last pose" is `start` (the rest pose: a stream's
    /// first unit blends in from rest).
    pub(crate) fn new(bones: usize, start: &Pose) -> Self {
        Blender {
            bones,
            offset: identity_pose(),
            age_frames: usize::MAX,
            window: BlendWindow::BOUNDARY,
            last: *start,
        }
    }

    /// The pose to send for `source` (the current source's pose this frame);
    /// `boundary` starts a blend over `window` from the last pose sent.
    pub(crate) fn push(&mut self, source: &Pose, boundary: Option<BlendWindow>) -> &Pose {
        if let Some(window) = boundary {
            let pairs = self.offset.iter_mut().zip(source).zip(&self.last);
            for ((o, s), l) in pairs.take(self.bones) {
                *o = s.inverse() * l;
            }
            self.window = window;
            self.age_frames = 0;
        }
        self.age_frames = self.age_frames.saturating_add(1);
        let w = self.window.weight(self.age_frames);
        let max_rad = max_step_rad();
        let pairs = self.last.iter_mut().zip(source).zip(&self.offset);
        for ((l, s), o) in pairs.take(self.bones) {
            let blended = if w > 0.0 {
                s * scale_rotation(o, w)
            } else {
                *s
            };
            *l = limit_step(l, &blended, max_rad);
        }
        &self.last
    }

    /// The last pose sent.
    pub(crate) fn last(&self) -> &Pose {
        &self.last
    }
}
