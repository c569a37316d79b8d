//! A slow wander of the shoulders and elbows on top of the animation, so
//! that arms in a hold or at rest are never frozen. Beyond the paper (which
//! plays the selected units as they are); delay: 0 frames.
//!
//! Why: a speaking person's hands are almost never still. On the real
//! co-speech takes gestus is measured against, the wrist moves slower than
//! 0.02 m/s in 3 % of the frames; gestus's, playing units whose holds are
//! still, in 12 %, and its median hand speed was 0.5–0.7× the person's at
//! the default lag, its median upper-arm and forearm angular speeds
//! 0.3–0.5×, while the fast part of the motion (p90, p99, movement peaks)
//! already matched. A band-limited wander lifts the slow part and leaves the
//! fast part alone.
//!
//! What: each upper arm and forearm turns, in its own local frame, by a
//! rotation vector whose three components are each a sum of four sinusoids
//! of 0.23–1.38 Hz (weights 1, 0.8, 0.6, 0.4, normalised to an RMS of
//! [`WANDER_RMS_RAD`] = 5.5°), each bone and component at slightly different
//! frequencies, so that the bones, the two arms and the three axes are
//! uncorrelated. On its own (arms held at rest, full amplitude) it moves
//! the wrist at a median of about 0.17 m/s, p99 under 0.5 m/s: far below a stroke's
//! 1–3 m/s. In silence it fades to [`REST_FRACTION`] of that, as
//! arms hanging at rest sway less than arms held up, through two cascaded
//! first-order lags of [`ENVELOPE_TIME_S`] each (smooth, no kink). Its time
//! is the frame's index on the 40 fps clock and its envelope follows the
//! frames' speech activity alone, so streaming and offline synthesis (and
//! the server and `gestus synth`) stay frame for frame equal. Hands (wrist
//! rotations) are left as they are: they do not move the wrist.
//!
//! Only a pool whose arms stand still gets it ([`Wander::rms_for_pool`]:
//! its upper arms and forearms turning at a median under
//! [`MOVING_POOL_DEG_PER_S`], as the synthetic corpus's at 19 °/s; the real
//! takes' at 36–41 °/s do not, and on them the wander put the median hand
//! speed of a model trained on both at 1.34–1.39× the person's instead of
//! 1.16–1.23×).
//!
//! The 5.5° was chosen on the two real takes (`docs/evaluation.md`): it
//! puts the median hand speed at 0.82–1.21× the person's on both takes at
//! both lags (5°: 0.77–1.16×; 6°: 0.86–1.27×), and moves the fast figures
//! (p90, p99, movement peaks) by at most 0.04×. Written by hand: a few
//! sines, no crate needed.

use nalgebra::{UnitQuaternion, Vector3};

use super::pool::UnitPool;
use super::pose::{geodesic_rad, Pose};
use crate::clock::FPS;
use crate::model::SkeletonSpec;

/// RMS of each rotation-vector component of the wander, radians (5.5°).
pub const WANDER_RMS_RAD: f64 = 5.5 * std::f64::consts::PI / 180.0;
/// The wander's amplitude in silence, as a fraction of that in speech.
pub const REST_FRACTION: f64 = 0.3;
/// Time constant of each of the envelope's two lags, seconds.
pub const ENVELOPE_TIME_S: f64 = 0.5;
/// A pool whose upper arms and forearms turn at a median of at least this
/// (°/s, frame to frame in its units) is never still, and gets no wander.
pub const MOVING_POOL_DEG_PER_S: f64 = 30.0;

/// The sinusoids' frequencies for component 0 of slot 0, Hz; component `k`
/// of slot `b` has them times `(1 + 0.1 k)(1 + 0.037 b)`, so that no two
/// axes or bones move in step (with equal frequencies, fixed phase offsets
/// would correlate them, and the forearm's wander would partly undo the
/// upper arm's at the wrist).
const FREQUENCIES_HZ: [f64; 4] = [0.23, 0.41, 0.67, 0.97];
const WEIGHTS: [f64; 4] = [1.0, 0.8, 0.6, 0.4];

