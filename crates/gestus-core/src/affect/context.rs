//! What the SVRs see of the prosody stream ([`Context`], [`ContextWindow`])
//! and the causal smoothing of their output ([`Smoother`]).
//!
//! Delay: a causal window of W frames centres its statistics (W − 1)/2
//! frames back; the one-pole smoother adds `(1 − a)/a` frames (its group
//! delay at low frequency, `a = 1 − exp(−25 ms / τ)`: ≈ τ / 25 ms).

use serde::{Deserialize, Serialize};

/// The SVR input built from the stream of `f^p` vectors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Context {
    /// The frame's own 6-D `f^p` (the paper's input).
    Frame,
    /// The mean of `f^p` over the last `frames` frames (6-D).
    CausalMean { frames: usize },
    /// Mean and standard deviation of each `f^p` component over the last
    /// `frames` frames (12-D): the spread carries the voice's range and
    /// syllable rate, which the online normaliser leaves in place.
    CausalStats { frames: usize },
}

impl Context {
    /// Longest window accepted, frames (30 s).
    pub const MAX_FRAMES: usize = 1200;

    /// SVR input dimension.
    pub fn dims(&self) -> usize {
        match self {
            Context::Frame | Context::CausalMean { .. } => 6,
            Context::CausalStats { .. } => 12,
        }
    }

    /// Frames in the window (1 for [`Context::Frame`]).
    pub fn frames(&self) -> usize {
        match *self {
            Context::Frame => 1,
            Context::CausalMean { frames } | Context::CausalStats { frames } => frames,
        }
    }

    /// Why the window length is out of range, if it is.
    pub fn problem(&self) -> Option<String> {
        let w = self.frames();
        (!(1..=Self::MAX_FRAMES).contains(&w))
            .then(|| format!("window of {w} frames: must be 1 to {}", Self::MAX_FRAMES))
    }
}

/// The last W frames of `f^p` and the SVR input they make. Allocates in
/// `new` only.
#[derive(Clone, Debug)]
pub struct ContextWindow {
    context: Context,
    ring: Vec<[f64; 6]>,
    next: usize,
    filled: usize,
}

impl ContextWindow {
    pub fn new(context: Context) -> Self {
        ContextWindow {
            context,
            ring: vec![[0.0; 6]; context.frames().max(1)],
            next: 0,
            filled: 0,
        }
    }

    /// Adds a frame and writes the SVR input (`context.dims()` values) to
    /// `out`. Until W frames have arrived the window is what has arrived.
    pub fn push(&mut self, features: &[f32; 6], out: &mut [f64]) {
        self.add(features);
        self.input(out);
    }

    /// Adds a frame without computing the input (a stream that evaluates
    /// the SVRs only on some frames skips the window sums on the others).
    pub fn add(&mut self, features: &[f32; 6]) {
        let w = self.ring.len();
        self.ring[self.next] = features.map(f64::from);
        self.next = (self.next + 1) % w;
        self.filled = (self.filled + 1).min(w);
    }

    /// The SVR input after the frames added so far (at least one), written
    /// to `out`: exactly what [`ContextWindow::push`] of the latest frame
    /// wrote.
    pub fn input(&self, out: &mut [f64]) {
        if self.context == Context::Frame {
            let latest = (self.next + self.ring.len() - 1) % self.ring.len();
            out[..6].copy_from_slice(&self.ring[latest]);
            return;
        }
        // Summed afresh each time (W · 6 additions) so that no rounding
        // drift accumulates over a long stream.
        let mut sum = [0.0f64; 6];
        let mut sum_sq = [0.0f64; 6];
        for row in &self.ring[..self.filled] {
            for c in 0..6 {
                sum[c] += row[c];
                sum_sq[c] += row[c] * row[c];
            }
        }
        let n = self.filled as f64;
        for c in 0..6 {
            let mean = sum[c] / n;
            out[c] = mean;
            if let Context::CausalStats { .. } = self.context {
                out[6 + c] = (sum_sq[c] / n - mean * mean).max(0.0).sqrt();
            }
        }
    }

    pub fn reset(&mut self) {
        self.next = 0;
        self.filled = 0;
    }
}

/// One-pole low-pass `y_t = y_{t−1} + a (x_t − y_{t−1})`, started at the
/// first input; time constant 0 passes the input through.
#[derive(Clone, Debug)]
pub struct Smoother {
    a: f64,
    state: Option<[f64; 3]>,
}

impl Smoother {
    pub fn new(time_constant_s: f64) -> Self {
        let a = if time_constant_s > 0.0 {
            1.0 - (-crate::clock::HOP_S / time_constant_s).exp()
        } else {
            1.0
        };
        Smoother { a, state: None }
    }

    /// Group delay at low frequency, frames.
    pub fn delay_frames(&self) -> f64 {
        (1.0 - self.a) / self.a
    }

    pub fn push(&mut self, x: [f64; 3]) -> [f64; 3] {
        let y = match self.state {
            None => x,
            Some(s) => std::array::from_fn(|d| s[d] + self.a * (x[d] - s[d])),
        };
        self.state = Some(y);
        y
    }

    pub fn reset(&mut self) {
        self.state = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causal_window_gives_mean_and_spread_of_what_it_has_seen() {
        let mut w = ContextWindow::new(Context::CausalStats { frames: 2 });
        let mut out = [0.0; 12];
        w.push(&[1.0; 6], &mut out);
        assert_eq!(
            out,
            [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        w.push(&[3.0; 6], &mut out);
        assert_eq!(&out[..7], &[2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 1.0]);
        w.push(&[7.0; 6], &mut out);
        assert_eq!(&out[..7], &[5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 2.0]);
    }

    #[test]
    fn smoother_step_response_and_delay() {
        let mut s = Smoother::new(1.0);
        // 40 frames of τ = 1 s: the step reaches 1 − e⁻¹.
        s.push([0.0; 3]);
        let mut y = [0.0; 3];
        for _ in 0..40 {
            y = s.push([1.0; 3]);
        }
        assert!((y[0] - (1.0 - (-1.0f64).exp())).abs() < 1e-9);
        assert!(
            (s.delay_frames() - 39.5).abs() < 0.01,
            "{}",
            s.delay_frames()
        );
        assert_eq!(Smoother::new(0.0).delay_frames(), 0.0);
    }
}
