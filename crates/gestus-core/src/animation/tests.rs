//! Known-answer and property tests of the animation stage.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};

use super::pool::DEFAULT_MAX_CANDIDATES_PER_CLASS;
use super::resample::{
    phase_at, play_phase, resample, sample_into, MAX_PLAYBACK_RATE, MIN_PLAYBACK_RATE,
};
use super::select::{select_next, sequence_cost};
use super::*;
use crate::hsmm::decode::{Committed, Provisional, Segment};
use crate::mocap::ArmBone;
use crate::model::{JointSpec, PoolSegment, SkeletonSpec};
use crate::rng::SeededRng;

/// Uniform in `0..n`.
fn below(rng: &mut SeededRng, n: usize) -> usize {
    rng.below(n as u64) as usize
}

/// A rotation about a random axis by up to 3 rad.
fn random_quaternion(rng: &mut SeededRng) -> UnitQuaternion<f64> {
    let axis = Vector3::new(
        rng.uniform() - 0.5,
        rng.uniform() - 0.5,
        rng.uniform() - 0.5,
    );
    UnitQuaternion::from_scaled_axis(axis.normalize() * (rng.uniform() * 3.0))
}

const BONES: usize = 4;

mod skeleton;
use skeleton::skeleton;

fn xyzw(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let c = q.coords;
    [c.x as f32, c.y as f32, c.z as f32, c.w as f32]
}

/// A segment whose bones rotate from `start` at `rate_rad` per frame about
/// `axis`.
fn moving_segment(
    class: usize,
    frames: usize,
    start: &[UnitQuaternion<f64>; BONES],
    axis: Vector3<f64>,
    rate_rad: f64,
    affect: [f32; 3],
) -> PoolSegment {
    let rotations = (0..frames)
        .map(|f| {
            start
                .iter()
                .map(|s| {
                    xyzw(&(s * UnitQuaternion::from_scaled_axis(axis * (rate_rad * f as f64))))
                })
                .collect()
        })
        .collect();
    PoolSegment {
        class,
        session: "test".into(),
        start_frame: 0,
        mean_affect: affect,
        rotations,
    }
}

fn random_segment(rng: &mut SeededRng, class: usize, frames: usize) -> PoolSegment {
    let start = [(); BONES].map(|_| random_quaternion(rng));
    let axis = Vector3::new(rng.uniform(), rng.uniform(), rng.uniform() + 0.1).normalize();
    let affect = [(); 3].map(|_| (rng.uniform() * 2.0 - 1.0) as f32);
    moving_segment(class, frames, &start, axis, rng.uniform() * 0.1, affect)
}

/// `n` random segments of 2–21 frames, cycling through `classes` classes.
fn random_segments(rng: &mut SeededRng, n: usize, classes: usize) -> Vec<PoolSegment> {
    (0..n)
        .map(|i| {
            let frames = 2 + below(rng, 20);
            random_segment(rng, i % classes, frames)
        })
        .collect()
}

/// A random label of one of `classes` classes, 1–40 frames.
fn random_label(rng: &mut SeededRng, classes: usize) -> LabelTarget {
    LabelTarget {
        class: below(rng, classes),
        duration_frames: 1 + below(rng, 40),
        affect: [(); 3].map(|_| rng.uniform() * 2.0 - 1.0),
    }
}

fn pool_of(segments: &[PoolSegment]) -> UnitPool {
    UnitPool::new(segments, &skeleton(), DEFAULT_MAX_CANDIDATES_PER_CLASS).unwrap()
}

fn pose_angle(a: &Pose, b: &Pose) -> f64 {
    (0..BONES)
        .map(|i| geodesic_rad(&a[i], &b[i]))
        .fold(0.0, f64::max)
}

// ---- unit selection -------------------------------------------------------

