//! The whole synthesis path of one stream, the one `synth` runs (and the
//! server will run per session): PCM → [`AudioInput`] → [`ProsodyExtractor`]
//! → [`AffectEstimator`] (or the client's affect) → for a model trained on
//! relative affect, [`AffectReference`] → the structure's
//! [`EmissionModel`] → [`FixedLagDecoder`] → [`StreamingAnimator`] →
//! [`ForearmRoll`] → [`Wander`] → [`Frame`], one frame per 25 ms of audio
//! (the roll and the wander only where the model's pool lacks them).
//!
//! Delay: the prosody look-ahead plus the decoder's lag `L`; frame `k`
//! leaves when prosody frame `k + L` is decoded. With `L` at least the
//! stream's length the decoder's labels are exactly the offline Viterbi path
//! (eq. 2) — `synth --offline` uses that.
//!
//! Speech activity for the animator (silence settles the arms to rest): a
//! frame is speech if a voiced frame came within the last
//! `SPEECH_HANGOVER_FRAMES` (1 s), so the pauses between syllables and
//! words do not count as silence: people hold their hands in gesture space
//! through them and rest only in longer pauses.
//!
//! Decoding for serving: the emission scores are weighted by the model's
//! calibrated emission weight for the structure
//! ([`Model::emission_weight`]; [`PipelineConfig::emission_weight`] = 1 is
//! the paper's eq. 2), and the committed labels pass through
//! [`MinimumRun`] (each class held to its duration pmf's median)
//! so that they do not flicker between classes; `finish`
//! commits the rest of the stream along the decoder's final path as it is,
//! so `synth --offline` is the offline Viterbi path of the weighted scores.
//!
//! Allocation: everything is allocated in `new`; `finish` collects the
//! frames still in the decoder's window.
//!
//! Besides the frame, each emitted frame comes with its [`FrameContext`]
//! (the affect used and estimated for it, the segment's predicted remaining
//! frames) for callers that report more than frames (the server's `segment`
//! and `affect` messages); a client's affect may change mid-stream
//! ([`Pipeline::set_affect`]).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::affect::reference::AffectReference;
use crate::affect::{AffectError, AffectEstimator, SharedAffect};
use crate::animation::{
    identity_pose, predicted_remaining_frames, AnimationError, AnimatorInput, ForearmRoll, Frame,
    Pose, StreamingAnimator, UnitPool, Wander,
};
use crate::audio::{AudioError, AudioInput};
use crate::hsmm::decode::{Committed, DecodeError, DecoderTables, FixedLagDecoder, MinimumRun};
use crate::hsmm::emission::EmissionModel;
use crate::hsmm::Structure;
use crate::model::{EmissionWeight, Model, ModelError};
use crate::prosody::pitch::PitchPlan;
use crate::prosody::{ProsodyExtractor, ProsodyFrame};

/// Frames after the last voiced frame that still count as speech (1 s).
/// Longest decoder lag a stream may ask for, milliseconds (the decoder's
/// window is allocated per session).
pub const MAX_LAG_MS: u64 = 10_000;

const SPEECH_HANGOVER_FRAMES: usize = 40;
/// Candidates per class for streaming unit selection.
const CANDIDATES_PER_CLASS: usize = 64;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    #[error(transparent)]
    Audio(#[from] AudioError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("affect: {0}")]
    Affect(#[from] AffectError),
    /// Its message names the decoder already.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// Its message names the animator already.
    #[error(transparent)]
    Animation(#[from] AnimationError),
    #[error("{0}")]
    Invalid(String),
}

/// Per-stream settings.
#[derive(Clone, Debug)]
pub struct PipelineConfig {
    pub sample_rate_hz: u32,
    pub channels: u16,
    pub structure: Structure,
    pub lag_frames: usize,
    /// The client's [A, V, D], replacing the estimate.
    pub affect: Option<[f32; 3]>,
    /// The decoder's emission weight (1: the paper's eq. 2); None: the
    /// model's calibrated weight for the structure
    /// ([`Model::emission_weight`]).
    pub emission_weight: Option<f64>,
}

/// Affect a client supplies: `avd` weighted by `weight` against the
/// estimate (1 replaces it, 0.5 is the mean of the two).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClientAffect {
    pub avd: [f32; 3],
    pub weight: f32,
}

/// What the pipeline knew about an emitted frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameContext {
    /// The [A, V, D] the frame was synthesised with.
    pub affect: [f32; 3],
    /// The estimate from speech for the frame.
    pub estimate: [f32; 3],
    /// Frames after this one that its segment is predicted to last.
    pub remaining_frames: f64,
}

