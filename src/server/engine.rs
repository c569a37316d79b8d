//! A session's engine: runs the synchronous [`Pipeline`] and turns its
//! output into protocol messages (`segment`, `frame`, `affect`, `end`).
//! Delay: the pipeline's (prosody look-ahead + decoder lag); the engine adds
//! none. It allocates in `new` (the pipeline) and then only serialises: one
//! `String` per outgoing message, and with VMC on one copy of each frame's
//! bundle ([`super::vmc`]); a recording writes each block of audio and
//! each frame as it goes ([`super::record`]).
//!
//! [`Pipeline`]: gestus_core::pipeline::Pipeline

use std::sync::Arc;

use super::outgoing::Outgoing;
use super::protocol::{
    to_json, AffectMessage, EndMessage, ErrorCode, Failure, SampleFormat, SegmentMessage,
    SessionMessage, SkeletonMessage, StreamSettings,
};
use super::record::{RecordSlot, Recording};
use super::views::Views;
use super::vmc::VmcStream;
use gestus_core::animation::Frame;
use gestus_core::audio::AudioError;
use gestus_core::clock::{frame_centre_s, frames_for_ms, shown_s, FPS, HOP_S};
use gestus_core::model::Model;
use gestus_core::pipeline::{
    ClientAffect, FrameContext, Pipeline, PipelineConfig, PipelineError, SharedModel,
};
use gestus_core::retarget::{Profile, Retargeter};

/// An `affect` message goes out every this many frames (5 per second).
const AFFECT_EVERY_FRAMES: u64 = 8;

/// PCM that makes a test build's engine panic, to test that a panicking
/// session ends alone (`super::workers`); not in other builds.
#[cfg(test)]
pub(crate) const TEST_PANIC_PCM: &[u8] = b"gestus test: panic";
/// As [`TEST_PANIC_PCM`], a chunk of `f32` samples starting with this one.
#[cfg(test)]
pub(crate) const TEST_PANIC_SAMPLE: f32 = 0.987_654_3;

/// A session's synthesis: the pipeline plus the protocol's view of it.
pub(crate) struct Engine {
    pipeline: Pipeline,
    format: SampleFormat,
    channels: usize,
    sample_rate_hz: u32,
    pcm: Vec<f32>,
    tracker: Tracker,
    /// The session's retargeting and its frame, unless the profile is the
    /// model's own skeleton (whose frames go out as the pipeline makes them).
    retarget: Option<(Retargeter, Frame)>,
    /// Frames for subscribers on other profiles ([`super::views`]).
    alternatives: Option<Alternatives>,
    pub latency_ms: u64,
    pub lookahead_ms: u64,
}

/// Turns frames into `segment`, `frame` and `affect` messages.
struct Tracker {
    open: Option<OpenSegment>,
    frames: u64,
    vmc: Option<VmcStream>,
    record: Recording,
}

#[derive(Clone, Copy)]
struct OpenSegment {
    class: usize,
    start: u64,
    predicted_frames: u64,
}

fn pipeline_failure(e: PipelineError) -> Failure {
    match e {
        PipelineError::Audio(
            e @ (AudioError::NonFinite { .. } | AudioError::OutOfRange { .. }),
        ) => Failure::new(ErrorCode::BadSamples, e.to_string()),
        e => Failure::new(ErrorCode::Internal, e.to_string()),
    }
}

impl Engine {
    /// An engine for a checked stream (`unsupported` if the model or the
    /// audio stage refuses the settings).
    pub fn new(
        model: &Model,
        shared: &SharedModel,
        settings: &StreamSettings,
    ) -> Result<Self, Failure> {
        let lag_frames = frames_for_ms(settings.lag_ms) as usize;
        let config = PipelineConfig {
            sample_rate_hz: settings.sample_rate_hz,
            channels: settings.channels,
            structure: settings.structure,
            lag_frames,
            affect: settings.affect,
            emission_weight: None,
        };
        let pipeline = Pipeline::with_shared(model, shared, &config).map_err(|e| match e {
            PipelineError::Audio(_) | PipelineError::Model(_) => {
                Failure::new(ErrorCode::Unsupported, e.to_string())
            }
            e => Failure::new(ErrorCode::Internal, e.to_string()),
        })?;
        let hop_ms = HOP_S * 1000.0;
        let delay_ms = pipeline.delay_frames() as f64 * hop_ms;
        // Frames are due one frame (or one resampler chunk, if longer)
        // after the audio that completes them.
        let slack_ms = (pipeline.input_buffering_s() * 1000.0).max(hop_ms);
        let lookahead_frames = pipeline.delay_frames() - lag_frames;
        let retarget = match settings.skeleton {
            Profile::Model => None,
            profile => {
                let internal = |e: gestus_core::retarget::RetargetError| {
                    Failure::new(ErrorCode::Internal, e.to_string())
                };
                let r = Retargeter::new(&model.skeleton, profile).map_err(internal)?;
                let frame = r.frame().map_err(internal)?;
                Some((r, frame))
            }
        };
        Ok(Engine {
            latency_ms: (delay_ms + slack_ms).ceil() as u64,
            lookahead_ms: (lookahead_frames as f64 * hop_ms) as u64,
            pipeline,
            format: settings.format,
            channels: settings.channels as usize,
            sample_rate_hz: settings.sample_rate_hz,
            pcm: Vec::new(),
            tracker: Tracker {
                open: None,
                frames: 0,
                vmc: None,
                record: Recording::default(),
            },
            retarget,
            alternatives: None,
        })
    }