#[test]
fn dp_equals_brute_force_on_tiny_pools() {
    let mut rng = SeededRng::new(0x9e37_79b9_7f4a_7c15);
    for trial in 0..60 {
        let classes = 3;
        let mut segments = Vec::new();
        for c in 0..classes {
            for _ in 0..2 + below(&mut rng, 3) {
                let frames = 1 + below(&mut rng, 30);
                segments.push(random_segment(&mut rng, c, frames));
            }
        }
        let pool = pool_of(&segments);
        let labels: Vec<LabelTarget> = (0..2 + below(&mut rng, 3))
            .map(|_| random_label(&mut rng, classes))
            .collect();
        let dp = select_units(&pool, &labels);
        // Every assignment, as a mixed-radix counter over candidate sets.
        let sets: Vec<&[usize]> = labels.iter().map(|l| pool.candidates(l.class)).collect();
        let total: usize = sets.iter().map(|s| s.len()).product();
        let (mut best, mut best_units) = (f64::INFINITY, Vec::new());
        for mut code in 0..total {
            let units: Vec<usize> = sets
                .iter()
                .map(|s| {
                    let u = s[code % s.len()];
                    code /= s.len();
                    u
                })
                .collect();
            let cost = sequence_cost(&pool, &labels, &units);
            if cost < best - 1e-12 {
                (best, best_units) = (cost, units);
            }
        }
        assert!(
            (dp.total_cost - best).abs() < 1e-9,
            "trial {trial}: dp {} brute {best}",
            dp.total_cost
        );
        assert_eq!(dp.units, best_units, "trial {trial}");
        assert!((sequence_cost(&pool, &labels, &dp.units) - dp.total_cost).abs() < 1e-9);
    }
}

#[test]
fn bounds_filled_up_front_select_what_lazy_bounds_select() {
    let mut rng = SeededRng::new(11);
    let segments = random_segments(&mut rng, 12, 4);
    let (lazy, filled) = (pool_of(&segments), pool_of(&segments));
    super::fill_transition_bounds(&filled);
    for _ in 0..20 {
        let labels: Vec<LabelTarget> = (0..2 + below(&mut rng, 5))
            .map(|_| random_label(&mut rng, 4))
            .collect();
        let (a, b) = (select_units(&lazy, &labels), select_units(&filled, &labels));
        assert_eq!(a.units, b.units);
        assert_eq!(a.total_cost.to_bits(), b.total_cost.to_bits());
    }
}

#[test]
fn streaming_step_is_the_dp_step_with_the_previous_unit_fixed() {
    let mut rng = SeededRng::new(7);
    let segments = random_segments(&mut rng, 8, 2);
    let pool = pool_of(&segments);
    let first = LabelTarget {
        class: 0,
        duration_frames: 10,
        affect: [0.1, 0.2, 0.3],
    };
    let second = LabelTarget {
        class: 1,
        duration_frames: 7,
        affect: [-0.5, 0.0, 0.4],
    };
    for &prev in pool.candidates(0) {
        let base = sequence_cost(&pool, &[first], &[prev]);
        let (unit, cost) = select_next(&pool, Some(prev), &second);
        let (want_unit, want_cost) = pool
            .candidates(1)
            .iter()
            .map(|&n| (n, sequence_cost(&pool, &[first, second], &[prev, n]) - base))
            .fold((0, f64::INFINITY), |b, x| if x.1 < b.1 { x } else { b });
        assert_eq!(unit, want_unit);
        assert!((cost - want_cost).abs() < 1e-9);
    }
}

#[test]
fn duration_and_affect_pick_the_matching_unit() {
    let still = [UnitQuaternion::identity(); BONES];
    let z = Vector3::z();
    let segments = vec![
        moving_segment(0, 10, &still, z, 0.0, [0.9, 0.9, 0.9]),
        moving_segment(0, 40, &still, z, 0.0, [0.9, 0.9, 0.9]),
        moving_segment(0, 40, &still, z, 0.0, [-0.9, -0.9, -0.9]),
    ];
    let pool = pool_of(&segments);
    let target = |affect| LabelTarget {
        class: 0,
        duration_frames: 38,
        affect,
    };
    assert_eq!(select_units(&pool, &[target([0.8; 3])]).units, vec![1]);
    assert_eq!(select_units(&pool, &[target([-0.8; 3])]).units, vec![2]);
}

// ---- resampling -------------------------------------------------------------

#[test]
fn resampling_hits_first_and_last_poses_and_stays_unit() {
    let mut rng = SeededRng::new(11);
    let segments: Vec<PoolSegment> = (0..4)
        .map(|_| {
            let frames = 1 + below(&mut rng, 25);
            random_segment(&mut rng, 0, frames)
        })
        .collect();
    let pool = pool_of(&segments);
    for unit in 0..pool.len() {
        for d in [1, 2, 3, 7, 33, 90] {
            let poses = resample(&pool, unit, d);
            assert_eq!(poses.len(), d);
            assert_eq!(&poses[0][..BONES], pool.start_pose(unit));
            if d > 1 {
                assert_eq!(&poses[d - 1][..BONES], pool.end_pose(unit));
            }
            for p in &poses {
                for q in &p[..BONES] {
                    assert!((q.coords.norm() - 1.0).abs() < 1e-12);
                }
            }
        }
    }
}

