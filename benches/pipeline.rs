//! Where a stream's time goes: every stage of the synthesis [`Pipeline`] on
//! its own, fed the previous stage's real output, on the default model
//! (structure `p|ahat`, lag 1 s), and the whole pipeline end to end. One
//! core, 60 s of the project's synthetic speech.
//!
//! Prints criterion's report, then a table of µs per 25 ms frame for each
//! stage (resample 44.1 → 16 kHz, prosody, affect SVRs, emission scores,
//! decoder, animator, frame fill) and the whole pipeline's real-time factor
//! (16 kHz in, as `gestus synth` on a 16 kHz file; 44.1 kHz in, as a
//! browser client). Run with `cargo bench --bench pipeline`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, BatchSize, Criterion, Throughput};
use gestus::affect::AffectEstimator;
use gestus::animation::{
    predicted_remaining_frames, AnimatorInput, Frame, Pose, StreamingAnimator, UnitPool,
};
use gestus::audio::AudioInput;
use gestus::corpus::speech::{synthesise, Voice};
use gestus::hsmm::decode::FixedLagDecoder;
use gestus::hsmm::emission::Structure;
use gestus::model::Model;
use gestus::pipeline::{Pipeline, PipelineConfig};
use gestus::prosody::{ProsodyExtractor, ProsodyFrame};

const SECONDS: f64 = 60.0;
const LAG_FRAMES: usize = 40;
const CHUNK_MS: usize = 10;
const STRUCTURE: &str = "p|ahat";
/// The pipeline's candidates per class (`pipeline::CANDIDATES_PER_CLASS`).
const CANDIDATES_PER_CLASS: usize = 64;

/// Every stage's input, computed once by running the stages in order.
struct Data {
    model: Model,
    structure: Structure,
    /// A pool no animator has used: its unit-selection bound cache is empty,
    /// as for a session with a pool of its own.
    cold_pool: UnitPool,
    /// The pool the stage inputs were made with (its cache warm), as a
    /// server shares one between sessions.
    warm_pool: Arc<UnitPool>,
    audio_16k: Vec<f32>,
    audio_44k1: Vec<f32>,
    prosody: Vec<ProsodyFrame>,
    affect: Vec<[f32; 3]>,
    scores: Vec<Vec<f64>>,
    animator_inputs: Vec<AnimatorInput>,
    poses: Vec<(usize, Pose)>,
}

/// `x` at 16 kHz linearly interpolated to 44.1 kHz (input for the resampler).
fn to_44k1(x: &[f32]) -> Vec<f32> {
    let n = x.len() * 441 / 160;
    (0..n)
        .map(|i| {
            let t = i as f64 * 160.0 / 441.0;
            let k = t as usize;
            let f = (t - k as f64) as f32;
            let a = x[k.min(x.len() - 1)];
            let b = x[(k + 1).min(x.len() - 1)];
            a + f * (b - a)
        })
        .collect()
}

fn run_prosody(model: &Model, audio: &[f32]) -> Vec<ProsodyFrame> {
    let mut e = ProsodyExtractor::new(model.prosody.clone().check().unwrap());
    let mut out = Vec::new();
    for c in audio.chunks(16 * CHUNK_MS) {
        e.process(c, &mut |f| out.push(*f));
    }
    e.finish(&mut |f| out.push(*f));
    out
}

