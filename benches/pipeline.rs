//! Where a stream's time goes: every stage of the synthesis [`Pipeline`] on
//! its own, fed the previous stage's real output, on the default model
//! (structure `p|ahat`, lag 1 s), and the whole pipeline end to end. One
//! core, 60 s of the project's synthetic speech.
//!
//! Prints criterion's report, then a table of µs per 25 ms frame for each
//! stage (resample 44.1 → 16 kHz, prosody, affect SVRs, emission scores,
//! decoder, animator, frame fill) and the whole pipeline's real-time factor
//! (16 kHz in, as `gestus synth` on a 16 kHz file; 44.1 kHz in, as a
//! browser client), in CPU time of the bench's thread (see `Laps`). Run with
//! `cargo bench --bench pipeline`.

use std::sync::Arc;
use std::time::Duration;

use criterion::{criterion_group, BatchSize, Criterion, Throughput};
use gestus_core::affect::AffectEstimator;
use gestus_core::animation::{
    identity_pose, predicted_remaining_frames, AnimatorInput, ForearmRoll, Frame, Pose,
    StreamingAnimator, UnitPool, Wander, WANDER_RMS_RAD,
};
use gestus_core::audio::AudioInput;
use gestus_core::hsmm::decode::FixedLagDecoder;
use gestus_core::hsmm::Structure;
use gestus_core::model::Model;
use gestus_core::pipeline::{Pipeline, PipelineConfig, SharedModel};
use gestus_core::prosody::{ProsodyExtractor, ProsodyFrame};
use gestus_train::corpus::speech::{synthesise, Voice};

#[path = "common/cpu.rs"]
mod cpu;
use cpu::thread_cpu_s;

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
    /// The model's shared tables, whose pool the stage inputs were made with
    /// (its cache warm), as a
    /// server shares one between sessions.
    shared: Arc<SharedModel>,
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
    let mut e = ProsodyExtractor::new(model.prosody_params().unwrap());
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
        let shared = SharedModel::new(&model).unwrap();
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
        let mut animator = StreamingAnimator::new(Arc::clone(shared.pool()));
        let poses = animator_inputs
            .iter()
            .map(|i| (i.class, *animator.push(i).unwrap()))
            .collect();
        Data {
            model,
            structure,
            cold_pool,
            shared,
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

    fn pipeline(&self, rate_hz: u32, shared: Option<&SharedModel>) -> Pipeline {
        let config = PipelineConfig {
            sample_rate_hz: rate_hz,
            channels: 1,
            structure: self.structure,
            lag_frames: LAG_FRAMES,
            affect: None,
            emission_weight: None,
        };
        match shared {
            Some(shared) => Pipeline::with_shared(&self.model, shared, &config),
            None => Pipeline::new(&self.model, &config),
        }
        .unwrap()
    }
}

/// Frames per timed block.
const BLOCK_FRAMES: usize = 100;

/// CPU time ([`thread_cpu_s`]) of each block of a run, and the least time
/// each block took over all runs: the sum of the per-block minima is the
/// cost with the least interference from the neighbours' caches.
#[derive(Default)]
struct Laps {
    best: Vec<f64>,
    current: Vec<f64>,
    last: Option<f64>,
}

impl Laps {
    /// Starts timing a run (after its set-up).
    fn start(&mut self) {
        self.current.clear();
        self.last = Some(thread_cpu_s());
    }

    /// Ends a block.
    fn lap(&mut self) {
        let now = thread_cpu_s();
        if let Some(last) = self.last.replace(now) {
            self.current.push(now - last);
        }
    }

    /// Ends the run: its last block, and the minima.
    fn end(&mut self) {
        self.lap();
        self.last = None;
        if self.best.len() < self.current.len() {
            self.best.resize(self.current.len(), f64::INFINITY);
        }
        for (b, c) in self.best.iter_mut().zip(&self.current) {
            *b = b.min(*c);
        }
    }

    fn total_s(&self) -> f64 {
        self.best.iter().sum()
    }
}

/// One stage, run over the whole input, calling `Laps::start` after its
/// set-up and `Laps::lap` every [`BLOCK_FRAMES`]; returns frames processed.
struct Stage {
    name: &'static str,
    run: StageRun,
}