#[test]
fn constant_rate_rotation_resampled_to_twice_its_length_keeps_constant_speed() {
    let mut rng = SeededRng::new(3);
    let start = [(); BONES].map(|_| random_quaternion(&mut rng));
    let rate_rad = 6f64.to_radians();
    let n = 11;
    let pool = pool_of(&[moving_segment(
        0,
        n,
        &start,
        Vector3::y(),
        rate_rad,
        [0.0; 3],
    )]);
    let poses = resample(&pool, 0, 2 * n);
    let want = rate_rad * (n - 1) as f64 / (2 * n - 1) as f64;
    for w in poses.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]).take(BONES) {
            let step = geodesic_rad(a, b);
            assert!((step - want).abs() < 1e-6, "{step} vs {want}");
        }
    }
    assert_eq!(phase_at(2 * n - 1, 2 * n, n), (n - 1) as f64);
}

/// What the animators play of `unit` over a `d`-frame segment.
fn played(pool: &UnitPool, unit: usize, d: usize) -> Vec<Pose> {
    let n = pool.duration_frames(unit);
    (0..d)
        .map(|k| {
            let mut pose = identity_pose();
            sample_into(pool, unit, play_phase(k, d, n), &mut pose);
            pose
        })
        .collect()
}

#[test]
fn playback_keeps_near_the_recorded_speed_and_holds_the_end() {
    // (segment frames, unit frames) → phase per frame and where it ends.
    for (d, n, rate) in [
        (20, 20, 1.0),
        (10, 40, 1.25),
        (40, 10, 0.8),
        (30, 25, 24.0 / 29.0),
    ] {
        let last = (n - 1) as f64;
        for k in 0..d {
            let want = (k as f64 * rate).min(last);
            assert!((play_phase(k, d, n) - want).abs() < 1e-12, "{d} {n} {k}");
        }
    }
    assert_eq!(play_phase(0, 1, 5), 0.0);
    assert_eq!(play_phase(39, 40, 10), 9.0);
}

// ---- smoothing and rest -------------------------------------------------------

/// Two units far apart: class 0 near the identity (and the calmer, so the
/// rest pose), class 1 rotated ~150°.
fn far_apart_pool() -> UnitPool {
    let a = [UnitQuaternion::identity(); BONES];
    let b = [UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 150f64.to_radians())); BONES];
    pool_of(&[
        moving_segment(0, 30, &a, Vector3::x(), 0.005, [0.0; 3]),
        moving_segment(1, 30, &b, Vector3::x(), 0.01, [0.0; 3]),
    ])
}

#[test]
fn boundary_blend_bounds_the_jump_that_the_raw_sequence_has() {
    let pool = far_apart_pool();
    let segments = [
        Segment {
            class: 0,
            start_frame: 0,
            duration_frames: 40,
        },
        Segment {
            class: 1,
            start_frame: 40,
            duration_frames: 40,
        },
    ];
    let frames = 80;
    let anim = animate_offline(
        &pool,
        &segments,
        &vec![[0.0; 3]; frames],
        &vec![true; frames],
    )
    .unwrap();
    assert_eq!(anim.poses.len(), frames);
    let raw: Vec<Pose> = played(&pool, 0, 40)
        .into_iter()
        .chain(played(&pool, 1, 40))
        .collect();
    let raw_jump = pose_angle(&raw[39], &raw[40]);
    assert!(raw_jump > 140f64.to_radians(), "raw jump {raw_jump}");
    // Bound (smooth.rs): the source's own step + the largest weight drop ·
    // gap.
    let source_step = (0..frames - 1)
        .map(|k| pose_angle(&raw[k], &raw[k + 1]))
        .filter(|&s| s < 1.0)
        .fold(0.0, f64::max);
    let gap = pose_angle(&anim.poses[39], &raw[40]);
    let bound = source_step + BlendWindow::BOUNDARY.max_weight_step() * gap + 1e-9;
    let max_jump = (39..frames - 1)
        .map(|k| pose_angle(&anim.poses[k], &anim.poses[k + 1]))
        .fold(0.0, f64::max);
    assert!(max_jump <= bound, "jump {max_jump} > bound {bound}");
    assert!(max_jump < 0.3 * raw_jump);
    // And the speed limit.
    let max_step = (MAX_JOINT_SPEED_DEG_PER_S * 0.025).to_radians();
    assert!(max_jump <= max_step + 1e-9, "jump {max_jump} > {max_step}");
    // After the window the output is the unit itself.
    let settled = 40 + BlendWindow::BOUNDARY.frames();
    assert!(pose_angle(&anim.poses[settled], &raw[settled]) < 1e-12);
}