impl Data {
    fn new() -> Data {
        let model = Model::default_model().unwrap_or_else(|e| panic!("{e}"));
        let structure: Structure = STRUCTURE.parse().unwrap();
        let cold_pool = UnitPool::new(&model.pool, &model.skeleton, CANDIDATES_PER_CLASS).unwrap();
        let warm_pool = Arc::new(cold_pool.clone());
        let audio_16k = synthesise(SECONDS, &Voice::default(), &[], 3).samples;
        let audio_44k1 = to_44k1(&audio_16k);
        let prosody = run_prosody(&model, &audio_16k);
        let mut estimator = AffectEstimator::new(model.affect.clone()).unwrap();
        let affect: Vec<[f32; 3]> = prosody
            .iter()
            .map(|f| estimator.process(f).unwrap())
            .collect();
        let emission = model.emission_model(structure).unwrap();
        let scores: Vec<Vec<f64>> = prosody
            .iter()
            .zip(&affect)
            .map(|(f, a)| {
                let mut s = vec![0.0; model.classes()];
                emission.log_likelihoods(&f.features, a, &mut s);
                s
            })
            .collect();
        let mut decoder = FixedLagDecoder::new(&model.hsmm().unwrap(), LAG_FRAMES);
        let mut animator_inputs = Vec::new();
        for (k, s) in scores.iter().enumerate() {
            if let Some(c) = decoder.push(s).unwrap() {
                animator_inputs.push(AnimatorInput {
                    class: c.class,
                    remaining_frames: predicted_remaining_frames(c, &decoder.provisional(), k),
                    speech_active: true,
                    affect: affect[c.frame].map(f64::from),
                });
            }
        }
        let mut animator = StreamingAnimator::new(Arc::clone(&warm_pool));
        let poses = animator_inputs
            .iter()
            .map(|i| (i.class, *animator.push(i).unwrap()))
            .collect();
        Data {
            model,
            structure,
            cold_pool,
            warm_pool,
            audio_16k,
            audio_44k1,
            prosody,
            affect,
            scores,
            animator_inputs,
            poses,
        }
    }

    fn frames(&self) -> usize {
        self.prosody.len()
    }

    fn pipeline(&self, rate_hz: u32, pool: Option<&Arc<UnitPool>>) -> Pipeline {
        let config = PipelineConfig {
            sample_rate_hz: rate_hz,
            channels: 1,
            structure: self.structure,
            lag_frames: LAG_FRAMES,
            affect: None,
        };
        match pool {
            Some(pool) => Pipeline::with_pool(&self.model, Arc::clone(pool), &config),
            None => Pipeline::new(&self.model, &config),
        }
        .unwrap()
    }
}

/// One stage, run over the whole input; returns frames processed.
struct Stage {
    name: &'static str,
    run: Box<dyn Fn(&Data) -> usize>,
}

fn stages() -> Vec<Stage> {
    let stage = |name, run: Box<dyn Fn(&Data) -> usize>| Stage { name, run };
    vec![
        stage(
            "resample 44.1 -> 16 kHz",
            Box::new(|d| {
                let mut a = AudioInput::new(44_100, 1).unwrap();
                let mut samples = 0;
                for c in d.audio_44k1.chunks(441 * CHUNK_MS / 10) {
                    a.process_f32(c, &mut |s| samples += s.len()).unwrap();
                }
                a.finish(&mut |s| samples += s.len()).unwrap();
                samples / 400
            }),
        ),
        stage(
            "prosody",
            Box::new(|d| run_prosody(&d.model, &d.audio_16k).len()),
        ),
        stage(
            "affect SVRs",
            Box::new(|d| {
                let mut e = AffectEstimator::new(d.model.affect.clone()).unwrap();
                let mut sum = 0.0;
                for f in &d.prosody {
                    sum += e.process(f).unwrap()[0];
                }
                std::hint::black_box(sum);
                d.prosody.len()
            }),
        ),
        stage(
            "emission scores",
            Box::new(|d| {
                let emission = d.model.emission_model(d.structure).unwrap();
                let mut out = vec![0.0; d.model.classes()];
                for (f, a) in d.prosody.iter().zip(&d.affect) {
                    emission.log_likelihoods(&f.features, a, &mut out);
                    std::hint::black_box(&out);
                }
                d.prosody.len()
            }),
        ),
        stage(
            "fixed-lag decoder",
            Box::new(|d| {
                let mut decoder = FixedLagDecoder::new(&d.model.hsmm().unwrap(), LAG_FRAMES);
                for s in &d.scores {
                    std::hint::black_box(decoder.push(s).unwrap());
                    std::hint::black_box(decoder.provisional());
                }
                d.scores.len()
            }),
        ),
        stage(
            "animator, own pool",
            Box::new(|d| animate(d, Arc::new(d.cold_pool.clone()))),
        ),
        stage(
            "animator, shared pool",
            Box::new(|d| animate(d, Arc::clone(&d.warm_pool))),
        ),
        stage(
            "frame fill",
            Box::new(|d| {
                let mut frame = Frame::new(&d.model.skeleton).unwrap();
                for (k, (class, pose)) in d.poses.iter().enumerate() {
                    frame.fill(k as u64, *class, pose);
                    std::hint::black_box(&frame);
                }
                d.poses.len()
            }),
        ),
    ]
}

