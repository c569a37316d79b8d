//! Zero heap allocations per frame: a counting global allocator watches the
//! streaming animator and the output frame over a minute of frames with
//! changing classes, changing duration predictions and silences.

use std::sync::Arc;

use gestus_core::animation::{AnimatorInput, Frame, StreamingAnimator, UnitPool};
use gestus_core::mocap::ArmBone;
use gestus_core::model::{JointSpec, PoolSegment, SkeletonSpec};

use crate::counting_alloc::allocations_in;

#[path = "../../crates/gestus-core/src/animation/tests/skeleton.rs"]
mod skeleton;
use skeleton::skeleton;

/// Segment `i` of class `i % 5`, rotating about a class-dependent axis.
fn segment(i: usize) -> PoolSegment {
    let frames = 10 + (i * 7) % 50;
    let rotations = (0..frames)
        .map(|f| {
            (0..4)
                .map(|b| {
                    let half = 0.5 * (0.02 * f as f32 + 0.3 * b as f32 + 0.1 * i as f32);
                    let (s, c) = half.sin_cos();
                    match i % 3 {
                        0 => [s, 0.0, 0.0, c],
                        1 => [0.0, s, 0.0, c],
                        _ => [0.0, 0.0, s, c],
                    }
                })
                .collect()
        })
        .collect();
    PoolSegment {
        class: i % 5,
        session: "s".into(),
        start_frame: 0,
        mean_affect: [0.1 * (i % 7) as f32 - 0.3, 0.0, 0.2],
        rotations,
    }
}

#[test]
fn no_allocation_per_frame() {
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 64]))),
        1
    );
    let sk = skeleton();
    let pool: Vec<PoolSegment> = (0..60).map(segment).collect();
    let pool = Arc::new(UnitPool::new(&pool, &sk, 64).unwrap());
    let mut animator = StreamingAnimator::new(Arc::clone(&pool));
    let mut frame = Frame::new(&sk).unwrap();
    let frames = 2400u64;
    let mut checksum = 0.0f32;
    let allocations = allocations_in(|| {
        let (mut class, mut left) = (0usize, 0usize);
        for k in 0..frames {
            if left == 0 {
                class = (class + 3) % 6; // class 5 has no units: the fallback
                left = 5 + (k as usize * 13) % 60;
            }
            left -= 1;
            // The prediction wanders around the truth, as a decoder's does.
            let remaining = left as f64 * (1.0 + 0.3 * ((k as f64) * 0.1).sin());
            let input = AnimatorInput {
                class,
                remaining_frames: remaining,
                speech_active: (k / 200) % 4 != 3,
                affect: [((k as f64) * 0.01).sin(), 0.0, 0.1],
            };
            if k == 1200 {
                animator.reset();
            }
            let pose = animator.push(&input).unwrap();
            frame.fill(k, class, pose);
            checksum += frame.bones[0].rotation_xyzw[0];
        }
    });
    assert_eq!(allocations, 0, "allocations over {frames} frames");
    assert!(checksum.is_finite());
    assert_eq!(animator.frames(), frames - 1200);
}
