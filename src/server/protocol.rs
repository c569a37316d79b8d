//! The wire protocol v1 (`proto/stream-v1.md`, one JSON Schema per message
//! in `proto/`): the client's messages as parsed and checked, the server's
//! messages as serialised, and the error codes with their close codes.
//! Not a stage (no delay).
//!
//! Unknown fields in a client message are ignored (newer clients may send
//! more); unknown message types are errors.

use serde::{Deserialize, Serialize};

use gestus_core::hsmm::Structure;
use gestus_core::model::SkeletonSpec;
use gestus_core::pipeline::ClientAffect;
use gestus_core::pipeline::MAX_LAG_MS;
use gestus_core::retarget::Profile;

/// The protocol version, in every route's path.
pub const VERSION: &str = "v1";

/// What went wrong, as the `error` message's `code`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorCode {
    /// Not JSON, or not a JSON object with a string `type`.
    BadJson,
    /// JSON, but not a valid message here: unknown `type`, a field of the
    /// wrong type, `start` twice, `affect`/`stop` before `start`.
    BadMessage,
    /// Binary PCM before `start`.
    NotStarted,
    /// A setting the server does not support: sample format, rate, channel
    /// count, structure, lag, affect range, pace.
    Unsupported,
    /// A PCM message whose length is not a whole number of samples.
    BadPcm,
    /// NaN, infinite or out-of-range `f32le` samples.
    BadSamples,
    /// A message larger than the server's limit.
    TooBig,
    /// A `realtime` stream sending faster than the server allows.
    RateExceeded,
    /// The server has as many sessions as it allows.
    TooManySessions,
    /// The session has `max_subscribers` subscribers.
    TooManySubscribers,
    /// The peer's address has `max_connections_per_ip` open connections
    /// (HTTP 429, before any WebSocket).
    TooManyConnections,
    /// No live session has this id.
    UnknownSession,
    /// No `start` within the handshake timeout, no message within the idle
    /// timeout, or no pong within two ping intervals.
    Timeout,
    /// The server is shutting down.
    ShuttingDown,
    /// Missing or wrong bearer token (HTTP 401, before any WebSocket).
    Unauthorized,
    /// A browser Origin that is not allowed (HTTP 403).
    ForbiddenOrigin,
    /// A request the server's configuration does not allow: a `start`
    /// whose `vmc` receiver is not on `[vmc] allow`.
    Forbidden,
    /// A recording was asked for and the server has no `[record] dir`.
    RecordingOff,
    /// The recording directory holds `max_recordings`.
    RecordLimit,
    /// The session is already being recorded (HTTP 409).
    AlreadyRecording,
    /// A model reload was refused (HTTP 409: the server has no model file;
    /// 422: the file is unreadable, not a model, or not servable); the
    /// model served before stays.
    ReloadRefused,
    /// The server failed; the session is gone.
    Internal,
}

impl ErrorCode {
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::BadJson => "bad_json",
            ErrorCode::BadMessage => "bad_message",
            ErrorCode::NotStarted => "not_started",
            ErrorCode::Unsupported => "unsupported",
            ErrorCode::BadPcm => "bad_pcm",
            ErrorCode::BadSamples => "bad_samples",
            ErrorCode::TooBig => "too_big",
            ErrorCode::RateExceeded => "rate_exceeded",
            ErrorCode::TooManySessions => "too_many_sessions",
            ErrorCode::TooManySubscribers => "too_many_subscribers",
            ErrorCode::TooManyConnections => "too_many_connections",
            ErrorCode::UnknownSession => "unknown_session",
            ErrorCode::Timeout => "timeout",
            ErrorCode::ShuttingDown => "shutting_down",
            ErrorCode::Unauthorized => "unauthorized",
            ErrorCode::ForbiddenOrigin => "forbidden_origin",
            ErrorCode::Forbidden => "forbidden",
            ErrorCode::RecordingOff => "recording_off",
            ErrorCode::RecordLimit => "record_limit",
            ErrorCode::AlreadyRecording => "already_recording",
            ErrorCode::ReloadRefused => "reload_refused",
            ErrorCode::Internal => "internal",
        }
    }

    /// The WebSocket close code that follows the `error` message (RFC 6455
    /// §7.4; 4404 is this protocol's own). HTTP-level errors
    /// (`unauthorized`, `forbidden_origin`) never open a WebSocket; their
    /// close code here is only nominal.
    pub fn close_code(self) -> u16 {
        match self {
            ErrorCode::BadJson | ErrorCode::BadPcm | ErrorCode::BadSamples => close_code::BAD_DATA,
            ErrorCode::Unsupported | ErrorCode::RecordingOff => close_code::UNSUPPORTED,
            ErrorCode::TooBig => close_code::TOO_BIG,
            ErrorCode::TooManySessions
            | ErrorCode::TooManySubscribers
            | ErrorCode::TooManyConnections
            | ErrorCode::ShuttingDown
            | ErrorCode::RecordLimit => close_code::TRY_AGAIN_LATER,
            ErrorCode::UnknownSession => close_code::UNKNOWN_SESSION,
            ErrorCode::Internal => close_code::INTERNAL,
            ErrorCode::BadMessage
            | ErrorCode::NotStarted
            | ErrorCode::RateExceeded
            | ErrorCode::Timeout
            | ErrorCode::Unauthorized
            | ErrorCode::ForbiddenOrigin
            | ErrorCode::Forbidden => close_code::POLICY,
            // HTTP only: never on a WebSocket.
            ErrorCode::AlreadyRecording | ErrorCode::ReloadRefused => close_code::POLICY,
        }
    }
}

