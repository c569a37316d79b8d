//! Fixed-lag Viterbi over pitch candidates: the path cost of Boersma (1993,
//! eq. 27) — candidate strengths, minus an octave-jump cost proportional to
//! |log2(f₁/f₂)| and a voiced/unvoiced cost at each voicing change —
//! maximised over a window of `lag_frames` frames instead of the whole file.
//!
//! The costs are per transition between our 25 ms frames. Praat's (0.35 and
//! 0.14 per 10 ms, scaled by `0.01 s / time step`) would, scaled to a 25 ms
//! hop, make a one-frame octave excursion five times cheaper than at Praat's
//! usual 5 ms step; the defaults are 0.7 per octave and 0.14 per voicing
//! change, checked against Praat's pitch track.
//!
//! Frame `t − lag` is committed when frame `t` arrives, by tracing the best
//! path ending at `t` back `lag` steps: the look-ahead is what lets the
//! tracker reject an octave jump that the following frames do not confirm.
//! With a lag at least the stream length the result is the global Viterbi
//! path. Memory is a ring of `lag + 1` frames, allocated in `new`.
//!
//! Delay: `lag_frames` frames. Written by hand: it is this tracker's own DP.

use super::config::ProsodyParams;
use super::pitch::{Candidate, FrameAnalysis, MAX_CANDIDATES};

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
    pub fn new(params: &ProsodyParams) -> Self {
        PitchTracker {
            lag_frames: params.tracker_lag_frames,
            ring: vec![Slot::default(); params.tracker_lag_frames + 1],
            pushed: 0,
            octave_jump_cost: params.octave_jump_cost,
            voiced_unvoiced_cost: params.voiced_unvoiced_cost,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Random frames of 1 + up to 3 candidates.
    fn random_frames(seed: u64, n: usize) -> Vec<FrameAnalysis> {
        let mut rng = crate::rng::SeededRng::new(seed);
        let mut next = move || rng.uniform() as f32;
        (0..n)
            .map(|_| {
                let mut a = FrameAnalysis {
                    n_candidates: 1 + (next() * 3.99) as usize,
                    ..Default::default()
                };
                a.candidates[0].strength = next();
                for c in a.candidates[1..a.n_candidates].iter_mut() {
                    c.f0_hz = 60.0 * 10f32.powf(next());
                    c.strength = next() * 1.2;
                }
                a
            })
            .collect()
    }

    fn path_score(t: &PitchTracker, frames: &[FrameAnalysis], path: &[usize]) -> f32 {
        let mut s = frames[0].candidates[path[0]].strength;
        for k in 1..frames.len() {
            let (a, b) = (
                &frames[k - 1].candidates[path[k - 1]],
                &frames[k].candidates[path[k]],
            );
            s += b.strength - t.transition_cost(a, b);
        }
        s
    }

    /// The best path by enumerating every path.
    fn brute_force(t: &PitchTracker, frames: &[FrameAnalysis]) -> Vec<usize> {
        let mut best = (f32::NEG_INFINITY, vec![]);
        let total: usize = frames.iter().map(|f| f.n_candidates).product();
        for mut code in 0..total {
            let path: Vec<usize> = frames
                .iter()
                .map(|f| {
                    let c = code % f.n_candidates;
                    code /= f.n_candidates;
                    c
                })
                .collect();
            let s = path_score(t, frames, &path);
            if s > best.0 {
                best = (s, path);
            }
        }
        best.1
    }

    #[test]
    fn with_lag_at_least_the_length_it_is_the_global_viterbi_path() {
        for seed in 0..40 {
            let frames = random_frames(seed, 6);
            let params = crate::prosody::ProsodyConfig {
                tracker_lag_frames: 6,
                ..Default::default()
            }
            .check()
            .unwrap();
            let mut t = PitchTracker::new(&params);
            let mut got = Vec::new();
            for f in &frames {
                assert!(t.push(f).is_none());
            }
            t.flush(&mut |d| got.push(d));
            let want = brute_force(&t, &frames);
            let got_f0: Vec<f32> = got.iter().map(|d| d.chosen.f0_hz).collect();
            let want_f0: Vec<f32> = want
                .iter()
                .zip(&frames)
                .map(|(&c, f)| f.candidates[c].f0_hz)
                .collect();
            assert_eq!(got_f0, want_f0, "seed {seed}");
            assert_eq!(
                got.iter().map(|d| d.frame).collect::<Vec<_>>(),
                (0..6).collect::<Vec<_>>()
            );
        }
    }

    #[test]
    fn a_one_frame_octave_excursion_is_rejected() {
        // 200 Hz throughout, but one frame slightly prefers 400 Hz.
        let params = crate::prosody::ProsodyParams::default();
        let mut t = PitchTracker::new(&params);
        let frame = |octave_up: bool| {
            let mut a = FrameAnalysis {
                n_candidates: 3,
                ..Default::default()
            };
            a.candidates[1] = Candidate {
                f0_hz: 200.0,
                r: 0.8,
                strength: 0.8,
            };
            let up = if octave_up { 0.9 } else { 0.5 };
            a.candidates[2] = Candidate {
                f0_hz: 400.0,
                r: up,
                strength: up,
            };
            a
        };
        let mut got = Vec::new();
        for k in 0..12 {
            if let Some(d) = t.push(&frame(k == 5)) {
                got.push(d.chosen.f0_hz);
            }
        }
        t.flush(&mut |d| got.push(d.chosen.f0_hz));
        assert_eq!(got, vec![200.0; 12]);
    }
}