#[test]
fn window_weights_fall_from_one_to_zero_and_match_the_documented_numbers() {
    for (w, frames, step) in [
        (BlendWindow::BOUNDARY, 24, 0.078),
        (BlendWindow::REST, 32, 0.058),
    ] {
        assert_eq!(w.weight(0), 1.0);
        assert_eq!(w.frames(), frames);
        assert_eq!(w.weight(frames), 0.0);
        assert!(w.weight(frames - 1) > 0.0);
        for k in 0..frames {
            assert!(w.weight(k + 1) < w.weight(k));
        }
        assert!(
            (w.max_weight_step() - step).abs() < 5e-4,
            "{}",
            w.max_weight_step()
        );
    }
}

#[test]
fn silence_settles_to_the_rest_pose_monotonically() {
    let pool = Arc::new(far_apart_pool());
    let rest = *pool.rest_pose();
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let speak = |class, remaining, active| AnimatorInput {
        class,
        remaining_frames: remaining,
        speech_active: active,
        affect: [0.0; 3],
    };
    for k in 0..30 {
        anim.push(&speak(1, 29.0 - k as f64, true)).unwrap();
    }
    let before = *anim.pose();
    let start_angle = pose_angle(&before, &rest);
    assert!(start_angle > 1.0);
    let mut prev = start_angle;
    let settle = BlendWindow::REST.frames();
    let max_step = (MAX_JOINT_SPEED_DEG_PER_S * 0.025).to_radians();
    for k in 0..settle + 10 {
        let pose = *anim.push(&speak(1, 0.0, false)).unwrap();
        for b in 0..BONES {
            // Each bone on the geodesic towards rest: the blend leaves it
            // `was · w(j)` from rest at frame j, and the speed limit lets it
            // close at most `max_step` a frame behind that, so after frame k
            // it is max over j ≤ k of `was · w(j) − (k − j) · max_step`.
            let from_rest = geodesic_rad(&pose[b], &rest[b]);
            let was = geodesic_rad(&before[b], &rest[b]);
            let want = (0..=k + 1)
                .map(|j| was * BlendWindow::REST.weight(j) - (k + 1 - j) as f64 * max_step)
                .fold(0.0, f64::max);
            assert!(
                (from_rest - want).abs() < 1e-9,
                "frame {k}: {from_rest} vs {want}"
            );
        }
        let angle = pose_angle(&pose, &rest);
        assert!(angle <= prev + 1e-12, "frame {k}: {angle} > {prev}");
        prev = angle;
        if k + 1 >= settle {
            assert!(angle < 1e-12, "not at rest after {settle} frames");
        }
    }
}

#[test]
fn rest_pose_is_the_mean_start_pose_of_the_calmest_class() {
    let still = UnitQuaternion::from_scaled_axis(Vector3::new(0.2, 0.0, 0.1));
    let busy = [UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 1.0, 0.0)); BONES];
    let pool = pool_of(&[
        moving_segment(0, 20, &busy, Vector3::x(), 0.2, [0.0; 3]),
        moving_segment(1, 20, &[still; BONES], Vector3::x(), 0.001, [0.0; 3]),
        moving_segment(1, 20, &[still; BONES], Vector3::x(), 0.001, [0.0; 3]),
    ]);
    for b in 0..BONES {
        assert!(geodesic_rad(&pool.rest_pose()[b], &still) < 1e-6);
    }
}

// ---- streaming ------------------------------------------------------------------