/// The WebSocket close codes the server sends (`proto/stream-v1.md`):
/// RFC 6455's (§7.4.1), and this protocol's own in 4000–4999.
pub mod close_code {
    /// The session ended and everything was sent.
    pub const NORMAL: u16 = 1000;
    /// The server (or, for a remote subscriber, the session's node) is
    /// shutting down.
    pub const GOING_AWAY: u16 = 1001;
    pub const UNSUPPORTED: u16 = 1003;
    /// Bad JSON, PCM or samples.
    pub const BAD_DATA: u16 = 1007;
    pub const POLICY: u16 = 1008;
    pub const TOO_BIG: u16 = 1009;
    pub const INTERNAL: u16 = 1011;
    /// A limit is reached: sessions, subscribers, connections, recordings.
    pub const TRY_AGAIN_LATER: u16 = 1013;
    pub const UNKNOWN_SESSION: u16 = 4404;
    /// The node a remote subscriber's session ran on was lost.
    pub const NODE_LOST: u16 = 4502;
}

/// An error to send: code and a one-line message for people.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    pub code: ErrorCode,
    pub message: String,
}

impl Failure {
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Failure {
            code,
            message: message.into(),
        }
    }

    /// The `error` message.
    pub fn to_json(&self) -> String {
        to_json(&ErrorMessage {
            r#type: "error",
            code: self.code.as_str(),
            message: &self.message,
        })
    }
}

/// A client message.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMessage {
    Start(StartRequest),
    Affect(AffectRequest),
    Stop,
}

impl ClientMessage {
    /// Parses a text message: `bad_json` for what is not JSON, `bad_message`
    /// for JSON that is not a client message.
    pub fn parse(text: &str) -> Result<ClientMessage, Failure> {
        serde_json::from_str(text).map_err(|e| {
            let code = match e.classify() {
                serde_json::error::Category::Data => ErrorCode::BadMessage,
                _ => ErrorCode::BadJson,
            };
            Failure::new(code, e.to_string())
        })
    }
}

/// `start` as sent.
#[derive(Debug, Deserialize)]
pub struct StartRequest {
    pub sample_rate: u32,
    pub format: String,
    #[serde(default = "one")]
    pub channels: u16,
    pub pace: Option<String>,
    pub lag_ms: Option<u64>,
    pub structure: Option<String>,
    pub affect: Option<[f32; 3]>,
    /// A retargeting profile (`docs/retargeting.md`).
    pub skeleton: Option<String>,
    /// This session's own VMC receiver, `HOST:PORT` (`docs/vmc.md`).
    pub vmc: Option<String>,
    /// Record the session (`docs/recording.md`).
    #[serde(default)]
    pub record: bool,
}

fn one() -> u16 {
    1
}

/// `affect` as sent: `affect` null clears the client's affect.
#[derive(Debug, Deserialize)]
pub struct AffectRequest {
    pub affect: Option<[f32; 3]>,
    pub mode: Option<String>,
    pub weight: Option<f32>,
}

/// How PCM samples are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleFormat {
    S16le,
    F32le,
}

