//! Zero heap allocations per frame after warm-up over the whole composed
//! pipeline, as `gestus synth` and every server session run it: 16 kHz
//! audio in 10 ms chunks through the audio input, prosody, affect, the emission
//! scores, the fixed-lag decoder and the animator, with the built-in model,
//! whose pool gets the forearm's roll and the wander, into the output frame.
//! The speech is the repository's own sample, repeated with silences
//! between, so that classes change, the arms go to rest and leave it.

use gestus_core::hsmm::Structure;
use gestus_core::model::Model;
use gestus_core::pipeline::{Pipeline, PipelineConfig};

use crate::counting_alloc::allocations_in;

/// `examples/speech.wav` (16 kHz mono), as f32.
fn speech() -> (u32, Vec<f32>) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/speech.wav");
    let mut wav = hound::WavReader::open(path).unwrap();
    let rate = wav.spec().sample_rate;
    let samples = wav
        .samples::<i16>()
        .map(|s| f32::from(s.unwrap()) / 32768.0)
        .collect();
    (rate, samples)
}

#[test]
fn the_whole_pipeline_allocates_nothing_per_frame_after_warm_up() {
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 64]))),
        1
    );
    let model = Model::default_model().unwrap();
    let shared = gestus_core::pipeline::SharedModel::new(&model).unwrap();
    assert!(
        shared.roll_is_on() && shared.wander_is_on(),
        "the built-in model's pool gets the roll and the wander"
    );
    let (rate, speech) = speech();
    // Speech, then 3 s of silence, over and over.
    let mut take = speech.clone();
    take.extend(std::iter::repeat_n(0.0, 3 * rate as usize));
    let config = PipelineConfig {
        sample_rate_hz: rate,
        channels: 1,
        structure: Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
        lag_frames: 40,
        affect: None,
        emission_weight: None,
    };
    let mut pipeline = Pipeline::with_shared(&model, &shared, &config).unwrap();
    // The affect window (5 s), the decoder's lag and the blends fill up.
    let mut warm_up = Run::default();
    warm_up.play(&mut pipeline, &take, rate, 2);
    let mut run = Run::default();
    let allocations = allocations_in(|| run.play(&mut pipeline, &take, rate, 4));
    let measured = run.frames;
    let measured_classes = run.classes.iter().filter(|&&c| c).count();
    assert!(run.checksum.is_finite());
    assert!(measured > 1000, "{measured} frames measured");
    assert!(measured_classes >= 3, "{measured_classes} classes");
    assert_eq!(
        allocations, 0,
        "{allocations} allocations over {measured} frames"
    );
}

/// What a run of the pipeline made.
struct Run {
    frames: u64,
    /// Which classes played (a set that does not allocate as it fills).
    classes: [bool; 256],
    checksum: f32,
}

impl Default for Run {
    fn default() -> Self {
        Run {
            frames: 0,
            classes: [false; 256],
            checksum: 0.0,
        }
    }
}

impl Run {
    /// `take` (at `rate`) `rounds` times, in 10 ms chunks.
    fn play(&mut self, pipeline: &mut Pipeline, take: &[f32], rate: u32, rounds: usize) {
        for _ in 0..rounds {
            for c in take.chunks(rate as usize / 100) {
                pipeline
                    .push_f32(c, &mut |f| {
                        self.frames += 1;
                        self.classes[f.class] = true;
                        self.checksum += f.bones.iter().map(|b| b.rotation_xyzw[0]).sum::<f32>();
                    })
                    .unwrap();
            }
        }
    }
}