type StageRun = Box<dyn Fn(&Data, &mut Laps) -> usize>;

fn stages() -> Vec<Stage> {
    let stage = |name, run: StageRun| Stage { name, run };
    vec![
        stage(
            "resample 44.1 -> 16 kHz",
            Box::new(|d, laps| {
                let mut a = AudioInput::new(44_100, 1).unwrap();
                let mut samples = 0;
                laps.start();
                for (i, c) in d.audio_44k1.chunks(441 * CHUNK_MS / 10).enumerate() {
                    a.process_f32(c, &mut |s| samples += s.len()).unwrap();
                    if (i + 1) % (BLOCK_FRAMES * 25 / CHUNK_MS) == 0 {
                        laps.lap();
                    }
                }
                a.finish(&mut |s| samples += s.len()).unwrap();
                laps.end();
                samples / 400
            }),
        ),
        stage(
            "prosody",
            Box::new(|d, laps| {
                let mut e = ProsodyExtractor::new(d.model.prosody_params().unwrap());
                let mut frames = 0;
                laps.start();
                for (i, c) in d.audio_16k.chunks(16 * CHUNK_MS).enumerate() {
                    e.process(c, &mut |_| frames += 1);
                    if (i + 1) % (BLOCK_FRAMES * 25 / CHUNK_MS) == 0 {
                        laps.lap();
                    }
                }
                e.finish(&mut |_| frames += 1);
                laps.end();
                frames
            }),
        ),
        stage(
            "affect SVRs",
            Box::new(|d, laps| {
                let mut e = AffectEstimator::new(d.model.affect.clone()).unwrap();
                let mut sum = 0.0;
                laps.start();
                for (k, f) in d.prosody.iter().enumerate() {
                    sum += e.process(f).unwrap()[0];
                    block_end(k, laps);
                }
                laps.end();
                std::hint::black_box(sum);
                d.prosody.len()
            }),
        ),
        stage(
            "emission scores",
            Box::new(|d, laps| {
                let emission = d.model.emission_model(d.structure).unwrap();
                let mut out = vec![0.0; d.model.classes()];
                laps.start();
                for (k, (f, a)) in d.prosody.iter().zip(&d.affect).enumerate() {
                    emission.log_likelihoods(&f.features, a, &mut out);
                    std::hint::black_box(&out);
                    block_end(k, laps);
                }
                laps.end();
                d.prosody.len()
            }),
        ),
        stage(
            "fixed-lag decoder",
            Box::new(|d, laps| {
                let mut decoder = FixedLagDecoder::new(&d.model.hsmm().unwrap(), LAG_FRAMES);
                laps.start();
                for (k, s) in d.scores.iter().enumerate() {
                    std::hint::black_box(decoder.push(s).unwrap());
                    std::hint::black_box(decoder.provisional());
                    block_end(k, laps);
                }
                laps.end();
                d.scores.len()
            }),
        ),
        stage(
            "animator, own pool",
            Box::new(|d, laps| animate(d, Arc::new(d.cold_pool.clone()), laps)),
        ),
        stage(
            "animator, shared pool",
            Box::new(|d, laps| animate(d, Arc::clone(d.shared.pool()), laps)),
        ),
        stage(
            "forearm roll",
            Box::new(|d, laps| {
                let roll = ForearmRoll::for_pool(&d.model.skeleton, d.shared.pool());
                assert!(roll.is_on(), "the default model's pool gets the roll");
                on_each_pose(d, laps, |pose, _| roll.apply(pose))
            }),
        ),
        stage(
            "wander",
            Box::new(|d, laps| {
                let mut wander = Wander::new(&d.model.skeleton, WANDER_RMS_RAD);
                on_each_pose(d, laps, |pose, k| wander.apply(pose, k as u64, true))
            }),
        ),
        stage(
            "frame fill",
            Box::new(|d, laps| {
                let mut frame = Frame::new(&d.model.skeleton).unwrap();
                laps.start();
                for (k, (class, pose)) in d.poses.iter().enumerate() {
                    frame.fill(k as u64, *class, pose);
                    std::hint::black_box(&frame);
                    block_end(k, laps);
                }
                laps.end();
                d.poses.len()
            }),
        ),
    ]
}

