//! Zero heap allocations per frame: a counting global allocator watches
//! `EmissionModel::log_likelihoods` for every structure kind (diagonal `p`
//! and `a`, full `ap`, the conditional `p|a`, `p|ahat` and a subset).

use gestus_core::hsmm::emission::{ClassFrames, EmissionModel};
use gestus_core::hsmm::Structure;

use crate::counting_alloc::allocations_in;

/// A deterministic pseudo-random value in [−1, 1) (no RNG crate needed).
fn wobble(i: usize, j: usize) -> f32 {
    let h = (i as u64 * 2_654_435_761 + j as u64 * 40_503) % 10_007;
    h as f32 / 5_003.5 - 1.0
}

fn frames(classes: usize, per_class: usize) -> Vec<ClassFrames> {
    (0..classes)
        .map(|c| ClassFrames {
            prosody: (0..per_class)
                .map(|i| std::array::from_fn(|j| c as f32 + 2.0 * wobble(i, j)))
                .collect(),
            affect: (0..per_class)
                .map(|i| std::array::from_fn(|j| 0.5 * wobble(i, j + 6)))
                .collect(),
        })
        .collect()
}

#[test]
fn log_likelihoods_allocate_nothing() {
    // The counter itself must see an allocation, or this test proves nothing.
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 64]))),
        1
    );
    let frames = frames(6, 300);
    let joint = EmissionModel::fit(Structure::Joint, &frames, 3, 0)
        .unwrap()
        .model;
    let mut models = vec![
        EmissionModel::fit(Structure::Prosody, &frames, 3, 0)
            .unwrap()
            .model,
        EmissionModel::fit(Structure::Affect, &frames, 3, 0)
            .unwrap()
            .model,
    ];
    for name in ["ap", "p|a", "p|ahat", "p|VD"] {
        models.push(joint.derive(name.parse().unwrap()).unwrap());
    }
    let mut out = vec![0.0; 6];
    for model in &models {
        let mut checksum = 0.0;
        let allocations = allocations_in(|| {
            for i in 0..1000 {
                let prosody = std::array::from_fn(|j| 3.0 * wobble(i, j));
                let affect = std::array::from_fn(|j| wobble(i, j + 6));
                model.log_likelihoods(&prosody, &affect, &mut out);
                checksum += out.iter().sum::<f64>();
            }
        });
        assert!(checksum.is_finite(), "{}", model.structure());
        assert_eq!(
            allocations,
            0,
            "`{}`: {allocations} allocations in 1000 frames",
            model.structure()
        );
    }
}
