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
//! The default, [`MIN_RUN_FRAMES`] = 16 (0.4 s), is the clustering's
//! shortest gesture (`cluster`'s minimum segment with 8 states a branch), so
//! no class is asked to last less than any training gesture did.
//!
//! Written by hand (this project's own).

use super::fixed_lag::Committed;

/// The default minimum run, frames (0.4 s).
pub const MIN_RUN_FRAMES: usize = 16;

/// See the module doc.
#[derive(Clone, Debug)]
pub struct MinimumRun {
    min_frames: usize,
    class: Option<usize>,
    run_frames: usize,
}

impl MinimumRun {
    /// A filter whose runs last at least `min_frames` (0 or 1: none held).
    pub fn new(min_frames: usize) -> Self {
        MinimumRun {
            min_frames,
            class: None,
            run_frames: 0,
        }
    }

    /// The label to use for the decoder's committed `c` (same frame).
    pub fn filter(&mut self, c: Committed) -> Committed {
        match self.class {
            Some(held) if held != c.class && self.run_frames < self.min_frames => {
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