#[derive(Clone, Copy, Default)]
struct Pending {
    affect: [f32; 3],
    estimate: [f32; 3],
    speech: bool,
}

/// One stream's synthesis state.
pub struct Pipeline {
    audio: AudioInput,
    prosody: ProsodyExtractor,
    stages: Stages,
}

/// Everything after prosody (split from it so each stage's callback can
/// borrow the next stages while the previous one is running).
struct Stages {
    affect: AffectEstimator,
    affect_override: Option<ClientAffect>,
    /// The running mean a model trained on relative affect wants removed.
    affect_reference: AffectReference,
    emission: Arc<EmissionModel>,
    emission_weight: f64,
    decoder: FixedLagDecoder,
    run: MinimumRun,
    animator: StreamingAnimator,
    roll: ForearmRoll,
    wander: Wander,
    /// The animator's pose with the roll and the wander on it.
    pose: Pose,
    frame: Frame,
    scores: Vec<f64>,
    pending: Vec<Pending>,
    since_voiced: usize,
    error: Option<PipelineError>,
}

/// What every pipeline of one model reads and none writes, built once: the
/// pitch analyser's window and FFT plans, the gesture pool (whose
/// unit-selection bounds it caches as streams meet class pairs), the affect
/// SVRs, the decoder's tables and each structure's emission densities (built
/// when a stream first asks for the structure). A server hands one to all its
/// sessions ([`Pipeline::with_shared`]), so a session holds only its own state
/// (about 0.3 MiB, against 1.3 MiB with copies of its own) and the model's
/// tables stay in the caches however many sessions take turns on a core
/// (`benches/interleaved.rs` measures it).
pub struct SharedModel {
    prosody: Arc<PitchPlan>,
    pool: Arc<UnitPool>,
    /// The forearm roll and the wander the pool's motion needs (none for
    /// real motion capture's).
    roll: ForearmRoll,
    wander_rms_rad: f64,
    affect: Arc<SharedAffect>,
    decoder: Arc<DecoderTables>,
    emissions: Mutex<HashMap<Structure, Arc<EmissionModel>>>,
}

impl SharedModel {
    pub fn new(model: &Model) -> Result<Arc<Self>, PipelineError> {
        let pool = UnitPool::new(&model.pool, &model.skeleton, CANDIDATES_PER_CLASS)?;
        Ok(Arc::new(SharedModel {
            prosody: ProsodyExtractor::plan(&model.prosody_params()?),
            roll: ForearmRoll::for_pool(&model.skeleton, &pool),
            wander_rms_rad: Wander::rms_for_pool(&model.skeleton, &pool),
            pool: Arc::new(pool),
            affect: SharedAffect::new(model.affect.clone())?,
            decoder: DecoderTables::new(&model.hsmm()?),
            emissions: Mutex::new(HashMap::new()),
        }))
    }

    /// The gesture pool.
    pub fn pool(&self) -> &Arc<UnitPool> {
        &self.pool
    }

    /// Whether the forearms roll as the elbows flex (the pool lacks it).
    pub fn roll_is_on(&self) -> bool {
        self.roll.is_on()
    }

    /// Whether the arms wander in holds and at rest (the pool lacks it).
    pub fn wander_is_on(&self) -> bool {
        self.wander_rms_rad > 0.0
    }

    fn emission(
        &self,
        model: &Model,
        structure: Structure,
    ) -> Result<Arc<EmissionModel>, PipelineError> {
        // A panic elsewhere while holding the lock leaves the map intact.
        let mut built = self.emissions.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(e) = built.get(&structure) {
            return Ok(e.clone());
        }
        let e = Arc::new(model.emission_model(structure)?);
        built.insert(structure, e.clone());
        Ok(e)
    }
}

