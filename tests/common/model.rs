//! A [`Model`] for tests and the load benchmark, built in seconds: a random
//! HSMM, `p`, `a` and `ap` emission models fitted on random frames (and,
//! for size, the `p|…` structures stored as copies of `ap`), hand-made SVRs,
//! a pool of random unit-quaternion segments on the synthetic corpus's
//! skeleton. Included with `#[path]` by `tests/core/main.rs` and
//! `benches/model_load.rs`, each using one of the sizes.
#![allow(dead_code)]

use gestus_core::affect::svr::SvrModel;
use gestus_core::affect::{AffectModel, Context};
use gestus_core::hsmm::emission::{ClassFrames, EmissionModel, EmissionParameters};
use gestus_core::hsmm::Structure;
use gestus_core::mocap::JointMap;
use gestus_core::model::{HsmmParameters, Model, PoolSegment, SkeletonSpec, MODEL_VERSION};
use gestus_core::prosody::ProsodyConfig;
use gestus_core::rng::SeededRng;

/// How big a model to build.
pub struct Size {
    pub classes: usize,
    /// Mixture components per class (K).
    pub components: usize,
    /// Training frames per class for the emission fits.
    pub frames_per_class: usize,
    /// Longest duration pmf, frames.
    pub max_duration: usize,
    pub pool_segments: usize,
    /// Frames per pool segment are drawn from 12..=this.
    pub max_segment_frames: usize,
    /// Support vectors per SVR.
    pub support_vectors: usize,
    /// Store all seventeen structures (else `p`, `a`, `ap`).
    pub all_structures: bool,
}

/// A few classes, a few segments: for tests.
pub const SMALL: Size = Size {
    classes: 3,
    components: 2,
    frames_per_class: 60,
    max_duration: 30,
    pool_segments: 8,
    max_segment_frames: 40,
    support_vectors: 20,
    all_structures: false,
};

/// The paper's scale: M = 40, K = 4, D = 200, 17 structures, ~16 minutes
/// of pool (500 segments of 12–140 frames, mean 76), 1200 support vectors.
pub const FULL: Size = Size {
    classes: 40,
    components: 4,
    frames_per_class: 150,
    max_duration: 200,
    pool_segments: 500,
    max_segment_frames: 140,
    support_vectors: 1200,
    all_structures: true,
};

fn pmf(rng: &mut SeededRng, n: usize, zero: Option<usize>) -> Vec<f64> {
    let mut p: Vec<f64> = (0..n)
        .map(|i| {
            if Some(i) == zero {
                0.0
            } else {
                0.1 + rng.uniform()
            }
        })
        .collect();
    let total: f64 = p.iter().sum();
    p.iter_mut().for_each(|v| *v /= total);
    p
}

fn svr(rng: &mut SeededRng, n: usize) -> SvrModel {
    SvrModel {
        dims: 12,
        gamma: 1.0 / 12.0,
        bias: rng.normal() * 0.1,
        support_vectors: (0..n * 12).map(|_| rng.normal()).collect(),
        dual_coef: (0..n).map(|_| 20.0 * rng.uniform() - 10.0).collect(),
    }
}

fn unit_quaternion(rng: &mut SeededRng) -> [f32; 4] {
    let q: [f64; 4] = std::array::from_fn(|_| rng.normal());
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| (v / norm) as f32)
}

pub fn model(size: &Size, seed: u64) -> Model {
    let mut rng = SeededRng::new(seed);
    let m = size.classes;
    let frames: Vec<ClassFrames> = (0..m)
        .map(|i| {
            let mut f = ClassFrames::default();
            for _ in 0..size.frames_per_class {
                f.prosody
                    .push(std::array::from_fn(|_| (rng.normal() + i as f64) as f32));
                f.affect
                    .push(std::array::from_fn(|_| (rng.uniform() * 2.0 - 1.0) as f32));
            }
            f
        })
        .collect();
    let fit = |s: Structure| -> EmissionParameters {
        EmissionModel::fit(s, &frames, size.components, seed)
            .unwrap()
            .model
            .parameters()
    };
    let joint = fit(Structure::Joint);
    let mut emissions = vec![
        fit(Structure::Prosody),
        fit(Structure::Affect),
        joint.clone(),
    ];
    if size.all_structures {
        emissions.extend(
            Structure::ALL[3..]
                .iter()
                .map(|&structure| EmissionParameters {
                    structure,
                    classes: joint.classes.clone(),
                    relative_affect: false,
                }),
        );
    }
    let skeleton = gestus_train::corpus::synth::skeleton().unwrap();
    let map = JointMap::detect(&skeleton).unwrap();
    let spec = SkeletonSpec::from_skeleton(&skeleton, &map, "cm", "y");
    let bones = spec.arm_bones.len();
    let pool = (0..size.pool_segments)
        .map(|k| {
            let len = 12 + rng.below((size.max_segment_frames - 11) as u64) as usize;
            PoolSegment {
                class: k % m,
                session: format!("session{}", k % 4),
                start_frame: 100 * k,
                mean_affect: std::array::from_fn(|_| (rng.uniform() * 2.0 - 1.0) as f32),
                rotations: (0..len)
                    .map(|_| (0..bones).map(|_| unit_quaternion(&mut rng)).collect())
                    .collect(),
            }
        })
        .collect();
    Model {
        version: MODEL_VERSION,
        description: format!("test fixture, seed {seed}"),
        fps: 40,
        prosody: ProsodyConfig::default(),
        affect: AffectModel {
            context: Context::CausalStats { frames: 200 },
            smoothing_time_constant_s: 0.5,
            activation: svr(&mut rng, size.support_vectors),
            valence: svr(&mut rng, size.support_vectors),
            dominance: svr(&mut rng, size.support_vectors),
        },
        hsmm: HsmmParameters {
            initial: pmf(&mut rng, m, None),
            transition: (0..m).map(|i| pmf(&mut rng, m, Some(i))).collect(),
            duration: (0..m)
                .map(|_| pmf(&mut rng, size.max_duration, None))
                .collect(),
        },
        emissions,
        pool,
        skeleton: spec,
        emission_weights: Vec::new(),
    }
}
