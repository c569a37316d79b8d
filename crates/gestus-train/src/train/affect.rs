//! Training the affect SVRs from corpus sessions (§4.1, §5.1):
//! [`train`] builds each session's SVR inputs with the model's
//! context window, draws a stratified sample of at most
//! `max_training_frames` frames (seeded), sets γ by scikit-learn's
//! `'scale'` rule unless given, and fits the three attributes' SVRs in
//! parallel (rayon) with the SMO solver of [`gestus_core::affect::svr`].

use rayon::prelude::*;

use crate::corpus::SessionData;
use gestus_core::affect::svr::{self, SvrModel};
use gestus_core::affect::{AffectError, AffectModel, AffectParams, ContextWindow};
use gestus_core::rng::SeededRng;

/// Trains the three SVRs from corpus sessions (prosody `f^p` and
/// annotated affect per frame), at most `max_training_frames` frames,
/// drawn with `seed`.
pub fn train(
    sessions: &[SessionData],
    params: &AffectParams,
    seed: u64,
) -> Result<AffectModel, AffectError> {
    train_with_progress(sessions, params, seed, &|| ())
}

/// [`train`], calling `svr_done` as each attribute's SVR
/// is fitted (from the worker threads; for a progress bar).
pub fn train_with_progress(
    sessions: &[SessionData],
    params: &AffectParams,
    seed: u64,
    svr_done: &(dyn Fn() + Sync),
) -> Result<AffectModel, AffectError> {
    let context = params.context;
    let dims = context.dims();
    let mut inputs = Vec::new();
    let mut targets: [Vec<f64>; 3] = Default::default();
    let mut per_session = Vec::with_capacity(sessions.len());
    for s in sessions {
        check_session(s)?;
        let mut window = ContextWindow::new(context);
        let start = inputs.len();
        inputs.resize(start + s.frames() * dims, 0.0);
        for (frame, out) in s.prosody.iter().zip(inputs[start..].chunks_exact_mut(dims)) {
            window.push(&frame.features, out);
        }
        for (d, t) in targets.iter_mut().enumerate() {
            t.extend(s.affect.column(d).iter().map(|&v| f64::from(v)));
        }
        per_session.push(s.frames());
    }
    let total: usize = per_session.iter().sum();
    if total == 0 {
        return Err(AffectError::EmptyTrainingSet);
    }
    let keep = stratified_sample(&per_session, params.max_training_frames, seed);
    let x: Vec<f64> = keep
        .iter()
        .flat_map(|&k| inputs[k * dims..(k + 1) * dims].iter().copied())
        .collect();
    let gamma = params.gamma.unwrap_or_else(|| scale_gamma(&x, dims));
    let settings = svr::SvrSettings {
        c: params.c,
        epsilon: params.epsilon,
        gamma,
        tolerance: params.tolerance,
        kernel_cache_mb: params.kernel_cache_mb,
        max_iterations: params.max_iterations,
    };
    let fitted: Vec<SvrModel> = targets
        .par_iter()
        .map(|t| {
            let y: Vec<f64> = keep.iter().map(|&k| t[k]).collect();
            let fitted = svr::fit(&x, dims, &y, &settings);
            svr_done();
            fitted
        })
        .collect::<Result<_, _>>()?;
    let [activation, valence, dominance]: [SvrModel; 3] = fitted
        .try_into()
        .map_err(|_| AffectError::EmptyTrainingSet)?;
    Ok(AffectModel {
        context,
        smoothing_time_constant_s: params.smoothing_time_constant_s,
        activation,
        valence,
        dominance,
    })
}

fn check_session(s: &SessionData) -> Result<(), AffectError> {
    let mismatch = |what, expected, found| AffectError::DimensionMismatch {
        session: s.id.clone(),
        what,
        expected,
        found,
    };
    if s.affect.ncols() != 3 {
        return Err(mismatch("affect", 3, s.affect.ncols()));
    }
    if s.affect.nrows() != s.frames() {
        return Err(mismatch("affect (frames)", s.frames(), s.affect.nrows()));
    }
    let non_finite = |what, frame, column| AffectError::NonFinite {
        session: s.id.clone(),
        what,
        frame,
        column,
    };
    for (k, f) in s.prosody.iter().enumerate() {
        if let Some(c) = f.features.iter().position(|v| !v.is_finite()) {
            return Err(non_finite("prosody feature", k, c));
        }
    }
    for ((k, c), v) in s.affect.indexed_iter() {
        if !v.is_finite() {
            return Err(non_finite("affect", k, c));
        }
    }
    Ok(())
}

/// Indices into the concatenated sessions: each session gets a share of
/// `cap` proportional to its length, and one frame drawn uniformly from
/// each of that many equal stretches of it, so that the sample covers every
/// session and all of its time.
fn stratified_sample(lengths: &[usize], cap: Option<usize>, seed: u64) -> Vec<usize> {
    let total: usize = lengths.iter().sum();
    let cap = cap.unwrap_or(total).min(total);
    if cap == total {
        return (0..total).collect();
    }
    let mut rng = SeededRng::new(seed);
    let mut keep = Vec::with_capacity(cap);
    let (mut offset, mut before) = (0usize, 0usize);
    for &len in lengths {
        // Cumulative rounding, so the shares add up to `cap` exactly.
        let upto = ((before + len) as u128 * cap as u128 / total as u128) as usize;
        let share = upto - (before as u128 * cap as u128 / total as u128) as usize;
        for i in 0..share {
            let lo = i * len / share;
            let hi = ((i + 1) * len / share).max(lo + 1);
            keep.push(offset + lo + rng.below((hi - lo) as u64) as usize);
        }
        offset += len;
        before += len;
    }
    keep
}

/// scikit-learn's `gamma = 'scale'`: `1 / (dims · var(X))`, 1 if X is
/// constant.
fn scale_gamma(x: &[f64], dims: usize) -> f64 {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    if var > 0.0 {
        1.0 / (dims as f64 * var)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stratified_sample_covers_every_session_evenly() {
        let keep = stratified_sample(&[1000, 3000], Some(400), 5);
        assert_eq!(keep.len(), 400);
        assert_eq!(keep.iter().filter(|&&k| k < 1000).count(), 100);
        // One frame in each stretch of 10 frames, strictly increasing.
        assert!(keep.windows(2).all(|w| w[0] < w[1]));
        assert!(keep.iter().enumerate().all(|(i, &k)| k / 10 == i));
        assert_eq!(keep, stratified_sample(&[1000, 3000], Some(400), 5));
        assert_ne!(keep, stratified_sample(&[1000, 3000], Some(400), 6));
        assert_eq!(
            stratified_sample(&[3, 4], Some(100), 5),
            (0..7).collect::<Vec<_>>()
        );
    }
}