impl Pipeline {
    /// A stream of `model` with tables of its own.
    pub fn new(model: &Model, config: &PipelineConfig) -> Result<Self, PipelineError> {
        let shared = SharedModel::new(model)?;
        Pipeline::with_shared(model, &shared, config)
    }

    /// A stream of `model` sharing `shared`, which must be
    /// [`SharedModel::new`] of the same model.
    pub fn with_shared(
        model: &Model,
        shared: &SharedModel,
        config: &PipelineConfig,
    ) -> Result<Self, PipelineError> {
        let emission_weight = config
            .emission_weight
            .unwrap_or_else(|| model.emission_weight(config.structure));
        if !EmissionWeight::in_range(emission_weight) {
            return Err(PipelineError::Invalid(format!(
                "emission weight {emission_weight}: want a number in (0, 1]"
            )));
        }
        let emission = shared.emission(model, config.structure)?;
        let prosody = model.prosody_params()?;
        Ok(Pipeline {
            audio: AudioInput::new(config.sample_rate_hz, config.channels)?,
            prosody: ProsodyExtractor::with_plan(prosody.clone(), shared.prosody.clone()),
            stages: Stages {
                affect_reference: AffectReference::new(&prosody, crate::clock::FPS as f32),
                affect: AffectEstimator::with_shared(shared.affect.clone()),
                affect_override: config.affect.map(|avd| ClientAffect { avd, weight: 1.0 }),
                scores: vec![0.0; model.classes()],
                emission_weight,
                run: MinimumRun::from_duration_pmfs(&model.hsmm.duration),
                decoder: FixedLagDecoder::with_tables(shared.decoder.clone(), config.lag_frames),
                animator: StreamingAnimator::new(shared.pool.clone()),
                roll: shared.roll.clone(),
                wander: Wander::new(&model.skeleton, shared.wander_rms_rad),
                pose: identity_pose(),
                frame: Frame::new(&model.skeleton)?,
                emission,
                pending: vec![Pending::default(); config.lag_frames.saturating_add(1).min(1 << 20)],
                since_voiced: usize::MAX,
                error: None,
            },
        })
    }

    /// Frames of audio after a frame's centre before it leaves.
    pub fn delay_frames(&self) -> usize {
        self.prosody.lookahead_frames() + self.stages.decoder.lag_frames()
    }

    /// Seconds of input the audio stage may hold before they reach prosody
    /// (one resampler chunk).
    pub fn input_buffering_s(&self) -> f64 {
        self.audio.buffering_samples() as f64 / self.audio.input_rate_hz() as f64
    }

    /// Sets (or, with `None`, clears) the client's affect for the frames
    /// analysed from now on.
    pub fn set_affect(&mut self, affect: Option<ClientAffect>) {
        self.stages.affect_override = affect;
    }

    /// Pushes interleaved `f32` PCM; `emit` receives every finished frame.
    pub fn push_f32(
        &mut self,
        pcm: &[f32],
        emit: &mut impl FnMut(&Frame),
    ) -> Result<(), PipelineError> {
        self.push_f32_with(pcm, &mut |f, _| emit(f))
    }

    /// [`Pipeline::push_f32`], each frame with its [`FrameContext`].
    pub fn push_f32_with(
        &mut self,
        pcm: &[f32],
        emit: &mut impl FnMut(&Frame, &FrameContext),
    ) -> Result<(), PipelineError> {
        let (prosody, stages) = (&mut self.prosody, &mut self.stages);
        self.audio.process_f32(pcm, &mut |s| {
            prosody.process(s, &mut |f| stages.on_prosody(f, emit))
        })?;
        stages.take_error()
    }

    /// Ends the stream: every remaining frame leaves.
    pub fn finish(&mut self, emit: &mut impl FnMut(&Frame)) -> Result<(), PipelineError> {
        self.finish_with(&mut |f, _| emit(f))
    }