#[test]
fn streaming_with_exact_predictions_equals_offline() {
    let mut rng = SeededRng::new(5);
    let segments: Vec<PoolSegment> = (0..3)
        .map(|c| {
            let frames = 5 + below(&mut rng, 30);
            random_segment(&mut rng, c, frames)
        })
        .collect();
    let pool = Arc::new(pool_of(&segments));
    // (1, 90) outlasts every unit at the slowest playback: units chain.
    let decoded: Vec<Segment> = [(0, 17), (2, 9), (1, 30), (0, 12), (1, 90)]
        .iter()
        .scan(0, |start, &(class, d)| {
            let s = Segment {
                class,
                start_frame: *start,
                duration_frames: d,
            };
            *start += d;
            Some(s)
        })
        .collect();
    let frames: usize = decoded.iter().map(|s| s.duration_frames).sum();
    let active: Vec<bool> = (0..frames).map(|k| !(30..40).contains(&k)).collect();
    let offline = animate_offline(&pool, &decoded, &vec![[0.0; 3]; frames], &active).unwrap();
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let mut k = 0;
    for s in &decoded {
        for i in 0..s.duration_frames {
            let pose = anim
                .push(&AnimatorInput {
                    class: s.class,
                    remaining_frames: (s.duration_frames - 1 - i) as f64,
                    speech_active: active[k],
                    affect: [0.0; 3],
                })
                .unwrap();
            assert!(pose_angle(pose, &offline.poses[k]) < 1e-9, "frame {k}");
            k += 1;
        }
    }
    assert_eq!(anim.frames(), frames as u64);
}

/// A segment far longer than its units is played by one unit after
/// another of its class, not by one unit and a frozen last pose: the arms
/// stand still for fewer than `CHAIN_MIN_FRAMES` frames at a time (only the
/// segment's tail, too short for another unit, holds), offline and
/// streaming alike.
#[test]
fn a_long_segment_chains_units_of_its_class_instead_of_freezing() {
    let start = [UnitQuaternion::identity(); BONES];
    let pool = Arc::new(pool_of(&[
        moving_segment(0, 20, &start, Vector3::x(), 0.05, [0.0; 3]),
        moving_segment(0, 20, &start, Vector3::y(), 0.05, [0.0; 3]),
        moving_segment(1, 20, &start, Vector3::z(), 0.05, [0.0; 3]),
    ]));
    let frames = 120;
    let decoded = [Segment {
        class: 0,
        start_frame: 0,
        duration_frames: frames,
    }];
    let offline = animate_offline(&pool, &decoded, &vec![[0.0; 3]; frames], &[true; 120]).unwrap();
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let streamed: Vec<Pose> = (0..frames)
        .map(|k| {
            *anim
                .push(&AnimatorInput {
                    class: 0,
                    remaining_frames: (frames - 1 - k) as f64,
                    speech_active: true,
                    affect: [0.0; 3],
                })
                .unwrap()
        })
        .collect();
    for poses in [&offline.poses, &streamed] {
        let mut still = 0;
        let mut longest = 0;
        for w in poses.windows(2) {
            still = if pose_angle(&w[0], &w[1]) < 1e-9 {
                still + 1
            } else {
                0
            };
            longest = longest.max(still);
        }
        assert!(longest < super::resample::CHAIN_MIN_FRAMES, "{longest}");
    }
    for (k, (a, b)) in offline.poses.iter().zip(&streamed).enumerate() {
        assert!(pose_angle(a, b) < 1e-9, "frame {k}");
    }
}