fn animate(d: &Data, pool: Arc<UnitPool>) -> usize {
    let mut animator = StreamingAnimator::new(pool);
    for i in &d.animator_inputs {
        std::hint::black_box(animator.push(i).unwrap());
    }
    d.animator_inputs.len()
}

/// The whole pipeline at `rate_hz` in, 10 ms chunks, with its own gesture
/// pool or a shared one; returns frames out.
fn whole(d: &Data, rate_hz: u32, pool: Option<&Arc<UnitPool>>) -> usize {
    let (audio, chunk) = if rate_hz == 16_000 {
        (&d.audio_16k, 16 * CHUNK_MS)
    } else {
        (&d.audio_44k1, 441 * CHUNK_MS / 10)
    };
    let mut p = d.pipeline(rate_hz, pool);
    let mut frames = 0;
    for c in audio.chunks(chunk) {
        p.push_f32(c, &mut |_| frames += 1).unwrap();
    }
    p.finish(&mut |_| frames += 1).unwrap();
    frames
}

fn bench(c: &mut Criterion) {
    let d = Data::new();
    let mut g = c.benchmark_group("pipeline_stage_60s");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(d.frames() as u64));
    for s in stages() {
        g.bench_function(s.name, |b| {
            b.iter_batched(|| (), |()| (s.run)(&d), BatchSize::PerIteration)
        });
    }
    g.bench_function("whole pipeline 16 kHz", |b| {
        b.iter(|| whole(&d, 16_000, None))
    });
    g.finish();
}

/// Best of `reps` runs: seconds per run and the count it returned.
fn best_of(reps: usize, f: impl Fn() -> usize) -> (f64, usize) {
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..reps {
        let start = Instant::now();
        n = f();
        best = best.min(start.elapsed().as_secs_f64());
    }
    (best, n)
}

/// The figures the README quotes, measured directly (best of 5 runs, so a
/// neighbour's build on the shared machine does not inflate them).
fn summary() {
    let d = Data::new();
    let reps = 5;
    println!(
        "\nper-stage cost, {SECONDS} s of speech, default model, structure {STRUCTURE}, \
         lag {LAG_FRAMES} frames ({} frames):",
        d.frames()
    );
    let mut stage_sum = 0.0;
    for s in stages() {
        let (secs, frames) = best_of(reps, || (s.run)(&d));
        let us = secs * 1e6 / frames as f64;
        if s.name.starts_with("resample") {
            println!("  {:<26} {us:>8.2} µs/frame (44.1 kHz input only)", s.name);
        } else if s.name.ends_with("shared pool") {
            println!(
                "  {:<26} {us:>8.2} µs/frame (server, after warm-up)",
                s.name
            );
        } else {
            stage_sum += us;
            println!("  {:<26} {us:>8.2} µs/frame", s.name);
        }
    }
    println!(
        "  {:<26} {stage_sum:>8.2} µs/frame",
        "sum of stages (16 kHz)"
    );
    for (rate_hz, pool, what) in [
        (16_000, None, "own pool"),
        (44_100, None, "own pool"),
        (16_000, Some(&d.warm_pool), "shared warm pool"),
    ] {
        let (secs, frames) = best_of(reps, || whole(&d, rate_hz, pool));
        assert_eq!(frames, d.frames(), "one frame out per frame in");
        let us = secs * 1e6 / frames as f64;
        println!(
            "whole pipeline, {:.1} kHz in, {what}: {us:.2} µs/frame, \
             real-time factor {:.0}× on one core",
            rate_hz as f64 / 1000.0,
            SECONDS / secs
        );
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
