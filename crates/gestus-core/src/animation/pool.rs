//! The gesture pool G of §3.3 as unit selection uses it: each segment's
//! rotations converted once to `f64` unit quaternions, the subsets G_i per
//! class (capped), the fallback for classes with no segment, and the rest
//! pose. Not a streaming stage (built once in `new`; no delay).
//!
//! Choices:
//! - **Checks.** Each segment frame must have one rotation per arm bone; a
//!   rotation that is not finite or has zero norm is an error, any other is
//!   normalised. A segment with no frames is left out (it has no pose to
//!   play). A pool with nothing left is [`AnimationError::EmptyPool`].
//! - **Candidate cap.** A class with more than `max_candidates_per_class`
//!   segments keeps that many, evenly spaced in pool order (so sessions and
//!   speakers stay mixed), which bounds the DP at O(L·K²) for K the cap.
//! - **Fallback.** A class with no segment (or a class index past the pool's
//!   largest) plays the candidates of the nearest class index that has some,
//!   the lower one on a tie. Class indices carry no similarity, so this is a
//!   deterministic rule, not a judgement; training puts every class that has
//!   a training segment into the pool, so it only covers classes that never
//!   occurred.
//! - **Rest pose.** The per-bone mean start pose (sign-aligned quaternion sum,
//!   normalised) of the class whose segments move least: lowest mean geodesic
//!   angle per frame step, averaged over bones. That is a pose the speakers
//!   actually held at rest — never the skeleton's zero pose, which for most
//!   mocap skeletons is a T-pose.

use std::sync::OnceLock;

use nalgebra::{Quaternion, UnitQuaternion, Vector4};

use super::error::AnimationError;
use super::pose::{geodesic_rad, identity_pose, Pose, MAX_BONES};
use crate::model::{PoolSegment, SkeletonSpec};

/// The default cap on candidates per class.
pub const DEFAULT_MAX_CANDIDATES_PER_CLASS: usize = 64;

/// The checked, converted gesture pool; see the module doc.
#[derive(Clone, Debug)]
pub struct UnitPool {
    bones: usize,
    /// All units' frames, each frame `bones` rotations, unit after unit.
    rotations: Vec<UnitQuaternion<f64>>,
    /// Index into `rotations` of each unit's first rotation.
    first: Vec<usize>,
    durations_frames: Vec<usize>,
    classes: Vec<usize>,
    affect: Vec<[f64; 3]>,
    /// Index of each unit in the bundle's pool (empty segments are left out).
    source: Vec<usize>,
    /// Candidate units per class (empty for a class with none).
    candidates: Vec<Vec<usize>>,
    /// The class whose candidates each class plays.
    fallback: Vec<usize>,
    rest: Pose,
    /// Min and max of raw `R_ω` over the candidate pairs of each (previous
    /// class, next class), `[prev · classes + next]`, filled on first use:
    /// a streaming step would otherwise compute all K² pairs' geodesics at
    /// every unit boundary (most of the animator's cost). Shared by every
    /// animator holding the same `Arc<UnitPool>`.
    transition_bounds: Vec<OnceLock<(f64, f64)>>,
}

impl UnitPool {
    /// Checks and converts `pool` for `skeleton`'s arm bones, keeping at most
    /// `max_candidates_per_class` (at least 1) candidates per class.
    pub fn new(
        pool: &[PoolSegment],
        skeleton: &SkeletonSpec,
        max_candidates_per_class: usize,
    ) -> Result<Self, AnimationError> {
        let bones = skeleton.arm_bones.len();
        if bones == 0 {
            return Err(AnimationError::NoBones);
        }
        if bones > MAX_BONES {
            return Err(AnimationError::TooManyBones { got: bones });
        }
        let mut out = UnitPool {
            bones,
            rotations: Vec::new(),
            first: Vec::new(),
            durations_frames: Vec::new(),
            classes: Vec::new(),
            affect: Vec::new(),
            source: Vec::new(),
            candidates: Vec::new(),
            fallback: Vec::new(),
            rest: identity_pose(),
            transition_bounds: Vec::new(),
        };
        for (s, seg) in pool.iter().enumerate() {
            if seg.rotations.is_empty() {
                continue;
            }
            out.first.push(out.rotations.len());
            for (f, frame) in seg.rotations.iter().enumerate() {
                if frame.len() != bones {
                    return Err(AnimationError::BoneCount {
                        segment: s,
                        frame: f,
                        got: frame.len(),
                        want: bones,
                    });
                }
                for (b, q) in frame.iter().enumerate() {
                    out.rotations
                        .push(to_unit(q).ok_or(AnimationError::BadRotation {
                            segment: s,
                            frame: f,
                            bone: b,
                            value: *q,
                        })?);
                }
            }
            if seg.mean_affect.iter().any(|a| !a.is_finite()) {
                return Err(AnimationError::NotFinite {
                    what: "a pool segment's mean affect",
                });
            }
            out.durations_frames.push(seg.rotations.len());
            out.classes.push(seg.class);
            out.affect.push(seg.mean_affect.map(f64::from));
            out.source.push(s);
        }
        if out.source.is_empty() {
            return Err(AnimationError::EmptyPool);
        }
        let classes = out.classes.iter().max().map_or(0, |&c| c + 1);
        let mut members = vec![Vec::new(); classes];
        for (u, &c) in out.classes.iter().enumerate() {
            members[c].push(u);
        }
        let cap = max_candidates_per_class.max(1);
        out.candidates = members
            .iter()
            .map(|m| {
                if m.len() <= cap {
                    m.clone()
                } else {
                    (0..cap).map(|i| m[i * m.len() / cap]).collect()
                }
            })
            .collect();
        out.fallback = (0..classes)
            .map(|c| {
                (0..classes)
                    .filter(|&k| !members[k].is_empty())
                    .min_by_key(|&k| (k.abs_diff(c), k))
                    .unwrap_or(c)
            })
            .collect();
        out.rest = out.compute_rest(&members);
        out.transition_bounds = (0..classes * classes).map(|_| OnceLock::new()).collect();
        Ok(out)
    }

