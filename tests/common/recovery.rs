//! How well a clustering recovers planted gesture classes: per-frame labels,
//! the best one-to-one matching of planted to found classes, and the
//! duration distributions of matched classes. Shared by the clustering
//! tests and `benches/cluster_seeds.rs`.
// Each user takes part of it.
#![allow(dead_code)]

use gestus_core::mocap::{ArmFeatures, JointMap};
use gestus_core::segment::GestureSegment;
use gestus_train::corpus::synth::{synthesise_session, SynthParams};
use ndarray::{s, Array2};

/// The arm features (T × 24 per session) and planted class of every frame
/// of a synthetic corpus, synthesised in memory (no files, no audio
/// analysis): what `Corpus::load` gives for the clustering, faster.
pub fn synthetic_arm_features(params: &SynthParams) -> (Vec<Array2<f32>>, Vec<Vec<usize>>) {
    let mut features = Vec::new();
    let mut labels = Vec::new();
    for index in 0..params.sessions {
        let session = synthesise_session(params, index).unwrap_or_else(|e| panic!("{e}"));
        let map = JointMap::detect(session.bvh.skeleton()).unwrap_or_else(|e| panic!("{e}"));
        let arm = ArmFeatures::extract(&session.bvh, &map);
        let frames = session.labels.len().min(arm.frames());
        features.push(arm.features().slice(s![..frames, ..]).to_owned());
        labels.push(
            session.labels[..frames]
                .iter()
                .map(|&c| usize::from(c))
                .collect(),
        );
    }
    (features, labels)
}

/// The found class of every frame, sessions concatenated in order
/// (`frames[i]` frames in session `i`).
pub fn frame_classes(segments: &[GestureSegment], frames: &[usize]) -> Vec<usize> {
    let mut classes: Vec<Vec<usize>> = frames.iter().map(|&n| vec![usize::MAX; n]).collect();
    for segment in segments {
        classes[segment.session][segment.start_frame..segment.end_frame].fill(segment.class);
    }
    classes.concat()
}

/// The bijection planted class → found class with the most frames in common
/// (exhaustive over the k! permutations, for the k ≤ 8 of the tests).
pub fn best_matching(planted: &[usize], found: &[usize], k: usize) -> Vec<usize> {
    let mut overlap = vec![vec![0usize; k]; k];
    for (&p, &f) in planted.iter().zip(found) {
        overlap[p][f] += 1;
    }
    let mut best = (0, (0..k).collect::<Vec<_>>());
    let mut permutation: Vec<usize> = (0..k).collect();
    permute(&mut permutation, 0, &mut |p| {
        let score = (0..k).map(|i| overlap[i][p[i]]).sum::<usize>();
        if score > best.0 {
            best = (score, p.to_vec());
        }
    });
    best.1
}

fn permute(items: &mut [usize], k: usize, visit: &mut dyn FnMut(&[usize])) {
    if k == items.len() {
        visit(items);
        return;
    }
    for i in k..items.len() {
        items.swap(k, i);
        permute(items, k + 1, visit);
        items.swap(k, i);
    }
}

/// Lengths (frames) of the runs of `class` in each session's labels: the
/// planted gestures of that class (the planted chain has no
/// self-transitions, so a run is one gesture).
pub fn planted_durations(labels: &[Vec<usize>], class: usize) -> Vec<usize> {
    let mut out = Vec::new();
    for session in labels {
        let mut run = 0;
        for (t, &c) in session.iter().enumerate() {
            if c == class {
                run += 1;
            }
            if run > 0 && (c != class || t + 1 == session.len()) {
                out.push(run);
                run = 0;
            }
        }
    }
    out
}

pub fn mean(values: &[usize]) -> f64 {
    values.iter().sum::<usize>() as f64 / values.len().max(1) as f64
}

/// The `q`-quantile (nearest rank) of `values`.
pub fn quantile(values: &[usize], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_unstable();
    sorted
        .get(((sorted.len().max(1) - 1) as f64 * q).round() as usize)
        .map_or(f64::NAN, |&v| v as f64)
}

/// Two-sample Kolmogorov–Smirnov distance: the largest gap between the
/// empirical distribution functions of `a` and `b`.
pub fn ks_distance(a: &[usize], b: &[usize]) -> f64 {
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_unstable();
    b.sort_unstable();
    let (mut i, mut j, mut gap) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] == x {
            i += 1;
        }
        while j < b.len() && b[j] == x {
            j += 1;
        }
        gap = gap.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
    }
    gap
}

/// The planted and found gesture durations of one planted class.
pub struct DurationCheck {
    pub class: usize,
    pub found_class: usize,
    pub planted: Vec<usize>,
    pub found: Vec<usize>,
    /// Share of the found class's frames that are of the planted class.
    pub purity: f64,
    /// Share of the planted class's frames that the found class has.
    pub coverage: f64,
}

impl DurationCheck {
    /// The found class is the planted one: ≥ 80 % pure, and it has ≥ 80 %
    /// of the planted class's frames.
    pub fn recovered(&self) -> bool {
        self.purity >= 0.8 && self.coverage >= 0.8
    }

    /// (found − planted) / planted mean.
    pub fn mean_error(&self) -> f64 {
        (mean(&self.found) - mean(&self.planted)) / mean(&self.planted)
    }

    pub fn ks(&self) -> f64 {
        ks_distance(&self.planted, &self.found)
    }
}

/// Per planted class, its gestures' durations and those of the found class
/// matched to it. `gestures` are found gestures (consecutive segments of a
/// class joined, `ClusterFit::gestures`); `labels` the planted class of every
/// frame, per session.
pub fn duration_checks(
    gestures: &[GestureSegment],
    labels: &[Vec<usize>],
    k: usize,
) -> Vec<DurationCheck> {
    let frames: Vec<usize> = labels.iter().map(Vec::len).collect();
    let planted: Vec<usize> = labels.concat();
    let found = frame_classes(gestures, &frames);
    let matching = best_matching(&planted, &found, k);
    let count = |keep: &dyn Fn(usize, usize) -> bool| {
        planted
            .iter()
            .zip(&found)
            .filter(|&(&p, &f)| keep(p, f))
            .count() as f64
    };
    (0..k)
        .map(|class| DurationCheck {
            class,
            found_class: matching[class],
            purity: count(&|p, f| p == class && f == matching[class])
                / count(&|_, f| f == matching[class]).max(1.0),
            coverage: count(&|p, f| p == class && f == matching[class])
                / count(&|p, _| p == class).max(1.0),
            planted: planted_durations(labels, class),
            found: gestures
                .iter()
                .filter(|g| g.class == matching[class])
                .map(GestureSegment::duration_frames)
                .collect(),
        })
        .collect()
}