#[test]
fn retiming_changes_speed_not_pose() {
    let start = [UnitQuaternion::identity(); BONES];
    let rate_rad = 0.05;
    let n = 41;
    let pool = Arc::new(pool_of(&[moving_segment(
        0,
        n,
        &start,
        Vector3::z(),
        rate_rad,
        [0.0; 3],
    )]));
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let input = |remaining| AnimatorInput {
        class: 0,
        remaining_frames: remaining,
        speech_active: true,
        affect: [0.0; 3],
    };
    // Predicted 40 frames for 10 frames, then 20 in all (10 remaining at
    // frame 10): the unit speeds up from where it is, to at most 1.25× its
    // own speed, and so does not reach its end by frame 19.
    let mut poses = Vec::new();
    for k in 0..10 {
        poses.push(*anim.push(&input(39.0 - k as f64)).unwrap());
    }
    for k in 10..20 {
        poses.push(*anim.push(&input(19.0 - k as f64)).unwrap());
    }
    // The rest pose is the unit's start, so there is no blend: every step is
    // a steady source speed, (n−1)/39 frames per frame before, then the
    // capped rate after (to f32 precision of the pool's quaternions).
    let before = pose_angle(&poses[8], &poses[9]);
    let across = pose_angle(&poses[9], &poses[10]);
    let want_after = MAX_PLAYBACK_RATE * rate_rad;
    assert!((before - rate_rad * (n - 1) as f64 / 39.0).abs() < 1e-6);
    assert!(
        (across - want_after).abs() < 1e-6,
        "{across} vs {want_after}"
    );
    let phase_19 = 9.0 * (n - 1) as f64 / 39.0 + 10.0 * MAX_PLAYBACK_RATE;
    let mut want = identity_pose();
    sample_into(&pool, 0, phase_19, &mut want);
    assert!(pose_angle(&poses[19], &want) < 1e-9);
    // A long prediction slows the unit to no less than 0.8× its speed.
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let slow: Vec<Pose> = (0..5)
        .map(|k| *anim.push(&input(400.0 - k as f64)).unwrap())
        .collect();
    let step = pose_angle(&slow[3], &slow[4]);
    assert!((step - MIN_PLAYBACK_RATE * rate_rad).abs() < 1e-6, "{step}");
    // A prediction that collapses to 0 mid-unit speeds up, capped; no leap.
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let mut last = *anim.pose();
    for k in 0..30 {
        let remaining = if k < 15 { 39.0 - k as f64 } else { 0.0 };
        let pose = *anim.push(&input(remaining)).unwrap();
        if k > 12 {
            let step = pose_angle(&last, &pose);
            assert!(
                step <= MAX_PLAYBACK_RATE * rate_rad + 1e-6,
                "frame {k}: {step}"
            );
        }
        last = pose;
    }
}

#[test]
fn predicted_remaining_follows_the_decoders_partial_path() {
    let committed = Committed {
        frame: 90,
        class: 2,
    };
    // The open segment began at frame 81 (elapsed 20 at frame 100): it holds
    // the committed frame, which has 10 + 5.5 frames after it.
    let same = Provisional {
        class: 2,
        elapsed_frames: 20,
        expected_remaining_frames: 5.5,
    };
    assert_eq!(predicted_remaining_frames(committed, &same, 100), 15.5);
    // The open segment began at frame 97: the committed one ends at 96.
    let other = Provisional {
        class: 4,
        elapsed_frames: 4,
        expected_remaining_frames: 30.0,
    };
    assert_eq!(predicted_remaining_frames(committed, &other, 100), 6.0);
}

// ---- bad input --------------------------------------------------------------------

#[test]
fn bad_pools_are_errors_not_panics() {
    let sk = skeleton();
    assert_eq!(
        UnitPool::new(&[], &sk, 8).unwrap_err(),
        AnimationError::EmptyPool
    );
    let mut empty = random_segment(&mut SeededRng::new(1), 0, 3);
    empty.rotations.clear();
    assert_eq!(
        UnitPool::new(std::slice::from_ref(&empty), &sk, 8).unwrap_err(),
        AnimationError::EmptyPool
    );
    let mut short = random_segment(&mut SeededRng::new(1), 0, 3);
    short.rotations[1].pop();
    assert!(matches!(
        UnitPool::new(&[short], &sk, 8),
        Err(AnimationError::BoneCount { frame: 1, .. })
    ));
    let mut nan = random_segment(&mut SeededRng::new(1), 0, 3);
    nan.rotations[2][0] = [f32::NAN, 0.0, 0.0, 1.0];
    assert!(matches!(
        UnitPool::new(&[nan], &sk, 8),
        Err(AnimationError::BadRotation {
            frame: 2,
            bone: 0,
            ..
        })
    ));
    let mut no_bones = sk.clone();
    no_bones.arm_bones.clear();
    assert_eq!(
        UnitPool::new(
            &[random_segment(&mut SeededRng::new(1), 0, 3)],
            &no_bones,
            8
        )
        .unwrap_err(),
        AnimationError::NoBones
    );
}

#[test]
fn unknown_and_empty_classes_fall_back_to_the_nearest_class_with_units() {
    let mut rng = SeededRng::new(9);
    let pool = pool_of(&[
        random_segment(&mut rng, 1, 5),
        random_segment(&mut rng, 4, 5),
    ]);
    assert_eq!(pool.resolve_class(0), 1);
    assert_eq!(pool.resolve_class(2), 1);
    assert_eq!(pool.resolve_class(3), 4);
    assert_eq!(pool.resolve_class(1000), 4);
    let labels = [1000, 0, 3].map(|class| LabelTarget {
        class,
        duration_frames: 5,
        affect: [0.0; 3],
    });
    assert_eq!(select_units(&pool, &labels).units, vec![1, 0, 1]);
    let mut anim = StreamingAnimator::new(Arc::new(pool));
    let pose = anim
        .push(&AnimatorInput {
            class: usize::MAX,
            remaining_frames: 1e300,
            speech_active: true,
            affect: [0.0; 3],
        })
        .unwrap();
    assert!(pose.iter().all(|q| q.coords.iter().all(|v| v.is_finite())));
}