    /// The rest pose; see the module doc.
    fn compute_rest(&self, members: &[Vec<usize>]) -> Pose {
        let speed = |units: &[usize]| {
            let (mut sum, mut steps) = (0.0, 0usize);
            for &u in units {
                for f in 1..self.durations_frames[u] {
                    let (a, b) = (self.pose(u, f - 1), self.pose(u, f));
                    sum += a
                        .iter()
                        .zip(b)
                        .map(|(x, y)| geodesic_rad(x, y))
                        .sum::<f64>()
                        / self.bones as f64;
                    steps += 1;
                }
            }
            if steps == 0 {
                0.0
            } else {
                sum / steps as f64
            }
        };
        let calmest = members
            .iter()
            .filter(|m| !m.is_empty())
            .min_by(|a, b| speed(a).total_cmp(&speed(b)))
            .expect("the pool is not empty");
        let mut rest = identity_pose();
        for (b, slot) in rest.iter_mut().enumerate().take(self.bones) {
            let reference = self.start_pose(calmest[0])[b].into_inner().coords;
            let mut sum = Vector4::zeros();
            for &u in calmest {
                let q = self.start_pose(u)[b].into_inner().coords;
                sum += if q.dot(&reference) < 0.0 { -q } else { q };
            }
            *slot = if sum.norm() > 1e-9 {
                UnitQuaternion::from_quaternion(Quaternion::from(sum))
            } else {
                self.start_pose(calmest[0])[b]
            };
        }
        rest
    }

    /// Arm bones per pose.
    pub fn bones(&self) -> usize {
        self.bones
    }

    /// Units in the pool.
    pub fn len(&self) -> usize {
        self.source.len()
    }

    /// Never true: an empty pool is refused by `new`.
    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }

    /// Classes known to the pool: one past the largest class index.
    pub fn classes(&self) -> usize {
        self.candidates.len()
    }

    /// A unit's duration in frames (≥ 1).
    pub fn duration_frames(&self, unit: usize) -> usize {
        self.durations_frames[unit]
    }

    /// A unit's gesture class.
    pub fn class_of(&self, unit: usize) -> usize {
        self.classes[unit]
    }

    /// A unit's annotated mean [A, V, D].
    pub fn mean_affect(&self, unit: usize) -> [f64; 3] {
        self.affect[unit]
    }

    /// The index in the bundle's pool of a unit.
    pub fn source_segment(&self, unit: usize) -> usize {
        self.source[unit]
    }

    /// A unit's rotations at one of its frames (`bones` of them).
    pub fn pose(&self, unit: usize, frame: usize) -> &[UnitQuaternion<f64>] {
        let i = self.first[unit] + frame * self.bones;
        &self.rotations[i..i + self.bones]
    }

    /// A unit's first pose.
    pub fn start_pose(&self, unit: usize) -> &[UnitQuaternion<f64>] {
        self.pose(unit, 0)
    }

    /// A unit's last pose.
    pub fn end_pose(&self, unit: usize) -> &[UnitQuaternion<f64>] {
        self.pose(unit, self.durations_frames[unit] - 1)
    }

    /// The class whose candidates `class` plays: itself if it has segments,
    /// else the nearest class index that has (module doc).
    pub fn resolve_class(&self, class: usize) -> usize {
        match self.fallback.get(class) {
            Some(&c) => c,
            None => self.fallback[self.fallback.len() - 1],
        }
    }

    /// The candidate units for `class`, after the fallback; never empty.
    pub fn candidates(&self, class: usize) -> &[usize] {
        &self.candidates[self.resolve_class(class)]
    }

    /// The rest pose (module doc).
    pub fn rest_pose(&self) -> &Pose {
        &self.rest
    }

    /// The cached transition bounds from `prev_class`'s candidates to
    /// `next_class`'s (both after the fallback), `(min, max)` of raw `R_ω`;
    /// `compute` fills the entry the first time. No allocation.
    pub(super) fn transition_bounds(
        &self,
        prev_class: usize,
        next_class: usize,
        compute: impl FnOnce() -> (f64, f64),
    ) -> (f64, f64) {
        let (a, b) = (
            self.resolve_class(prev_class),
            self.resolve_class(next_class),
        );
        *self.transition_bounds[a * self.classes() + b].get_or_init(compute)
    }
}

/// `[x, y, z, w]` as a unit quaternion, or `None` if not finite or zero.
fn to_unit(q: &[f32; 4]) -> Option<UnitQuaternion<f64>> {
    let v = Vector4::new(q[0], q[1], q[2], q[3]).map(f64::from);
    let n = v.norm();
    (n.is_finite() && n > 1e-6).then(|| UnitQuaternion::new_unchecked(Quaternion::from(v / n)))
}
