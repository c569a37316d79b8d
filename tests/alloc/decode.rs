//! Zero heap allocations per frame in the fixed-lag decoder after `new`: a
//! counting global allocator watches pushes, provisional decisions, finish
//! and reset at the paper's M = 40, D = 200.

use gestus_core::hsmm::decode::FixedLagDecoder;
use gestus_core::hsmm::{Hsmm, D_MAX_FRAMES};
use ndarray::Array2;

use crate::counting_alloc::allocations_in;

#[test]
fn fixed_lag_decoder_does_not_allocate_per_frame() {
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 64]))),
        1
    );
    let (m, d) = (40, D_MAX_FRAMES);
    // Peaked durations, uniform transitions.
    let initial = ndarray::Array1::from_elem(m, 1.0 / m as f64);
    let transition = Array2::from_shape_fn(
        (m, m),
        |(i, j)| {
            if i == j {
                0.0
            } else {
                1.0 / (m - 1) as f64
            }
        },
    );
    let mut duration = Array2::from_shape_fn((m, d), |(i, c)| {
        let mean = 10.0 + 4.0 * i as f64;
        (-(c as f64 - mean).powi(2) / (2.0 * 15.0f64.powi(2))).exp() + 1e-6
    });
    duration.rows_mut().into_iter().for_each(|mut r| {
        let s = r.sum();
        r /= s
    });
    let hsmm = Hsmm::new(initial.view(), transition.view(), duration.view()).unwrap();
    let mut seed = 1u64;
    let frames = 3000;
    let e: Vec<f64> = (0..frames * m)
        .map(|_| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            -((seed >> 11) as f64 / (1u64 << 53) as f64) * 8.0
        })
        .collect();
    let mut dec = FixedLagDecoder::new(&hsmm, 40);
    let mut committed = 0usize;
    let mut checksum = 0.0;
    let allocations = allocations_in(|| {
        for round in 0..2 {
            for row in e.chunks_exact(m) {
                if dec.push(row).unwrap().is_some() {
                    committed += 1;
                }
                checksum += dec.provisional().expected_remaining_frames;
            }
            // Bad input is refused without allocating too.
            assert!(dec.push(&e[..m - 1]).is_err());
            if round == 0 {
                dec.finish(|_| committed += 1);
            } else {
                dec.reset();
            }
        }
    });
    println!("{committed} labels committed, {allocations} allocations (checksum {checksum})");
    assert_eq!(committed, 2 * frames - 40);
    assert_eq!(allocations, 0);
}