/// One wandering component: angular frequency (rad per frame), phase and
/// amplitude of each sinusoid.
#[derive(Clone, Copy, Debug)]
struct Component {
    omega_rad_per_frame: [f64; 4],
    phase_rad: [f64; 4],
    amplitude_rad: [f64; 4],
}

impl Component {
    fn at(&self, frame: u64) -> f64 {
        let t = frame as f64;
        (0..4)
            .map(|i| {
                self.amplitude_rad[i] * (self.omega_rad_per_frame[i] * t + self.phase_rad[i]).sin()
            })
            .sum()
    }
}

/// The wander of one skeleton's arm bones; see the module doc.
#[derive(Clone, Debug)]
pub struct Wander {
    /// Per pose slot: its three components, or `None` for a slot that does
    /// not wander (hands, unused slots).
    slots: Vec<Option<[Component; 3]>>,
    /// The envelope's two lag stages; the second is the amplitude factor.
    envelope: [f64; 2],
    /// Each lag's step per frame, from [`ENVELOPE_TIME_S`].
    envelope_alpha: f64,
}

impl Wander {
    /// The wander of `skeleton`'s upper arms and forearms, of RMS
    /// `rms_rad` per component (0: none).
    pub fn new(skeleton: &SkeletonSpec, rms_rad: f64) -> Self {
        // A sum of sinusoids of weights w has an RMS of sqrt(Σw²/2).
        let norm = (WEIGHTS.iter().map(|w| w * w).sum::<f64>() / 2.0).sqrt();
        let mut phases = (1u32..).map(|i| {
            // The golden-ratio sequence: phases spread evenly, never repeating.
            std::f64::consts::TAU * (f64::from(i) * 0.618_033_988_749_895).fract()
        });
        let slots = skeleton
            .arm_bones
            .iter()
            .enumerate()
            .map(|(slot, &(bone, _))| {
                let wanders = !bone.is_hand();
                let components: [Component; 3] = std::array::from_fn(|k| Component {
                    omega_rad_per_frame: FREQUENCIES_HZ.map(|f| {
                        let detune = (1.0 + 0.1 * k as f64) * (1.0 + 0.037 * slot as f64);
                        std::f64::consts::TAU * f * detune / f64::from(FPS)
                    }),
                    phase_rad: std::array::from_fn(|_| phases.next().unwrap_or(0.0)),
                    amplitude_rad: WEIGHTS.map(|w| w * rms_rad / norm),
                });
                (wanders && rms_rad > 0.0).then_some(components)
            })
            .collect();
        Wander {
            slots,
            // A stream starts at rest.
            envelope: [REST_FRACTION; 2],
            envelope_alpha: 1.0 - (-1.0 / (ENVELOPE_TIME_S * f64::from(FPS))).exp(),
        }
    }

    /// The wander `pool`'s motion needs: [`WANDER_RMS_RAD`] if its arms are
    /// still in its holds ([`Self::pool_median_speed_deg_per_s`] under
    /// [`MOVING_POOL_DEG_PER_S`]: a synthetic corpus's), none for real
    /// motion capture, whose arms are never still.
    pub fn rms_for_pool(skeleton: &SkeletonSpec, pool: &UnitPool) -> f64 {
        if Self::pool_median_speed_deg_per_s(skeleton, pool) < MOVING_POOL_DEG_PER_S {
            WANDER_RMS_RAD
        } else {
            0.0
        }
    }

    /// The median angular speed of `pool`'s upper arms and forearms (their
    /// local rotations), frame to frame within its units, °/s (0 for none).
    pub fn pool_median_speed_deg_per_s(skeleton: &SkeletonSpec, pool: &UnitPool) -> f64 {
        let slots = arm_slots(skeleton);
        let mut speeds: Vec<f64> = (0..pool.len())
            .flat_map(|unit| (1..pool.duration_frames(unit)).map(move |k| (unit, k)))
            .flat_map(|(unit, k)| {
                let (a, b) = (pool.pose(unit, k - 1), pool.pose(unit, k));
                slots
                    .iter()
                    .map(move |&s| geodesic_rad(&a[s], &b[s]).to_degrees() * f64::from(FPS))
            })
            .collect();
        if speeds.is_empty() {
            return 0.0;
        }
        let mid = speeds.len() / 2;
        *speeds.select_nth_unstable_by(mid, f64::total_cmp).1
    }

