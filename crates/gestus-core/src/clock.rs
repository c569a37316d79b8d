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

/// A time as the wire protocol and the files write it: to the microsecond,
/// so that frame 2's centre reads `0.075`, not the product's
/// `0.07500000000000001`. Output only: computations keep the exact value.
pub fn shown_s(t_s: f64) -> f64 {
    (t_s * 1e6).round() / 1e6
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

    /// Regression: frame 2's `t` was written `0.07500000000000001`.
    #[test]
    fn times_are_shown_as_the_decimals_they_are() {
        assert_eq!(frame_centre_s(2).to_string(), "0.07500000000000001");
        assert_eq!(shown_s(frame_centre_s(2)).to_string(), "0.075");
        for k in 0..100_000u64 {
            let shown = shown_s(frame_centre_s(k)).to_string();
            let want = format!("{}", (k + 1) as f64 / 40.0);
            assert_eq!(shown, want, "frame {k}");
        }
    }
}
