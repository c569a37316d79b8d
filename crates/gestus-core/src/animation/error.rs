//! Why the animation stage cannot run on its input.

use super::pose::MAX_BONES;

/// Why the animation stage cannot run on its input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AnimationError {
    #[error("animation: the gesture pool has no usable segment (every segment is empty, or the pool is)")]
    EmptyPool,
    #[error("animation: the skeleton animates {got} arm bones; at most {MAX_BONES} are supported")]
    TooManyBones { got: usize },
    #[error("animation: the skeleton has no arm bones")]
    NoBones,
    #[error("animation: pool segment {segment} frame {frame} has {got} bone rotations, the skeleton has {want} arm bones")]
    BoneCount {
        segment: usize,
        frame: usize,
        got: usize,
        want: usize,
    },
    #[error("animation: pool segment {segment} frame {frame} bone {bone}: rotation {value:?} is not a finite non-zero quaternion")]
    BadRotation {
        segment: usize,
        frame: usize,
        bone: usize,
        value: [f32; 4],
    },
    #[error("animation: arm bone {bone} names joint {joint}, the skeleton has {joints} joints")]
    BadJoint {
        bone: usize,
        joint: usize,
        joints: usize,
    },
    #[error("animation: joint {joint} has no three rotation channels, so its Euler angles are undefined")]
    NoRotationChannels { joint: String },
    #[error("animation: {what} has {got} frames, the decoded segments cover {want}")]
    FrameCount {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("animation: segment {index} starts at frame {start_frame}, expected {expected} (segments must tile the frames in order), or has zero duration")]
    BadSegments {
        index: usize,
        start_frame: usize,
        expected: usize,
    },
    #[error("animation: {what} is not finite")]
    NotFinite { what: &'static str },
}
