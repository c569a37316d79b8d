//! The frame clock every stage speaks (DESIGN.md): 40 frames per second, hop
//! 25 ms, frame `k` is the 50 ms analysis window `[0.025·k, 0.025·k + 0.05)` s
//! centred at `t_k = 0.025·(k + 1)` s. The decoder's duration bin δ (paper
//! eq. 1) is one frame.

/// Frames per second.
pub const FPS: u32 = 40;
/// The hop between frames, in seconds.
pub const HOP_S: f64 = 0.025;
/// The analysis window, in seconds.
pub const WINDOW_S: f64 = 0.05;

/// The centre of frame `k`, in seconds of audio time.
pub fn frame_centre_s(k: u64) -> f64 {
    HOP_S * (k + 1) as f64
}

/// How many frames `duration_s` of audio has: one per full 25 ms hop.
pub fn frames_in(duration_s: f64) -> u64 {
    (duration_s / HOP_S + 1e-9).floor() as u64
}
