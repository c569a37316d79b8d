//! Affect relative to the speaker's recent affect: the annotated affect the
//! joint and conditional emission structures (`ap`, `p|a` and its subsets)
//! see, on the same reference as the normalised prosody `f^p` they model it
//! with: f^a minus its own running mean, with the prosody normaliser's
//! window and prior (prior mean 0, neutral).
//!
//! Why: `f^p` is normalised by the speaker's running statistics
//! ([`crate::prosody::normalise`]), so a slow or session-level shift of the
//! voice is gone from it, and an absolute affect value has nothing in `f^p`
//! to answer to at that scale: a joint mixture trained on a few speakers
//! would learn the accidents of their sessions' affect levels, and the
//! conditional (eq. 6–10) would carry them over to a new speaker.
//!
//! The annotated affect passes through this stage before `log b_i` of a
//! model trained with it (`relative_affect` in [`crate::hsmm::emission`]:
//! `ap`, `p|a` and the annotated subsets); `a` keeps the absolute affect,
//! which is what says which gestures a mood favours, and `p|ahat` the SVR's
//! estimate, which is computed from f^p and so on its reference already.
//!
//! Delay: 0 frames. Causal, so streaming equals offline
//! ([`relative_affect`] runs the same stage over a whole session).

use ndarray::{Array2, ArrayView2};

use crate::hsmm::AFFECT_DIMS;
use crate::prosody::ProsodyParams;

/// The running mean of one stream's affect.
#[derive(Clone, Debug)]
pub struct AffectReference {
    mean: [f32; AFFECT_DIMS],
    n: f32,
    prior_frames: f32,
    max_frames: f32,
}

impl AffectReference {
    /// The prosody normaliser's window (`normaliser_time_constant_s`) and
    /// prior weight (`normaliser_prior_frames`), at `fps` frames a second.
    pub fn new(params: &ProsodyParams, fps: f32) -> Self {
        AffectReference {
            mean: [0.0; AFFECT_DIMS],
            n: 0.0,
            prior_frames: params.normaliser_prior_frames as f32,
            max_frames: (params.normaliser_time_constant_s * fps).max(1.0),
        }
    }

    /// Forgets the stream.
    pub fn reset(&mut self) {
        self.mean = [0.0; AFFECT_DIMS];
        self.n = 0.0;
    }

    /// Updates the running mean with `affect` and returns `affect` minus it.
    pub fn relative(&mut self, affect: &[f32; AFFECT_DIMS]) -> [f32; AFFECT_DIMS] {
        self.n += 1.0;
        let w = 1.0 / (self.n + self.prior_frames).min(self.max_frames);
        std::array::from_fn(|j| {
            self.mean[j] += w * (affect[j] - self.mean[j]);
            affect[j] - self.mean[j]
        })
    }
}

/// [`AffectReference`] over a whole `T × 3` session, from a fresh start.
pub fn relative_affect(
    affect: ArrayView2<'_, f32>,
    params: &ProsodyParams,
    fps: f32,
) -> Array2<f32> {
    let mut reference = AffectReference::new(params, fps);
    let mut out = affect.to_owned();
    for mut row in out.rows_mut() {
        let a: [f32; AFFECT_DIMS] = std::array::from_fn(|j| row[j]);
        let r = reference.relative(&a);
        row.iter_mut().zip(r).for_each(|(x, v)| *x = v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prosody::ProsodyConfig;

    fn params(time_constant_s: f32, prior_frames: usize) -> ProsodyParams {
        ProsodyConfig {
            normaliser_time_constant_s: time_constant_s,
            normaliser_prior_frames: prior_frames,
            ..ProsodyConfig::default()
        }
        .check()
        .unwrap()
    }

    #[test]
    fn the_first_frames_are_weighed_against_the_neutral_prior() {
        // Prior 20 frames at 0: the first value v leaves v − v/21.
        let mut r = AffectReference::new(&params(10.0, 20), 40.0);
        let out = r.relative(&[0.42, -0.21, 0.0]);
        let expect = [0.42 * 20.0 / 21.0, -0.21 * 20.0 / 21.0, 0.0];
        for (o, e) in out.iter().zip(expect) {
            assert!((o - e).abs() < 1e-6, "{out:?}");
        }
    }

    #[test]
    fn a_constant_affect_fades_and_a_step_decays_with_the_time_constant() {
        let mut r = AffectReference::new(&params(1.0, 0), 40.0);
        let mut last = [0.0; 3];
        for _ in 0..400 {
            last = r.relative(&[0.5, 0.5, 0.5]);
        }
        assert!(last.iter().all(|v| v.abs() < 1e-6), "{last:?}");
        // After the step the mean moves by 1/40 of the gap per frame:
        // the relative value is 0.3·(39/40)^k after k more frames.
        let first = r.relative(&[0.8, 0.8, 0.8])[0];
        assert!((first - 0.3 * 39.0 / 40.0).abs() < 1e-5, "{first}");
        let mut v = first;
        for _ in 0..40 {
            v = r.relative(&[0.8, 0.8, 0.8])[0];
        }
        let expect = 0.3 * (39.0f32 / 40.0).powi(41);
        assert!((v - expect).abs() < 1e-4, "{v} vs {expect}");
    }

    #[test]
    fn a_whole_session_equals_the_stream_and_reset_starts_afresh() {
        let p = params(10.0, 20);
        let affect = Array2::from_shape_fn((300, 3), |(t, j)| ((t * (j + 1)) as f32 * 0.01).sin());
        let offline = relative_affect(affect.view(), &p, 40.0);
        let mut r = AffectReference::new(&p, 40.0);
        for pass in 0..2 {
            for (t, row) in affect.rows().into_iter().enumerate() {
                let a = [row[0], row[1], row[2]];
                let out = r.relative(&a);
                assert_eq!(
                    out.as_slice(),
                    offline.row(t).as_slice().unwrap(),
                    "pass {pass}"
                );
            }
            r.reset();
        }
    }
}
