//! Training gestus on your own motion-capture + speech corpus, from the
//! library: open and check the corpus, train a model, save it, and run the
//! streaming pipeline with it on one of the corpus's recordings.
//!
//! A corpus is a folder with a `corpus.toml` naming each session's BVH and
//! WAV (and optionally its affect), its speaker group, and the skeleton's arm
//! joints (`proto/corpus.md`); `gestus corpus import --layout zeggs|beat|genea
//! DIR` writes one for those datasets as distributed, and `gestus corpus
//! synth --out DIR` makes a synthetic one to try this on:
//!
//! ```sh
//! cargo run --release -- corpus synth --out /tmp/corpus --sessions 4 --minutes 1
//! cargo run --release --example train_corpus -- /tmp/corpus /tmp/my.gestus 8
//! cargo run --release -- synth examples/speech.wav --out arms.bvh --model /tmp/my.gestus
//! ```
//!
//! The command line does the same with `gestus train CORPUS --out M`. This
//! example is the training crate's own: it builds on `gestus-core` and
//! `gestus-train` alone, without the server's async runtime.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use gestus_core::audio::wav::WavSource;
use gestus_core::model::Model;
use gestus_core::pipeline::{Pipeline, PipelineConfig};
use gestus_train::corpus::Corpus;
use gestus_train::train::{train, TrainConfig};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (corpus_dir, model_path) = match args.as_slice() {
        [c, m] | [c, m, _] => (c, m),
        _ => anyhow::bail!("usage: train_corpus CORPUS_DIR OUT_MODEL [CLASSES]"),
    };
    let classes = match args.get(2) {
        Some(n) => n.parse().context("CLASSES must be a whole number")?,
        None => TrainConfig::default().classes,
    };

    // Opening checks every session (files, lengths, joints, affect) and
    // reports all problems at once.
    let corpus = Corpus::open(corpus_dir)?;
    let frames: usize = corpus.sessions().iter().map(|s| s.frames()).sum();
    println!(
        "corpus {}: {} sessions in {} groups, {:.1} min",
        corpus.name(),
        corpus.sessions().len(),
        corpus.groups().len(),
        frames as f64 / gestus_core::clock::FPS as f64 / 60.0
    );

    let config = TrainConfig {
        classes,
        progress: true,
        ..TrainConfig::default()
    };
    let (model, report) = train(&corpus, &config)?;
    println!(
        "trained in {:.1} s: {} gestures clustered into {classes} classes",
        report.total.as_secs_f64(),
        report.gestures
    );
    model.save(model_path)?;
    let model = Model::load(model_path)?;
    print!("{}", model.summary());

    // The saved model drives the same streaming pipeline `gestus serve` runs.
    let wav = corpus.sessions()[0].wav_path();
    let mut source = WavSource::open(wav)?;
    let pipeline_config = PipelineConfig {
        sample_rate_hz: source.sample_rate_hz(),
        channels: source.channels(),
        structure: "p|ahat".parse()?,
        lag_frames: 40,
        affect: None,
        emission_weight: None,
    };
    let mut pipeline = Pipeline::new(&model, &pipeline_config)?;
    let mut per_class: BTreeMap<usize, usize> = BTreeMap::new();
    let mut on_frame =
        |f: &gestus_core::animation::Frame| *per_class.entry(f.class).or_default() += 1;
    let mut failure = None;
    source.stream_pcm(&mut |pcm| {
        if failure.is_none() {
            failure = pipeline.push_f32(pcm, &mut on_frame).err();
        }
    })?;
    if let Some(e) = failure {
        return Err(e.into());
    }
    pipeline.finish(&mut on_frame)?;
    println!(
        "{}: {} frames; frames per gesture class: {per_class:?}",
        wav.display(),
        per_class.values().sum::<usize>()
    );
    Ok(())
}