impl SampleFormat {
    pub fn bytes(self) -> usize {
        match self {
            SampleFormat::S16le => 2,
            SampleFormat::F32le => 4,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            SampleFormat::S16le => "s16le",
            SampleFormat::F32le => "f32le",
        }
    }

    /// A binary message of `len` bytes holds whole samples (`bad_pcm` if not).
    pub fn check_message(self, len: usize) -> Result<(), Failure> {
        if len.is_multiple_of(self.bytes()) {
            return Ok(());
        }
        Err(Failure::new(
            ErrorCode::BadPcm,
            format!(
                "{len} bytes is not a whole number of {} samples ({} bytes each)",
                self.as_str(),
                self.bytes()
            ),
        ))
    }
}

/// When frames leave.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pace {
    /// On a 40 fps clock aligned to audio time, `latency_ms` behind it.
    Realtime,
    /// As soon as they are computed.
    Asap,
}

impl Pace {
    pub fn as_str(self) -> &'static str {
        match self {
            Pace::Realtime => "realtime",
            Pace::Asap => "asap",
        }
    }
}

/// A checked `start`.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamSettings {
    pub sample_rate_hz: u32,
    pub format: SampleFormat,
    pub channels: u16,
    pub pace: Pace,
    pub lag_ms: u64,
    pub structure: Structure,
    pub affect: Option<[f32; 3]>,
    /// The skeleton the frames are on.
    pub skeleton: Profile,
}

fn check_avd(avd: [f32; 3]) -> Result<[f32; 3], Failure> {
    if avd.iter().all(|x| (-1.0..=1.0).contains(x)) {
        Ok(avd)
    } else {
        Err(Failure::new(
            ErrorCode::Unsupported,
            format!("affect {avd:?}: each value must be in [-1, 1]"),
        ))
    }
}

impl StartRequest {
    /// Checks the request; `lag_ms` and `structure` default to the server's.
    pub fn check(
        &self,
        default_lag_ms: u64,
        default_structure: Structure,
    ) -> Result<StreamSettings, Failure> {
        let unsupported = |m: String| Failure::new(ErrorCode::Unsupported, m);
        let format = match self.format.as_str() {
            "s16le" => SampleFormat::S16le,
            "f32le" => SampleFormat::F32le,
            f => {
                return Err(unsupported(format!(
                    "sample format {f:?} (supported: \"s16le\", \"f32le\")"
                )))
            }
        };
        let pace = match self.pace.as_deref() {
            None | Some("realtime") => Pace::Realtime,
            Some("asap") => Pace::Asap,
            Some(p) => {
                return Err(unsupported(format!(
                    "pace {p:?} (supported: \"realtime\", \"asap\")"
                )))
            }
        };
        let lag_ms = self.lag_ms.unwrap_or(default_lag_ms);
        if lag_ms > MAX_LAG_MS {
            return Err(unsupported(format!(
                "lag_ms {lag_ms}: at most {MAX_LAG_MS}"
            )));
        }
        let structure = match &self.structure {
            None => default_structure,
            Some(s) => s
                .parse::<Structure>()
                .map_err(|e| unsupported(format!("structure {s:?}: {e}")))?,
        };
        let skeleton = match &self.skeleton {
            None => Profile::Model,
            Some(p) => p
                .parse::<Profile>()
                .map_err(|e| unsupported(e.to_string()))?,
        };
        Ok(StreamSettings {
            sample_rate_hz: self.sample_rate,
            format,
            channels: self.channels,
            pace,
            lag_ms,
            structure,
            affect: self.affect.map(check_avd).transpose()?,
            skeleton,
        })
    }
}

impl AffectRequest {
    /// The client's affect, or `None` to go back to the estimate.
    pub fn check(&self) -> Result<Option<ClientAffect>, Failure> {
        let Some(avd) = self.affect else {
            return Ok(None);
        };
        let avd = check_avd(avd)?;
        let weight = match (self.mode.as_deref(), self.weight) {
            (None | Some("replace"), None) => 1.0,
            (Some("blend"), None) => 0.5,
            (Some("blend"), Some(w)) if (0.0..=1.0).contains(&w) => w,
            (Some("blend"), Some(w)) => {
                return Err(Failure::new(
                    ErrorCode::Unsupported,
                    format!("weight {w}: must be in [0, 1]"),
                ))
            }
            (None | Some("replace"), Some(_)) => {
                return Err(Failure::new(
                    ErrorCode::BadMessage,
                    "weight is only for mode \"blend\"",
                ))
            }
            (Some(m), _) => {
                return Err(Failure::new(
                    ErrorCode::Unsupported,
                    format!("affect mode {m:?} (supported: \"replace\", \"blend\")"),
                ))
            }
        };
        Ok(Some(ClientAffect { avd, weight }))
    }
}

