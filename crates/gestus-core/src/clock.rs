//! The frame clock every stage speaks: 40 frames per second, hop 25 ms,
//! frame `k` is the 50 ms analysis window `[0.025·k, 0.025·k + 0.05)` s
//! centred at `t_k = 0.025·(k + 1)` s. The decoder's duration bin δ (paper
//! eq. 1) is one frame.

/// Frames per second.
pub const FPS: u32 = 40;
/// The hop between frames, in seconds.
pub const HOP_S: f64 = 0.025;
/// The hop between frames, in whole milliseconds.
pub const HOP_MS: u64 = 25;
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

/// The frames that cover `ms` milliseconds, rounded up (a decoder lag of
/// 1 ms is one frame).
pub fn frames_for_ms(ms: u64) -> u64 {
    ms.div_ceil(HOP_MS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn milliseconds_round_up_to_whole_frames() {
        assert_eq!(frames_for_ms(0), 0);
        assert_eq!(frames_for_ms(1), 1);
        assert_eq!(frames_for_ms(25), 1);
        assert_eq!(frames_for_ms(26), 2);
        assert_eq!(frames_for_ms(1000), 40);
        assert_eq!(HOP_MS as f64, HOP_S * 1000.0);
        assert_eq!(u64::from(FPS) * HOP_MS, 1000);
    }
}
