//! The emission weight of each structure, calibrated on held-out speech
//! (see [`gestus_core::hsmm::decode`]'s "Emission weight"). Offline; no delay.
//!
//! Eq. (2) sums τ frame log-likelihoods against one log d_i(τ); frames of
//! prosody are far from independent, so the sum outweighs the duration pmf
//! and decoded gestures come out shorter than the corpus's. Decoding
//! `w · log b_i(f_t)` with `w < 1` gives the durations their say. `w` is
//! chosen per structure from [`WEIGHT_GRID`] as the one whose held-out
//! decoded durations are closest to the held-out original gestures' by
//! D_KL^d (eq. 12): the figure the paper scores durations with.
//!
//! - [`histograms_by_weight`]: one session's decoded durations at every
//!   grid weight.
//! - [`best_weight`]: the grid weight with the lowest D_KL^d.
//! - [`calibrate_emission_weights`]: what `gestus train` stores in a model:
//!   each group of the corpus held out in turn, a model trained on the
//!   others decodes it, and the weight is the best over them all pooled
//!   (one held-out group alone jumped between grid steps with small changes
//!   to the corpus).
//!
//! `gestus eval` reports eq. (2) and the calibrated weight side by side,
//! each fold's weight chosen on the other folds' held-out sessions (so no
//! fold's figure has seen its own data).
//!
//! Written by hand (this project's own).

use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

use super::error::EvalError;
use super::metrics::{duration_kld, DurationHistograms};
use crate::corpus::Corpus;
use crate::train::{train_prepared, Prepared, TrainConfig};
use gestus_core::affect::reference::relative_affect;
use gestus_core::clock::FPS;
use gestus_core::hsmm::decode::viterbi;
use gestus_core::hsmm::emission::EmissionModel;
use gestus_core::hsmm::Hsmm;
use gestus_core::hsmm::{AffectSource, Structure, AFFECT_DIMS, PROSODY_DIMS};
use gestus_core::model::EmissionWeight;

/// The structures `gestus eval` calibrates: the paper's five.
pub const CALIBRATED: [Structure; 5] = [
    Structure::Prosody,
    Structure::Affect,
    Structure::Joint,
    Structure::PROSODY_GIVEN_AFFECT,
    Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
];

/// The weights tried, from eq. (2)'s 1 down.
pub const WEIGHT_GRID: [f64; 10] = [1.0, 0.7, 0.5, 0.35, 0.25, 0.18, 0.12, 0.08, 0.05, 0.03];

/// The log emission scores of every frame (T × M) of a session for `em`,
/// given its prosody and the affect the structure takes (already relative
/// if the structure learnt relative affect).
pub fn emission_scores(
    em: &EmissionModel,
    prosody: ArrayView2<'_, f32>,
    given: ArrayView2<'_, f32>,
) -> Array2<f64> {
    let frames = prosody.nrows();
    let mut scores = Array2::zeros((frames, em.classes()));
    for (t, mut row) in scores.rows_mut().into_iter().enumerate() {
        let p: [f32; PROSODY_DIMS] = std::array::from_fn(|j| prosody[[t, j]]);
        let a: [f32; AFFECT_DIMS] = std::array::from_fn(|j| given[[t, j]]);
        let out = row
            .as_slice_mut()
            .expect("a fresh array's row is contiguous");
        em.log_likelihoods(&p, &a, out);
    }
    scores
}