    /// Serialises each frame also on every profile of `views` that has
    /// subscribers; `model` is the session's.
    pub fn set_views(&mut self, views: Arc<Views>, model: Arc<Model>, own: Profile) {
        self.alternatives = Some(Alternatives {
            views,
            own,
            model,
            made: Vec::new(),
        });
    }

    /// Also turns every frame into a VMC bundle (`None`: stops).
    pub fn set_vmc(&mut self, vmc: Option<VmcStream>) {
        self.tracker.vmc = vmc;
    }

    /// Records the session when `slot` is handed a recorder
    /// ([`super::record`]).
    pub fn set_recording(&mut self, slot: std::sync::Arc<RecordSlot>) {
        self.tracker.record.attach(slot);
    }

    /// Audio seconds in `bytes` of PCM.
    pub fn audio_s(&self, bytes: usize) -> f64 {
        self.samples_s(bytes / self.format.bytes())
    }

    /// Audio seconds in `samples` interleaved samples.
    pub fn samples_s(&self, samples: usize) -> f64 {
        samples as f64 / (self.channels as f64 * self.sample_rate_hz as f64)
    }

    /// Bytes of PCM in `seconds` of audio: a whole number of sample
    /// frames, at least one.
    pub fn bytes_in(&self, seconds: f64) -> usize {
        let frame_bytes = self.format.bytes() * self.channels;
        ((seconds * self.sample_rate_hz as f64) as usize).max(1) * frame_bytes
    }

    /// Pushes PCM in the stream's format (a whole number of samples: the
    /// connection checks that).
    pub fn push_bytes(
        &mut self,
        bytes: &[u8],
        emit: &mut impl FnMut(Outgoing),
    ) -> Result<(), Failure> {
        #[cfg(test)]
        assert!(
            !bytes.starts_with(TEST_PANIC_PCM),
            "the test's planted panic"
        );
        let seq = self.tracker.frames;
        self.tracker
            .record
            .audio_bytes(bytes, self.format, seq, &mut |t| emit(notice(seq, t)));
        let mut pcm = std::mem::take(&mut self.pcm);
        pcm.clear();
        match self.format {
            SampleFormat::S16le => pcm.extend(
                bytes
                    .chunks_exact(2)
                    .map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0),
            ),
            SampleFormat::F32le => pcm.extend(
                bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            ),
        }
        let result = self.run(&pcm, emit);
        self.pcm = pcm;
        result
    }

    pub fn push_f32(
        &mut self,
        pcm: &[f32],
        emit: &mut impl FnMut(Outgoing),
    ) -> Result<(), Failure> {
        #[cfg(test)]
        assert!(
            pcm.first() != Some(&TEST_PANIC_SAMPLE),
            "the test's planted panic"
        );
        let seq = self.tracker.frames;
        self.tracker
            .record
            .audio_f32(pcm, seq, &mut |t| emit(notice(seq, t)));
        self.run(pcm, emit)
    }

    fn run(&mut self, pcm: &[f32], emit: &mut impl FnMut(Outgoing)) -> Result<(), Failure> {
        let Engine {
            pipeline,
            tracker,
            retarget,
            alternatives,
            ..
        } = self;
        pipeline
            .push_f32_with(pcm, &mut |f, cx| {
                let alt = alternatives.as_mut().map_or_else(Vec::new, |a| a.frames(f));
                tracker.on_frame(f, retargeted(retarget, f), cx, alt, emit)
            })
            .map_err(pipeline_failure)
    }

    pub fn set_affect(&mut self, affect: Option<ClientAffect>) {
        self.pipeline.set_affect(affect);
    }

    /// Ends the stream: the tail of frames, the last segment, then `end`.
    pub fn finish(&mut self, emit: &mut impl FnMut(Outgoing)) -> Result<(), Failure> {
        let Engine {
            pipeline,
            tracker,
            retarget,
            alternatives,
            ..
        } = self;
        pipeline
            .finish_with(&mut |f, cx| {
                let alt = alternatives.as_mut().map_or_else(Vec::new, |a| a.frames(f));
                tracker.on_frame(f, retargeted(retarget, f), cx, alt, emit)
            })
            .map_err(pipeline_failure)?;
        let seq = tracker.frames.saturating_sub(1);
        tracker
            .record
            .finish(tracker.frames, &mut |t| emit(notice(seq, t)));
        if let Some(open) = tracker.open.take() {
            emit(tracker.segment(open, tracker.frames - open.start, true, seq));
        }
        emit(Outgoing::Message {
            seq,
            text: to_json(&EndMessage {
                r#type: "end",
                frames: tracker.frames,
                reason: None,
            }),
        });
        Ok(())
    }

    /// The `session` message for session `id`.
    pub fn session_message(&self, id: &str, settings: &StreamSettings, model: &Model) -> String {
        to_json(&SessionMessage {
            r#type: "session",
            id,
            fps: FPS,
            latency_ms: self.latency_ms,
            lag_ms: settings.lag_ms,
            lookahead_ms: self.lookahead_ms,
            pace: settings.pace.as_str(),
            structure: settings.structure.to_string(),
            sample_rate: settings.sample_rate_hz,
            format: settings.format.as_str(),
            channels: settings.channels,
            skeleton: match &self.retarget {
                Some((r, _)) => SkeletonMessage::new(r.target(), r.profile()),
                None => SkeletonMessage::new(&model.skeleton, Profile::Model),
            },
        })
    }
}