/// Serialises a server message (plain data: cannot fail), into a scratch
/// buffer kept per thread and then copied out at its exact length: a frame
/// (about 560 bytes) grown from serde_json's 128-byte start took four
/// allocations.
pub fn to_json(message: &impl Serialize) -> String {
    thread_local! {
        static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    SCRATCH.with_borrow_mut(|scratch| {
        scratch.clear();
        match serde_json::to_writer(&mut *scratch, message) {
            Ok(()) => String::from_utf8_lossy(scratch).into_owned(),
            Err(_) => String::new(),
        }
    })
}

#[derive(Serialize)]
struct ErrorMessage<'a> {
    r#type: &'static str,
    code: &'static str,
    message: &'a str,
}

/// `session`.
#[derive(Serialize)]
pub struct SessionMessage<'a> {
    pub r#type: &'static str,
    pub id: &'a str,
    pub fps: u32,
    pub latency_ms: u64,
    pub lag_ms: u64,
    pub lookahead_ms: u64,
    pub pace: &'static str,
    pub structure: String,
    pub sample_rate: u32,
    pub format: &'static str,
    pub channels: u16,
    pub skeleton: SkeletonMessage<'a>,
}

/// The skeleton in `session`.
#[derive(Serialize)]
pub struct SkeletonMessage<'a> {
    /// The retargeting profile: `model` for the model's own skeleton.
    pub profile: &'static str,
    pub units: &'a str,
    pub up_axis: &'a str,
    pub convention: &'static str,
    pub joints: Vec<JointMessage<'a>>,
    /// VRM humanoid bone name → the joint that carries it.
    pub bones: std::collections::BTreeMap<&'static str, BoneMessage<'a>>,
}

#[derive(Serialize)]
pub struct JointMessage<'a> {
    pub name: &'a str,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: &'a [String],
}

#[derive(Serialize)]
pub struct BoneMessage<'a> {
    pub joint: &'a str,
    pub index: usize,
}

/// A `session`'s coordinate convention, after its handedness.
macro_rules! convention {
    ($handedness:literal) => {
        concat!(
            $handedness,
            "; joint offsets from the parent in `units`; \
a frame's rotations are local (parent-relative) and the identity is the rest pose; \
a joint's world rotation is its parent's times its own; Euler channels in the joint's channel order, degrees"
        )
    };
}

/// The coordinate convention of a right-handed skeleton (the model's
/// own, `vrm`, `vrm0`, `mixamo`), stated in every `session`.
pub const CONVENTION: &str = convention!("BVH: right-handed");

/// The same for a left-handed target (`unity`, `ue5`): the engine's own
/// axes, quaternions as the engine stores them.
pub const CONVENTION_LEFT_HANDED: &str = convention!("left-handed, in the engine's own axes");

impl<'a> SkeletonMessage<'a> {
    /// `skeleton` as the frames of `profile` are on it.
    pub fn new(skeleton: &'a SkeletonSpec, profile: Profile) -> Self {
        let left_handed = profile.conventions().is_some_and(|c| c.left_handed());
        SkeletonMessage {
            profile: profile.name(),
            units: &skeleton.units,
            up_axis: &skeleton.up_axis,
            convention: if left_handed {
                CONVENTION_LEFT_HANDED
            } else {
                CONVENTION
            },
            joints: skeleton
                .joints
                .iter()
                .map(|j| JointMessage {
                    name: &j.name,
                    parent: j.parent,
                    offset: j.offset,
                    channels: &j.channels,
                })
                .collect(),
            bones: skeleton
                .arm_bones
                .iter()
                .filter_map(|&(bone, index)| {
                    let joint = skeleton.joints.get(index)?;
                    Some((
                        bone.vrm_name(),
                        BoneMessage {
                            joint: &joint.name,
                            index,
                        },
                    ))
                })
                .collect(),
        }
    }
}