/// `f` on a copy of each of the animator's poses in turn (with its frame
/// index), timed; returns the frames.
fn on_each_pose(d: &Data, laps: &mut Laps, mut f: impl FnMut(&mut Pose, usize)) -> usize {
    let mut pose = identity_pose();
    laps.start();
    for (k, (_, p)) in d.poses.iter().enumerate() {
        pose = *p;
        f(&mut pose, k);
        std::hint::black_box(&pose);
        block_end(k, laps);
    }
    laps.end();
    std::hint::black_box(pose);
    d.poses.len()
}

/// Ends a block after item `k` if it is the block's last.
fn block_end(k: usize, laps: &mut Laps) {
    if (k + 1).is_multiple_of(BLOCK_FRAMES) {
        laps.lap();
    }
}

fn animate(d: &Data, pool: Arc<UnitPool>, laps: &mut Laps) -> usize {
    let mut animator = StreamingAnimator::new(pool);
    laps.start();
    for (k, i) in d.animator_inputs.iter().enumerate() {
        std::hint::black_box(animator.push(i).unwrap());
        block_end(k, laps);
    }
    laps.end();
    d.animator_inputs.len()
}

/// The whole pipeline at `rate_hz` in, 10 ms chunks, with its own gesture
/// pool or a shared one; returns frames out.
fn whole(d: &Data, rate_hz: u32, shared: Option<&SharedModel>, laps: &mut Laps) -> usize {
    let (audio, chunk) = if rate_hz == 16_000 {
        (&d.audio_16k, 16 * CHUNK_MS)
    } else {
        (&d.audio_44k1, 441 * CHUNK_MS / 10)
    };
    let mut p = d.pipeline(rate_hz, shared);
    let mut frames = 0;
    laps.start();
    for (i, c) in audio.chunks(chunk).enumerate() {
        p.push_f32(c, &mut |_| frames += 1).unwrap();
        if (i + 1) % (BLOCK_FRAMES * 25 / CHUNK_MS) == 0 {
            laps.lap();
        }
    }
    p.finish(&mut |_| frames += 1).unwrap();
    laps.end();
    frames
}

fn bench(c: &mut Criterion) {
    let d = Data::new();
    let mut g = c.benchmark_group("pipeline_stage_60s");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(d.frames() as u64));
    for s in stages() {
        g.bench_function(s.name, |b| {
            b.iter_batched(
                Laps::default,
                |mut laps| (s.run)(&d, &mut laps),
                BatchSize::PerIteration,
            )
        });
    }
    g.bench_function("whole pipeline 16 kHz", |b| {
        b.iter(|| whole(&d, 16_000, None, &mut Laps::default()))
    });
    g.finish();
}

/// `reps` runs of `f`: the sum of the per-block minima (see [`Laps`]), in
/// seconds, and the count `f` returned.
fn best_of(reps: usize, f: impl Fn(&mut Laps) -> usize) -> (f64, usize) {
    let mut laps = Laps::default();
    let mut n = 0;
    for _ in 0..reps {
        n = f(&mut laps);
    }
    (laps.total_s(), n)
}

/// The figures the README quotes, measured directly: each block of 100
/// frames at the least CPU time it took over 10 runs, so that a
/// neighbour's build on the shared machine does not inflate them.
fn summary() {
    let d = Data::new();
    let reps = 10;
    println!(
        "\nper-stage cost, {SECONDS} s of speech, default model, structure {STRUCTURE}, \
         lag {LAG_FRAMES} frames ({} frames):",
        d.frames()
    );
    let mut stage_sum = 0.0;
    for s in stages() {
        let (secs, frames) = best_of(reps, |laps| (s.run)(&d, laps));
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
    for (rate_hz, shared, what) in [
        (16_000, None, "own tables"),
        (44_100, None, "own tables"),
        (16_000, Some(&*d.shared), "shared tables"),
    ] {
        let (secs, frames) = best_of(reps, |laps| whole(&d, rate_hz, shared, laps));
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