    /// [`Pipeline::finish`], each frame with its [`FrameContext`].
    pub fn finish_with(
        &mut self,
        emit: &mut impl FnMut(&Frame, &FrameContext),
    ) -> Result<(), PipelineError> {
        let (prosody, stages) = (&mut self.prosody, &mut self.stages);
        self.audio
            .finish(&mut |s| prosody.process(s, &mut |f| stages.on_prosody(f, emit)))?;
        prosody.finish(&mut |f| stages.on_prosody(f, emit));
        stages.take_error()?;
        stages.flush(emit)
    }
}

impl Stages {
    fn take_error(&mut self) -> Result<(), PipelineError> {
        self.error.take().map_or(Ok(()), Err)
    }

    fn on_prosody(&mut self, f: &ProsodyFrame, emit: &mut impl FnMut(&Frame, &FrameContext)) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.step(f, emit) {
            self.error = Some(e);
        }
    }

    fn step(
        &mut self,
        f: &ProsodyFrame,
        emit: &mut impl FnMut(&Frame, &FrameContext),
    ) -> Result<(), PipelineError> {
        let estimate = self.affect.process(f)?;
        let affect = match self.affect_override {
            None => estimate,
            Some(ClientAffect { avd, weight }) if weight >= 1.0 => avd,
            Some(ClientAffect { avd, weight }) => {
                [0, 1, 2].map(|i| weight * avd[i] + (1.0 - weight) * estimate[i])
            }
        };
        self.since_voiced = if f.is_voiced() {
            0
        } else {
            self.since_voiced.saturating_add(1)
        };
        let k = f.index as usize;
        let n = self.pending.len();
        self.pending[k % n] = Pending {
            affect,
            estimate,
            speech: self.since_voiced <= SPEECH_HANGOVER_FRAMES,
        };
        let given = if self.emission.relative_affect() {
            self.affect_reference.relative(&affect)
        } else {
            affect
        };
        self.emission
            .log_likelihoods(&f.features, &given, &mut self.scores);
        if self.emission_weight != 1.0 {
            self.scores
                .iter_mut()
                .for_each(|s| *s *= self.emission_weight);
        }
        if let Some(c) = self.decoder.push(&self.scores)? {
            let c = self.run.filter(c);
            let remaining = predicted_remaining_frames(c, &self.decoder.provisional(), k);
            self.animate(c, remaining, emit)?;
        }
        Ok(())
    }

    fn animate(
        &mut self,
        c: Committed,
        remaining_frames: f64,
        emit: &mut impl FnMut(&Frame, &FrameContext),
    ) -> Result<(), PipelineError> {
        let p = self.pending[c.frame % self.pending.len()];
        let pose = self.animator.push(&AnimatorInput {
            class: c.class,
            remaining_frames,
            speech_active: p.speech,
            affect: p.affect.map(f64::from),
        })?;
        self.pose = *pose;
        self.roll.apply(&mut self.pose);
        self.wander.apply(&mut self.pose, c.frame as u64, p.speech);
        self.frame.fill(c.frame as u64, c.class, &self.pose);
        emit(
            &self.frame,
            &FrameContext {
                affect: p.affect,
                estimate: p.estimate,
                remaining_frames,
            },
        );
        Ok(())
    }

    /// The frames still in the decoder's window, along its final path; each
    /// knows its exact remaining duration now.
    fn flush(&mut self, emit: &mut impl FnMut(&Frame, &FrameContext)) -> Result<(), PipelineError> {
        let mut rest = Vec::new();
        self.decoder.finish(|c| rest.push(c));
        for (i, c) in rest.iter().enumerate() {
            let remaining = rest[i + 1..]
                .iter()
                .take_while(|d| d.class == c.class)
                .count();
            self.animate(*c, remaining as f64, emit)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: an `internal` error read "decoder: decoder: frame …".
    #[test]
    fn a_stage_error_names_its_stage_once() {
        let decode = PipelineError::from(DecodeError::ImpossibleFrame { frame: 7 }).to_string();
        assert!(decode.starts_with("decoder: frame 7"), "{decode}");
        assert_eq!(decode.matches("decoder").count(), 1, "{decode}");
        let animation = PipelineError::from(AnimationError::NoBones).to_string();
        assert_eq!(animation.matches("animation").count(), 1, "{animation}");
    }
}