/// The affect `em` is given of a session, from `annotated` and `estimated`
/// (each as [absolute, relative to its running mean]): the stream its
/// structure conditions on, relative if it learnt relative affect. Returns
/// (the absolute one, for unit selection; the one given).
pub fn given_affect<'a>(
    em: &EmissionModel,
    annotated: [&'a Array2<f32>; 2],
    estimated: [&'a Array2<f32>; 2],
) -> (&'a Array2<f32>, &'a Array2<f32>) {
    let [absolute, relative] = match em.structure().affect_source() {
        Some(AffectSource::Estimated) => estimated,
        _ => annotated,
    };
    (
        absolute,
        if em.relative_affect() {
            relative
        } else {
            absolute
        },
    )
}

/// The offline Viterbi path's segment durations for `scores` weighted by
/// each of [`WEIGHT_GRID`], one histogram per weight.
pub fn histograms_by_weight(
    hsmm: &Hsmm,
    scores: ArrayView2<'_, f64>,
) -> Result<Vec<DurationHistograms>, gestus_core::hsmm::decode::DecodeError> {
    WEIGHT_GRID
        .iter()
        .map(|&w| {
            let weighted = scores.mapv(|s| s * w);
            let path = viterbi(hsmm, weighted.view())?;
            let mut h = DurationHistograms::new(hsmm.states());
            for s in &path.segments {
                h.add(s.class, s.duration_frames);
            }
            Ok(h)
        })
        .collect()
}

/// The grid weight whose histograms are closest to `original` by D_KL^d,
/// and that D_KL^d (ties: the larger weight, nearer eq. 2).
pub fn best_weight(original: &DurationHistograms, by_weight: &[DurationHistograms]) -> (f64, f64) {
    WEIGHT_GRID
        .iter()
        .zip(by_weight)
        .map(|(&w, h)| (w, duration_kld(original, h).mean))
        .fold((1.0, f64::INFINITY), |best, (w, kld)| {
            if kld < best.1 {
                (w, kld)
            } else {
                best
            }
        })
}

/// The weights `gestus train` stores: for each of `config.structures`, the
/// best grid weight over every group held out in turn, each decoded by a
/// model trained on the other groups (their histograms pooled, so no one
/// speaker decides). A corpus of one group has no held-out speaker: an
/// error (the caller decodes every structure with eq. 2).
pub fn calibrate_emission_weights(
    corpus: &Corpus,
    prepared: &Prepared,
    config: &TrainConfig,
) -> Result<Vec<EmissionWeight>, EvalError> {
    let groups = corpus.groups();
    if groups.len() < 2 {
        return Err(EvalError::Invalid(
            "calibrating the emission weights needs at least two groups".into(),
        ));
    }
    let empty = || vec![DurationHistograms::new(config.classes); WEIGHT_GRID.len()];
    let mut pooled = vec![empty(); config.structures.len()];
    let mut original = DurationHistograms::new(config.classes);
    for held in &groups {
        let (test, training): (Vec<usize>, Vec<usize>) =
            (0..prepared.data.len()).partition(|&s| prepared.data[s].group == *held);
        let (model, _) = train_prepared(corpus, prepared, &training, config)?;
        let hsmm = model.hsmm()?;
        let prosody_params = model.prosody_params()?;
        let emissions = config
            .structures
            .iter()
            .map(|&s| model.emission_model(s))
            .collect::<Result<Vec<_>, _>>()?;
        for g in prepared
            .gestures
            .iter()
            .filter(|g| test.contains(&g.session))
        {
            original.add(g.class, g.duration_frames());
        }
        for &s in &test {
            let data = &prepared.data[s];
            let estimated = model.affect.predict(&data.prosody)?;
            let relative = |a: &Array2<f32>| relative_affect(a.view(), &prosody_params, FPS as f32);
            let (relative_estimated, relative_annotated) =
                (relative(&estimated), relative(&data.affect));
            let session: Vec<Vec<DurationHistograms>> = emissions
                .par_iter()
                .map(|em| {
                    let (_, given) = given_affect(
                        em,
                        [&data.affect, &relative_annotated],
                        [&estimated, &relative_estimated],
                    );
                    let scores = emission_scores(em, prepared.prosody[s].view(), given.view());
                    histograms_by_weight(&hsmm, scores.view()).map_err(|source| EvalError::Decode {
                        session: data.id.clone(),
                        structure: em.structure(),
                        source,
                    })
                })
                .collect::<Result<_, EvalError>>()?;
            for (p, h) in pooled.iter_mut().zip(&session) {
                for (p, h) in p.iter_mut().zip(h) {
                    p.merge(h);
                }
            }
        }
    }
    Ok(config
        .structures
        .iter()
        .zip(&pooled)
        .map(|(&structure, by_weight)| EmissionWeight {
            structure,
            weight: best_weight(&original, by_weight).0,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_weight_is_the_one_whose_durations_match() {
        let mut original = DurationHistograms::new(2);
        for _ in 0..20 {
            original.add(0, 30);
            original.add(1, 50);
        }
        let by_weight: Vec<DurationHistograms> = WEIGHT_GRID
            .iter()
            .enumerate()
            .map(|(i, _)| {
                let mut h = DurationHistograms::new(2);
                for _ in 0..20 {
                    // Durations that grow as the weight falls; index 4 hits.
                    h.add(0, 30 + 6 * i - 24);
                    h.add(1, 50 + 6 * i - 24);
                }
                h
            })
            .collect();
        let (w, kld) = best_weight(&original, &by_weight);
        assert_eq!(w, WEIGHT_GRID[4]);
        assert!(kld < 1e-9, "{kld}");
    }
}
