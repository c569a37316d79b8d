//! Fixed-lag Viterbi over pitch candidates: the path cost of Boersma (1993,
//! eq. 27) — candidate strengths, minus an octave-jump cost proportional to
//! |log2(f₁/f₂)| and a voiced/unvoiced cost at each voicing change, both
//! scaled by Praat's time-step correction `0.01 s / hop` — maximised over a
//! window of `lag_frames` frames instead of the whole file.
//!
//! Frame `t − lag` is committed when frame `t` arrives, by tracing the best
//! path ending at `t` back `lag` steps: the look-ahead is what lets the
//! tracker reject an octave jump that the following frames do not confirm.
//! With a lag at least the stream length the result is the global Viterbi
//! path. Memory is a ring of `lag + 1` frames, allocated in `new`.
//!
//! Delay: `lag_frames` frames. Written by hand: it is this tracker's own DP.

use super::pitch::{Candidate, FrameAnalysis, MAX_CANDIDATES};
use super::ProsodyParams;

const STATES: usize = MAX_CANDIDATES + 1;

#[derive(Clone, Copy, Default)]
struct Slot {
    analysis: FrameAnalysis,
    score: [f32; STATES],
    back: [u8; STATES],
}

/// The tracker's decision for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    pub frame: u64,
    pub chosen: Candidate,
    pub intensity_db: f32,
    pub peak_r: f32,
}

pub struct PitchTracker {
    lag_frames: usize,
    ring: Vec<Slot>,
    /// Frames pushed so far.
    pushed: u64,
    octave_jump_cost: f32,
    voiced_unvoiced_cost: f32,
}

impl PitchTracker {
    pub fn new(params: &ProsodyParams, hop_s: f32) -> Self {
        let correction = 0.01 / hop_s;
        PitchTracker {
            lag_frames: params.tracker_lag_frames,
            ring: vec![Slot::default(); params.tracker_lag_frames + 1],
            pushed: 0,
            octave_jump_cost: params.octave_jump_cost * correction,
            voiced_unvoiced_cost: params.voiced_unvoiced_cost * correction,
        }
    }

    pub fn lag_frames(&self) -> usize {
        self.lag_frames
    }

    pub fn reset(&mut self) {
        self.pushed = 0;
    }

    fn transition_cost(&self, from: &Candidate, to: &Candidate) -> f32 {
        match (from.f0_hz > 0.0, to.f0_hz > 0.0) {
            (false, false) => 0.0,
            (true, true) => self.octave_jump_cost * (from.f0_hz / to.f0_hz).log2().abs(),
            _ => self.voiced_unvoiced_cost,
        }
    }

    /// Adds a frame; returns the decision for frame `pushed − lag` once the
    /// look-ahead is full.
    pub fn push(&mut self, analysis: &FrameAnalysis) -> Option<Decision> {
        let len = self.ring.len();
        let idx = (self.pushed % len as u64) as usize;
        let mut slot = Slot {
            analysis: *analysis,
            score: [f32::NEG_INFINITY; STATES],
            back: [0; STATES],
        };
        if self.pushed == 0 {
            for j in 0..analysis.n_candidates {
                slot.score[j] = analysis.candidates[j].strength;
            }
        } else {
            let prev = &self.ring[(idx + len - 1) % len];
            let mut best_total = f32::NEG_INFINITY;
            for j in 0..analysis.n_candidates {
                let to = &analysis.candidates[j];
                let (mut best, mut arg) = (f32::NEG_INFINITY, 0u8);
                for i in 0..prev.analysis.n_candidates {
                    let s = prev.score[i] - self.transition_cost(&prev.analysis.candidates[i], to);
                    if s > best {
                        best = s;
                        arg = i as u8;
                    }
                }
                slot.score[j] = best + to.strength;
                slot.back[j] = arg;
                best_total = best_total.max(slot.score[j]);
            }
            // Keep the scores near zero: only differences matter.
            for s in slot.score[..analysis.n_candidates].iter_mut() {
                *s -= best_total;
            }
        }
        self.ring[idx] = slot;
        self.pushed += 1;
        if self.pushed as usize > self.lag_frames {
            Some(self.trace(self.lag_frames))
        } else {
            None
        }
    }

    /// The best path from the newest frame back `steps` frames: the decision
    /// there.
    fn trace(&self, steps: usize) -> Decision {
        let len = self.ring.len();
        let mut idx = ((self.pushed - 1) % len as u64) as usize;
        let newest = &self.ring[idx];
        let mut state = (0..newest.analysis.n_candidates)
            .max_by(|&a, &b| newest.score[a].total_cmp(&newest.score[b]))
            .unwrap_or(0);
        for _ in 0..steps {
            state = self.ring[idx].back[state] as usize;
            idx = (idx + len - 1) % len;
        }
        let slot = &self.ring[idx];
        Decision {
            frame: self.pushed - 1 - steps as u64,
            chosen: slot.analysis.candidates[state],
            intensity_db: slot.analysis.intensity_db,
            peak_r: slot.analysis.peak_r,
        }
    }

    /// Ends the stream: the decisions still inside the look-ahead, oldest
    /// first, all on the one best path ending at the last frame.
    pub fn flush(&mut self, emit: &mut impl FnMut(Decision)) {
        let pending = (self.pushed as usize).min(self.lag_frames);
        for steps in (0..pending).rev() {
            emit(self.trace(steps));
        }
        self.pushed = 0;
    }
}