#[test]
fn bad_animator_and_offline_input_is_refused() {
    let pool = Arc::new(far_apart_pool());
    let mut anim = StreamingAnimator::new(Arc::clone(&pool));
    let bad = AnimatorInput {
        class: 0,
        remaining_frames: f64::NAN,
        speech_active: true,
        affect: [0.0; 3],
    };
    assert!(anim.push(&bad).is_err());
    let bad_affect = AnimatorInput {
        remaining_frames: 3.0,
        affect: [f64::INFINITY, 0.0, 0.0],
        ..bad
    };
    assert!(anim.push(&bad_affect).is_err());
    assert_eq!(anim.frames(), 0);
    let gap = [
        Segment {
            class: 0,
            start_frame: 0,
            duration_frames: 5,
        },
        Segment {
            class: 1,
            start_frame: 6,
            duration_frames: 5,
        },
    ];
    assert!(matches!(
        animate_offline(&pool, &gap, &[[0.0; 3]; 11], &[true; 11]),
        Err(AnimationError::BadSegments { index: 1, .. })
    ));
    let ok = &gap[..1];
    assert!(matches!(
        animate_offline(&pool, ok, &[[0.0; 3]; 4], &[true; 5]),
        Err(AnimationError::FrameCount { what: "affect", .. })
    ));
    assert!(animate_offline(&pool, ok, &[[f32::NAN; 3]; 5], &[true; 5]).is_err());
    let empty = animate_offline(&pool, &[], &[], &[]).unwrap();
    assert!(empty.poses.is_empty());
}

// ---- frame -----------------------------------------------------------------------

#[test]
fn frame_fills_in_place_and_serialises_with_the_wire_names() {
    let sk = skeleton();
    let mut frame = Frame::new(&sk).unwrap();
    let mut pose = identity_pose();
    let q = crate::mocap::EulerOrder::ZXY.to_quaternion([0.3, -0.2, 1.0]);
    pose[1] = UnitQuaternion::new_unchecked(-q.into_inner());
    frame.fill(7, 3, &pose);
    assert_eq!(frame.seq, 7);
    assert!((frame.t_s - 0.2).abs() < 1e-12);
    let b = &frame.bones[1];
    assert_eq!(
        (b.vrm_name, b.joint.as_str()),
        ("leftLowerArm", "LeftForeArm")
    );
    assert!(b.rotation_xyzw[3] >= 0.0);
    let want = [0.3f32, -0.2, 1.0].map(f32::to_degrees);
    for (got, want) in b.euler_deg.iter().zip(want) {
        assert!((got - want).abs() < 1e-3);
    }
    let json: serde_json::Value = serde_json::to_value(&frame).unwrap();
    assert_eq!(json["type"], "frame");
    assert_eq!(json["seq"], 7);
    assert_eq!(json["class"], 3);
    assert!((json["t"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    assert_eq!(json["bones"].as_object().unwrap().len(), BONES);
    assert_eq!(
        json["bones"]["leftUpperArm"],
        serde_json::json!([0.0, 0.0, 0.0, 1.0])
    );
    assert_eq!(json["euler"]["LeftForeArm"].as_array().unwrap().len(), 3);
    // The time as the decimal it is (frame 2's product is 0.07500000000000001).
    frame.fill(2, 3, &pose);
    let text = serde_json::to_string(&frame).unwrap();
    assert!(text.contains(r#""t":0.075,"#), "{text}");
    let mut no_rot = sk.clone();
    no_rot.joints[2].channels = vec!["Xrotation".into()];
    assert!(matches!(
        Frame::new(&no_rot),
        Err(AnimationError::NoRotationChannels { .. })
    ));
    let mut bad_joint = sk;
    bad_joint.arm_bones[0].1 = 99;
    assert!(matches!(
        Frame::new(&bad_joint),
        Err(AnimationError::BadJoint { .. })
    ));
}
