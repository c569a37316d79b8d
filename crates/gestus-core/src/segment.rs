//! The gesture segment, the unit both sides of the crate speak in: clustering
//! produces segments, and the HSMM's durations, transitions and emissions are
//! trained on them.

/// One gesture segment: frames `start_frame..end_frame` of session `session`
/// belong to gesture class `class`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GestureSegment {
    /// Index of the session in the input.
    pub session: usize,
    /// First frame (40 fps clock) of the segment.
    pub start_frame: usize,
    /// One past the last frame.
    pub end_frame: usize,
    /// Gesture class, `0..M`.
    pub class: usize,
}

impl GestureSegment {
    /// Length in frames.
    pub fn duration_frames(&self) -> usize {
        self.end_frame - self.start_frame
    }
}
