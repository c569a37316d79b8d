//! Per-frame cost of `EmissionModel::log_likelihoods` at the paper's
//! M = 40 gesture classes and K = 4 components, for every structure kind:
//! `p` (6-D diagonal), `a` (3-D diagonal), `ap` (9-D full), `p|ahat` (the
//! conditional of eq. 6–10, the live-stream structure) and a 2-D subset.
//! Run with `cargo bench --bench emission`.

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use gestus_core::hsmm::emission::{ClassFrames, EmissionModel};
use gestus_core::hsmm::Structure;

const CLASSES: usize = 40;
const COMPONENTS: usize = 4;
const FRAMES_PER_CLASS: usize = 400;
const PROBE_FRAMES: usize = 1000;

/// A deterministic pseudo-random value in [−1, 1).
fn wobble(i: usize, j: usize) -> f32 {
    let h = (i as u64 * 2_654_435_761 + j as u64 * 40_503) % 10_007;
    h as f32 / 5_003.5 - 1.0
}

/// Classes with their own prosody centre and affect tilt, prosody partly
/// following affect, so the joint mixtures have real cross-covariances.
fn training_frames() -> Vec<ClassFrames> {
    (0..CLASSES)
        .map(|c| {
            let centre = (c % 8) as f32 * 0.5 - 2.0;
            let mut frames = ClassFrames::default();
            for i in 0..FRAMES_PER_CLASS {
                let affect: [f32; 3] = std::array::from_fn(|j| 0.6 * wobble(i + c * 977, j + 6));
                let prosody =
                    std::array::from_fn(|j| centre + affect[j % 3] + wobble(i + c * 977, j));
                frames.prosody.push(prosody);
                frames.affect.push(affect);
            }
            frames
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let frames = training_frames();
    let joint = EmissionModel::fit(Structure::Joint, &frames, COMPONENTS, 0)
        .unwrap_or_else(|e| panic!("{e}"))
        .model;
    let mut models = Vec::new();
    for structure in [Structure::Prosody, Structure::Affect] {
        let fit =
            EmissionModel::fit(structure, &frames, COMPONENTS, 0).unwrap_or_else(|e| panic!("{e}"));
        models.push(fit.model);
    }
    for name in ["ap", "p|ahat", "p|AV"] {
        let structure: Structure = name.parse().unwrap_or_else(|e| panic!("{e}"));
        models.push(joint.derive(structure).unwrap_or_else(|e| panic!("{e}")));
    }
    let probes: Vec<([f32; 6], [f32; 3])> = (0..PROBE_FRAMES)
        .map(|i| {
            (
                std::array::from_fn(|j| 2.0 * wobble(i, j + 20)),
                std::array::from_fn(|j| wobble(i, j + 30)),
            )
        })
        .collect();
    let mut out = vec![0.0; CLASSES];
    let mut g = c.benchmark_group("emission_M40_K4");
    g.throughput(Throughput::Elements(PROBE_FRAMES as u64));
    for model in &models {
        g.bench_with_input(
            BenchmarkId::from_parameter(model.structure()),
            model,
            |b, model| {
                b.iter(|| {
                    let mut total = 0.0;
                    for (prosody, affect) in &probes {
                        model.log_likelihoods(prosody, affect, &mut out);
                        total += out[0];
                    }
                    total
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