    /// Turns each wandering bone of `pose` by its wander at `frame`, the
    /// next frame of the stream (`speech_active`: whether it speaks).
    pub fn apply(&mut self, pose: &mut Pose, frame: u64, speech_active: bool) {
        let target = if speech_active { 1.0 } else { REST_FRACTION };
        let alpha = self.envelope_alpha;
        self.envelope[0] += alpha * (target - self.envelope[0]);
        self.envelope[1] += alpha * (self.envelope[0] - self.envelope[1]);
        let gain = self.envelope[1];
        for (q, slot) in pose.iter_mut().zip(&self.slots) {
            if let Some(c) = slot {
                let v = Vector3::new(c[0].at(frame), c[1].at(frame), c[2].at(frame));
                *q *= UnitQuaternion::from_scaled_axis(v * gain);
            }
        }
    }

    /// The largest angular speed the wander alone can reach in speech
    /// (the envelope at 1), rad/s.
    pub fn max_speed_rad_per_s(&self) -> f64 {
        self.slots
            .iter()
            .flatten()
            .map(|c| {
                c.iter()
                    .map(|k| {
                        let peak: f64 = (0..4)
                            .map(|i| k.amplitude_rad[i] * k.omega_rad_per_frame[i])
                            .sum();
                        (peak * f64::from(FPS)).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max)
    }
}

/// The pose slots of `skeleton`'s upper arms and forearms (every arm bone
/// but the hands): the bones that wander.
fn arm_slots(skeleton: &SkeletonSpec) -> Vec<usize> {
    skeleton
        .arm_bones
        .iter()
        .enumerate()
        .filter(|(_, (bone, _))| !bone.is_hand())
        .map(|(slot, _)| slot)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::animation::identity_pose;
    use crate::mocap::ArmBone;
    use crate::model::Model;

    fn wander() -> (Wander, Vec<ArmBone>) {
        let model = Model::default_model().unwrap();
        let bones = model.skeleton.arm_bones.iter().map(|&(b, _)| b).collect();
        (Wander::new(&model.skeleton, WANDER_RMS_RAD), bones)
    }

    #[test]
    fn each_arm_bone_wanders_with_the_stated_rms_and_the_hands_do_not() {
        let (mut w, bones) = wander();
        let frames = 40 * 3600;
        let mut sum_sq = [[0.0; 3]; 6];
        for k in 0..frames {
            let mut pose = identity_pose();
            w.apply(&mut pose, k, true);
            for (b, q) in pose.iter().enumerate().take(bones.len()) {
                let v = q.scaled_axis();
                for (s, x) in sum_sq[b].iter_mut().zip(v.iter()) {
                    *s += x * x;
                }
            }
        }
        for (b, bone) in bones.iter().enumerate() {
            let hand = bone.is_hand();
            for s in sum_sq[b] {
                let rms = (s / frames as f64).sqrt();
                if hand {
                    assert_eq!(rms, 0.0, "{bone:?}");
                } else {
                    assert!((rms / WANDER_RMS_RAD - 1.0).abs() < 0.03, "{bone:?}: {rms}");
                }
            }
        }
    }

    #[test]
    fn the_wander_is_slow_and_a_function_of_the_frame_alone() {
        let (mut w, _) = wander();
        let bound = w.max_speed_rad_per_s();
        // Observed over an hour of speech, frame to frame: under the bound,
        // and the bound is not loose.
        let mut observed: f64 = 0.0;
        let mut previous = identity_pose();
        w.apply(&mut previous, 0, true);
        for k in 1..40 * 3600 {
            let mut pose = identity_pose();
            w.apply(&mut pose, k, true);
            if k > 200 {
                let speed = crate::animation::geodesic_rad(&previous[0], &pose[0]) * 40.0;
                observed = observed.max(speed);
            }
            previous = pose;
        }
        assert!(
            observed <= bound && observed > 0.5 * bound,
            "{observed} vs {bound}"
        );
        let again = |k| {
            let (mut fresh, _) = wander();
            for j in 0..400 {
                fresh.apply(&mut identity_pose(), j, true);
            }
            let mut p = identity_pose();
            fresh.apply(&mut p, k, true);
            p
        };
        assert_eq!(again(12_345), again(12_345));
        assert_ne!(again(12_345), again(12_346));
    }

    #[test]
    fn no_two_bones_or_axes_wander_together() {
        let (w, bones) = wander();
        let series: Vec<Vec<f64>> = w
            .slots
            .iter()
            .flatten()
            .flat_map(|c| c.iter())
            .map(|c| (0..40 * 3600).map(|k| c.at(k)).collect())
            .collect();
        let wandering = bones.iter().filter(|b| !b.is_hand()).count();
        assert_eq!(series.len(), 3 * wandering);
        for (i, a) in series.iter().enumerate() {
            for b in &series[i + 1..] {
                let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
                let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
                let r = dot / (norm(a) * norm(b));
                assert!(r.abs() < 0.05, "components {i} and another: r = {r}");
            }
        }
    }

    #[test]
    fn in_silence_the_wander_fades_smoothly_to_its_rest_fraction() {
        let (mut w, _) = wander();
        let mut gains = Vec::new();
        for k in 0..400 {
            w.apply(&mut identity_pose(), k, k < 200);
            gains.push(w.envelope[1]);
        }
        assert!((gains[199] - 1.0).abs() < 0.01, "{}", gains[199]);
        assert!((gains[399] - REST_FRACTION).abs() < 0.01, "{}", gains[399]);
        // Two lags: the gain's rate of change starts at zero, no kink.
        let step = |k: usize| (gains[k] - gains[k - 1]).abs();
        let fastest = (201..400).map(step).fold(0.0, f64::max);
        assert!(step(200) < 0.2 * fastest, "{} vs {fastest}", step(200));
    }

    #[test]
    fn no_wander_at_zero_rms() {
        let model = Model::default_model().unwrap();
        let mut w = Wander::new(&model.skeleton, 0.0);
        let mut pose = identity_pose();
        w.apply(&mut pose, 77, true);
        assert_eq!(pose, identity_pose());
        assert_eq!(w.max_speed_rad_per_s(), 0.0);
    }

    #[test]
    fn only_a_pool_whose_arms_stand_still_gets_the_wander() {
        let mut model = Model::default_model().unwrap();
        let pool = UnitPool::new(&model.pool, &model.skeleton, 64).unwrap();
        let still = Wander::pool_median_speed_deg_per_s(&model.skeleton, &pool);
        assert!(still < MOVING_POOL_DEG_PER_S, "{still}");
        assert_eq!(Wander::rms_for_pool(&model.skeleton, &pool), WANDER_RMS_RAD);
        // The same units with every upper arm and forearm turning steadily
        // at 60 °/s about an axis of its own, as real motion capture's never
        // stop.
        let step =
            UnitQuaternion::from_scaled_axis(Vector3::new(0.6, 0.0, 0.8) * 1.5f64.to_radians());
        let arm = arm_slots(&model.skeleton);
        for segment in &mut model.pool {
            for (k, frame) in segment.rotations.iter_mut().enumerate() {
                for &slot in &arm {
                    let turn = UnitQuaternion::from_scaled_axis(step.scaled_axis() * k as f64);
                    let c = turn.coords;
                    frame[slot] = [c.x as f32, c.y as f32, c.z as f32, c.w as f32];
                }
            }
        }
        let moving = UnitPool::new(&model.pool, &model.skeleton, 64).unwrap();
        let speed = Wander::pool_median_speed_deg_per_s(&model.skeleton, &moving);
        assert!((speed - 60.0).abs() < 0.5, "{speed}");
        assert_eq!(Wander::rms_for_pool(&model.skeleton, &moving), 0.0);
    }
}