/// A message that is not a frame's, e.g. a `record` notice.
fn notice(seq: u64, text: String) -> Outgoing {
    Outgoing::Message { seq, text }
}

/// `f` on the session's skeleton: converted into the retargeting frame, or
/// `f` itself for the model's own skeleton. No allocation.
fn retargeted<'a>(retarget: &'a mut Option<(Retargeter, Frame)>, f: &'a Frame) -> &'a Frame {
    match retarget {
        Some((r, out)) => {
            r.retarget_frame(f, out);
            out
        }
        None => f,
    }
}

/// The session's frames on the profiles other subscribers want, each
/// profile's retargeting made the first time one is wanted.
struct Alternatives {
    views: Arc<Views>,
    own: Profile,
    /// Whose skeleton the retargetings start from, shared (a session that
    /// never has such a subscriber copies nothing).
    model: Arc<Model>,
    /// `None`: the profile cannot take this skeleton (logged once).
    made: Vec<(Profile, Option<(Retargeter, Frame)>)>,
}

impl Alternatives {
    /// `model` as JSON on each wanted profile (no allocation when none is).
    fn frames(&mut self, model: &Frame) -> Vec<(Profile, String)> {
        let mut out = Vec::new();
        for p in Profile::ALL {
            if p == self.own || !self.views.wanted(p) {
                continue;
            }
            let i = match self.made.iter().position(|(q, _)| *q == p) {
                Some(i) => i,
                None => {
                    let made = Retargeter::new(&self.model.skeleton, p).and_then(|r| {
                        let f = r.frame()?;
                        Ok((r, f))
                    });
                    if let Err(e) = &made {
                        tracing::warn!("cannot retarget to {p}: {e}");
                    }
                    self.made.push((p, made.ok()));
                    self.made.len() - 1
                }
            };
            if let (_, Some((r, f))) = &mut self.made[i] {
                r.retarget_frame(model, f);
                out.push((p, to_json(&*f)));
            }
        }
        out
    }
}

impl Tracker {
    fn segment(&self, s: OpenSegment, duration: u64, committed: bool, seq: u64) -> Outgoing {
        Outgoing::Message {
            seq,
            text: to_json(&SegmentMessage {
                r#type: "segment",
                class: s.class,
                start: s.start,
                t: shown_s(frame_centre_s(s.start)),
                duration,
                committed,
            }),
        }
    }

    /// `model`: the pipeline's frame (VMC retargets it itself); `f`: the
    /// same frame on the session's skeleton, as sent; `alt`: on the other
    /// profiles subscribers want.
    fn on_frame(
        &mut self,
        model: &Frame,
        f: &Frame,
        cx: &FrameContext,
        alt: Vec<(Profile, String)>,
        emit: &mut impl FnMut(Outgoing),
    ) {
        let seq = f.seq;
        let predicted = |start: u64| seq - start + 1 + cx.remaining_frames.max(0.0).round() as u64;
        match self.open {
            Some(mut open) if open.class == f.class => {
                let p = predicted(open.start);
                if p != open.predicted_frames {
                    open.predicted_frames = p;
                    self.open = Some(open);
                    emit(self.segment(open, p, false, seq));
                }
            }
            previous => {
                if let Some(done) = previous {
                    emit(self.segment(done, seq - done.start, true, seq));
                }
                let open = OpenSegment {
                    class: f.class,
                    start: seq,
                    predicted_frames: predicted(seq),
                };
                self.open = Some(open);
                emit(self.segment(open, open.predicted_frames, false, seq));
            }
        }
        let text = to_json(f);
        let mut stopped = None;
        self.record
            .frame(f, &text, &mut |t| stopped = Some(notice(seq, t)));
        emit(Outgoing::Frame {
            seq,
            text,
            vmc: self.vmc.as_mut().map(|v| v.packet(model)),
            alt,
        });
        if let Some(m) = stopped {
            emit(m);
        }
        if seq.is_multiple_of(AFFECT_EVERY_FRAMES) {
            emit(Outgoing::Message {
                seq,
                text: to_json(&AffectMessage {
                    r#type: "affect",
                    seq,
                    t: shown_s(f.t_s),
                    affect: cx.affect,
                    estimate: cx.estimate,
                }),
            });
        }
        self.frames = seq + 1;
    }
}
