//! A minimum run for the fixed-lag decoder's committed labels, for serving.
//! Delay: 0 frames (it decides each label as it is committed).
//!
//! The fixed-lag decoder commits each frame's label from the best partial
//! path of its own time (see [`super::fixed_lag`]), so when that path
//! changes its mind about a segment already being committed, the committed
//! labels switch class mid-segment and back: runs of a few frames that no
//! path had. On real speech at a 1 s lag a sixth of the committed runs were
//! shorter than 0.2 s, and each is a new gesture unit for the animator.
//! [`MinimumRun`] keeps the committed class until its run has lasted
//! `min_frames`, then follows the decoder again: every run but the stream's
//! last is at least `min_frames` long, and a run the decoder keeps longer is
//! not touched. Not in the paper (its decoder is offline).
//!
//! Each class has its own minimum ([`MinimumRun::from_duration_pmfs`]): the
//! median ([`MIN_RUN_QUANTILE`]) of its duration pmf d_i, and at least
//! [`MIN_RUN_FRAMES`] = 16 (0.4 s, the clustering's shortest gesture:
//! `cluster`'s minimum segment with 8 states a branch). On real speech the
//! decoder's committed runs came out half the length of the corpus's
//! gestures even at the calibrated emission weight (speech unlike the
//! training corpus's gives sharper emission scores); held to its class's
//! median, a served segment is never shorter than the gestures the class
//! was trained on typically last (median committed segment on the two real
//! takes: 0.5 s with the lower quartile, 0.7–0.85 s with the median), and a
//! run the decoder keeps longer is not touched.
//!
//! Written by hand (this project's own).

use super::fixed_lag::Committed;

/// The shortest minimum run of any class, frames (0.4 s).
pub const MIN_RUN_FRAMES: usize = 16;

/// The quantile of a class's duration pmf that is its minimum run.
pub const MIN_RUN_QUANTILE: f64 = 0.5;

/// See the module doc.
#[derive(Clone, Debug)]
pub struct MinimumRun {
    /// Per class; a class past the end uses the last entry.
    min_frames: Vec<usize>,
    class: Option<usize>,
    run_frames: usize,
}

impl MinimumRun {
    /// A filter whose runs last at least `min_frames` (0 or 1: none held).
    pub fn new(min_frames: usize) -> Self {
        MinimumRun {
            min_frames: vec![min_frames],
            class: None,
            run_frames: 0,
        }
    }

    /// A filter whose class `i` runs last at least the [`MIN_RUN_QUANTILE`]
    /// of `pmfs[i]` (d_i(τ) at `[τ − 1]`), and at least [`MIN_RUN_FRAMES`].
    pub fn from_duration_pmfs(pmfs: &[Vec<f64>]) -> Self {
        let quantile = |pmf: &Vec<f64>| {
            let total: f64 = pmf.iter().sum();
            let mut cdf = 0.0;
            pmf.iter()
                .position(|p| {
                    cdf += p;
                    cdf >= MIN_RUN_QUANTILE * total
                })
                .map_or(pmf.len(), |i| i + 1)
        };
        MinimumRun {
            min_frames: pmfs
                .iter()
                .map(|pmf| quantile(pmf).max(MIN_RUN_FRAMES))
                .collect(),
            class: None,
            run_frames: 0,
        }
    }

    /// Class `class`'s minimum run, frames.
    pub fn min_frames(&self, class: usize) -> usize {
        self.min_frames
            .get(class)
            .or(self.min_frames.last())
            .copied()
            .unwrap_or(0)
    }

    /// The label to use for the decoder's committed `c` (same frame).
    pub fn filter(&mut self, c: Committed) -> Committed {
        match self.class {
            Some(held) if held != c.class && self.run_frames < self.min_frames(held) => {
                self.run_frames += 1;
                Committed {
                    frame: c.frame,
                    class: held,
                }
            }
            Some(held) if held == c.class => {
                self.run_frames += 1;
                c
            }
            _ => {
                self.class = Some(c.class);
                self.run_frames = 1;
                c
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(min_frames: usize, classes: &[usize]) -> Vec<usize> {
        let mut f = MinimumRun::new(min_frames);
        classes
            .iter()
            .enumerate()
            .map(|(frame, &class)| f.filter(Committed { frame, class }).class)
            .collect()
    }

    #[test]
    fn slivers_are_absorbed_and_long_runs_kept() {
        assert_eq!(
            run(3, &[0, 0, 0, 1, 0, 0, 2, 2, 2, 2]),
            [0, 0, 0, 1, 1, 1, 2, 2, 2, 2]
        );
        // A switch inside the first run waits until it has lasted 3.
        assert_eq!(run(3, &[0, 1, 1, 1, 1]), [0, 0, 0, 1, 1]);
        assert_eq!(run(1, &[0, 1, 0, 2]), [0, 1, 0, 2]);
        assert_eq!(run(0, &[0, 1, 0, 2]), [0, 1, 0, 2]);
    }

    #[test]
    fn each_class_is_held_to_its_pmf_s_median() {
        // Class 0: uniform over 1..=30 frames (median 15, raised to the
        // floor of 16); class 1: uniform over 21..=100 (median 60).
        let pmf = |lo: usize, hi: usize| {
            (1..=100)
                .map(|d| if (lo..=hi).contains(&d) { 1.0 } else { 0.0 })
                .collect::<Vec<f64>>()
        };
        let f = MinimumRun::from_duration_pmfs(&[pmf(1, 30), pmf(21, 100)]);
        assert_eq!((f.min_frames(0), f.min_frames(1)), (MIN_RUN_FRAMES, 60));
        let mut f = f;
        let labels: Vec<usize> = [vec![1; 5], vec![0; 80], vec![1; 60]]
            .concat()
            .into_iter()
            .enumerate()
            .map(|(frame, class)| f.filter(Committed { frame, class }).class)
            .collect();
        // Class 1 held 60 frames, then class 0 (its 25 remaining frames
        // exceed its 16), then class 1 again.
        let expected = [vec![1; 60], vec![0; 25], vec![1; 60]].concat();
        assert_eq!(labels, expected);
    }

    #[test]
    fn every_run_but_the_last_lasts_the_minimum() {
        let mut rng = crate::rng::SeededRng::new(3);
        let classes: Vec<usize> = (0..2000).map(|_| rng.below(4) as usize).collect();
        let out = run(5, &classes);
        let mut runs = vec![1];
        for w in out.windows(2) {
            if w[0] == w[1] {
                *runs.last_mut().unwrap() += 1;
            } else {
                runs.push(1);
            }
        }
        runs.pop();
        assert!(runs.len() > 100);
        assert!(runs.iter().all(|&r| r >= 5), "{runs:?}");
    }
}
