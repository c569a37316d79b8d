//! Decoder cost at the paper's size, M = 40 classes and D = 200 frames, on
//! random log emissions: the fixed-lag decoder per pushed frame (L = 40, one
//! second) and the offline Viterbi decoder per frame of a 60 s sequence.
//! Prints criterion's report and then the per-frame figures, among them the
//! fixed-lag decoder's when 500 streams take turns (as a server's sessions
//! do: each stream's lattice is then cold), by CPU time of the thread; and
//! the same for the default model's decoder on `p` emissions of synthetic
//! speech, whose peaked duration pmfs let the decoder skip most of its
//! lattice (random pmfs let it skip little). Run with
//! `cargo bench --bench decode`.

use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion, Throughput};
use gestus_core::hsmm::decode::{viterbi, DecoderTables, FixedLagDecoder};
use gestus_core::hsmm::{Hsmm, D_MAX_FRAMES};
use gestus_core::model::Model;
use gestus_core::prosody::ProsodyExtractor;
use gestus_train::corpus::speech::{synthesise, Voice};
use ndarray::Array2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STATES: usize = 40;
const LAG_FRAMES: usize = 40;
const FRAMES: usize = 2400;
const STREAMS: usize = 500;

#[path = "common/cpu.rs"]
mod cpu;
use cpu::thread_cpu_s;

/// A random HSMM with every transition and duration possible.
fn model(rng: &mut ChaCha8Rng) -> Hsmm {
    let (m, d) = (STATES, D_MAX_FRAMES);
    let mut pmf = |n: usize| {
        let w: Vec<f64> = (0..n).map(|_| 0.1 + rng.random::<f64>()).collect();
        let s: f64 = w.iter().sum();
        w.into_iter().map(|p| p / s).collect::<Vec<_>>()
    };
    let initial = ndarray::Array1::from(pmf(m));
    let mut transition = Array2::zeros((m, m));
    for i in 0..m {
        let row = pmf(m - 1);
        for (k, p) in row.into_iter().enumerate() {
            transition[[i, if k < i { k } else { k + 1 }]] = p;
        }
    }
    let mut duration = Array2::zeros((m, d));
    for i in 0..m {
        for (c, p) in pmf(d).into_iter().enumerate() {
            duration[[i, c]] = p;
        }
    }
    Hsmm::new(initial.view(), transition.view(), duration.view()).unwrap()
}

fn setup() -> (Hsmm, Array2<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let hsmm = model(&mut rng);
    let e = Array2::from_shape_fn((FRAMES, STATES), |_| -10.0 * rng.random::<f64>());
    (hsmm, e)
}

fn bench(c: &mut Criterion) {
    let (hsmm, e) = setup();
    let mut g = c.benchmark_group("decode");
    g.sample_size(20).measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(1));
    let mut dec = FixedLagDecoder::new(&hsmm, LAG_FRAMES);
    let rows: Vec<&[f64]> = e
        .rows()
        .into_iter()
        .map(|r| r.to_slice().unwrap())
        .collect();
    let mut t = 0;
    g.bench_function("fixed_lag_push_m40_d200_l40", |b| {
        b.iter(|| {
            t = (t + 1) % FRAMES;
            dec.push(rows[t]).unwrap()
        })
    });
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("offline_viterbi_m40_d200_60s", |b| {
        b.iter(|| viterbi(&hsmm, e.view()).unwrap().log_score)
    });
    g.finish();
}

/// The default model's HSMM and its `p` log emissions of 60 s of
/// synthetic speech.
fn default_model_setup() -> (Hsmm, Array2<f64>) {
    let model = Model::default_model().unwrap();
    let emissions = model.emission_model("p".parse().unwrap()).unwrap();
    let speech = synthesise(60.0, &Voice::default(), &[], 1).samples;
    let mut extractor = ProsodyExtractor::new(model.prosody_params().unwrap());
    let m = emissions.classes();
    let mut rows = Vec::new();
    let mut push = |f: &gestus_core::prosody::ProsodyFrame| {
        let start = rows.len();
        rows.resize(start + m, 0.0);
        emissions.log_likelihoods(&f.features, &Default::default(), &mut rows[start..]);
    };
    extractor.process(&speech, &mut push);
    extractor.finish(&mut push);
    let e = Array2::from_shape_vec((rows.len() / m, m), rows).unwrap();
    (model.hsmm().unwrap(), e)
}

/// CPU time per push of `STREAMS` fixed-lag decoders taking turns on `e`'s
/// rows, each at its own offset.
fn taking_turns(hsmm: &Hsmm, e: &Array2<f64>) -> f64 {
    let tables = DecoderTables::new(hsmm);
    let mut decoders: Vec<FixedLagDecoder> = (0..STREAMS)
        .map(|_| FixedLagDecoder::with_tables(tables.clone(), LAG_FRAMES))
        .collect();
    let mut rounds = |n: usize| {
        for r in 0..n {
            for (i, dec) in decoders.iter_mut().enumerate() {
                let row = e.row((r + i * 37) % e.nrows());
                dec.push(row.to_slice().unwrap()).unwrap();
            }
        }
    };
    // Past the first renormalisation, the lattices all written.
    rounds(2 * hsmm.max_duration_frames());
    let start = thread_cpu_s();
    rounds(400);
    (thread_cpu_s() - start) / (400 * STREAMS) as f64
}

/// The per-frame figures, measured directly.
fn summary() {
    let (hsmm, e) = setup();
    let mut dec = FixedLagDecoder::new(&hsmm, LAG_FRAMES);
    let reps = 3;
    let start = Instant::now();
    let mut committed = 0;
    for _ in 0..reps {
        for row in e.rows() {
            committed += usize::from(dec.push(row.to_slice().unwrap()).unwrap().is_some());
        }
        dec.finish(|_| committed += 1);
    }
    let per_frame = start.elapsed().as_secs_f64() / (reps * FRAMES) as f64;
    println!(
        "decode fixed-lag (M = {STATES}, D = {D_MAX_FRAMES}, L = {LAG_FRAMES}): {:.2} µs per frame ({:.0}× real time at 40 fps), {committed} labels",
        per_frame * 1e6,
        0.025 / per_frame
    );
    println!(
        "decode fixed-lag, {STREAMS} streams taking turns: {:.2} µs per frame (CPU time)",
        taking_turns(&hsmm, &e) * 1e6
    );
    let (default_hsmm, default_e) = default_model_setup();
    let mut dec = FixedLagDecoder::new(&default_hsmm, LAG_FRAMES);
    let start = thread_cpu_s();
    for row in default_e.rows() {
        dec.push(row.to_slice().unwrap()).unwrap();
    }
    let one = (thread_cpu_s() - start) / default_e.nrows() as f64;
    println!(
        "decode fixed-lag, default model (M = {}, D = {}, L = {LAG_FRAMES}, `p` emissions of synthetic speech): one stream {:.2} µs per frame, {STREAMS} streams taking turns {:.2} µs (CPU time)",
        default_hsmm.states(),
        default_hsmm.max_duration_frames(),
        one * 1e6,
        taking_turns(&default_hsmm, &default_e) * 1e6
    );
    let start = Instant::now();
    let path = viterbi(&hsmm, e.view()).unwrap();
    let per_frame = start.elapsed().as_secs_f64() / FRAMES as f64;
    println!(
        "decode offline Viterbi (M = {STATES}, D = {D_MAX_FRAMES}, T = {FRAMES}): {:.2} µs per frame, {} segments",
        per_frame * 1e6,
        path.segments.len()
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