/// `segment`: a gesture segment as the decoder sees it. A provisional one
/// may be re-sent with a new `duration`; a committed one is final.
#[derive(Serialize)]
pub struct SegmentMessage {
    pub r#type: &'static str,
    pub class: usize,
    /// `seq` of its first frame.
    pub start: u64,
    /// Audio time of its first frame, seconds.
    pub t: f64,
    /// Frames (predicted while provisional).
    pub duration: u64,
    pub committed: bool,
}

/// `affect`: the affect of frame `seq`.
#[derive(Serialize)]
pub struct AffectMessage {
    pub r#type: &'static str,
    pub seq: u64,
    pub t: f64,
    /// What the frame was synthesised with.
    pub affect: [f32; 3],
    /// The estimate from speech.
    pub estimate: [f32; 3],
}

/// `end`.
#[derive(Serialize)]
pub struct EndMessage {
    pub r#type: &'static str,
    pub frames: u64,
    /// Only where the session's end was not seen: a subscriber on another
    /// node than the session's gets `node_lost` (the node is gone; `frames`
    /// is what reached this node) or `shutdown` (this node shuts down).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<&'static str>,
}

/// `dropped`: a subscriber fell behind and lost `messages` messages.
#[derive(Serialize)]
pub struct DroppedMessage {
    pub r#type: &'static str,
    pub messages: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_messages_parse_and_bad_ones_get_their_codes() {
        let m = ClientMessage::parse(r#"{"type":"start","sample_rate":16000,"format":"s16le"}"#);
        let Ok(ClientMessage::Start(s)) = m else {
            panic!("{m:?}")
        };
        let s = s.check(1000, Structure::Prosody).unwrap();
        assert_eq!((s.channels, s.pace, s.lag_ms), (1, Pace::Realtime, 1000));
        for (text, code) in [
            ("{not json", ErrorCode::BadJson),
            (r#"{"type":"dance"}"#, ErrorCode::BadMessage),
            (
                r#"{"type":"start","sample_rate":"fast"}"#,
                ErrorCode::BadMessage,
            ),
            ("[1,2]", ErrorCode::BadMessage),
        ] {
            assert_eq!(ClientMessage::parse(text).unwrap_err().code, code, "{text}");
        }
    }

    #[test]
    fn unsupported_settings_are_named() {
        let start = |json: &str| match ClientMessage::parse(json) {
            Ok(ClientMessage::Start(s)) => s.check(1000, Structure::Prosody),
            other => panic!("{other:?}"),
        };
        for (json, word) in [
            (
                r#"{"type":"start","sample_rate":16000,"format":"u8"}"#,
                "u8",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"format":"s16le","pace":"slow"}"#,
                "slow",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"format":"s16le","lag_ms":99999}"#,
                "lag_ms",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"format":"s16le","structure":"zz"}"#,
                "zz",
            ),
            (
                r#"{"type":"start","sample_rate":16000,"format":"s16le","affect":[2,0,0]}"#,
                "affect",
            ),
        ] {
            let e = start(json).unwrap_err();
            assert_eq!(e.code, ErrorCode::Unsupported);
            assert!(e.message.contains(word), "{}", e.message);
        }
    }

    #[test]
    fn affect_modes() {
        let affect = |json: &str| match ClientMessage::parse(json) {
            Ok(ClientMessage::Affect(a)) => a.check(),
            other => panic!("{other:?}"),
        };
        let r = affect(r#"{"type":"affect","affect":[0.5,0,0]}"#)
            .unwrap()
            .unwrap();
        assert_eq!(r.weight, 1.0);
        let b = affect(r#"{"type":"affect","affect":[0.5,0,0],"mode":"blend"}"#).unwrap();
        assert_eq!(b.unwrap().weight, 0.5);
        assert_eq!(affect(r#"{"type":"affect","affect":null}"#).unwrap(), None);
        assert!(affect(r#"{"type":"affect","affect":[0,0,0],"mode":"mix"}"#).is_err());
    }

    #[test]
    fn every_error_code_has_a_close_code_in_range() {
        for code in [
            ErrorCode::BadJson,
            ErrorCode::UnknownSession,
            ErrorCode::Internal,
        ] {
            assert!((1000..5000).contains(&code.close_code()));
        }
        let f = Failure::new(ErrorCode::TooBig, "x");
        assert_eq!(
            f.to_json(),
            r#"{"type":"error","code":"too_big","message":"x"}"#
        );
    }
}
