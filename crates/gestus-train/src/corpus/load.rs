//! Opening a corpus for training and evaluation: [`Corpus::open`]
//! reads `corpus.toml` ([`super::manifest`]), checks every session and
//! reports **every** problem at once ([`CorpusError::Invalid`], one
//! [`Problem`] per line), then [`Corpus::load`] gives each session's streams
//! on the 40 fps clock: the gesture features of §3.1, the prosody `f^p` of
//! §3.1/§4.1 and the affect `f^a` of §4.1, frame for frame.
//!
//! What `open` does per session (in parallel with rayon, reported in
//! manifest order): reads the motion (the `bvh` field: a BVH, or an SMPL-X
//! `.npz` by its extension, [`gestus_core::mocap::read_motion`]) and resolves the
//! joint map, then extracts the arm features (kept: a few MB per hour, so
//! `load` does not read the motion again); opens the WAV header; reads the
//! affect CSV or looks the emotion up ([`super::affect`]); reads the
//! optional ground truth
//! ([`super::truth`]). Audio is streamed only by [`Session::prosody`], since
//! it depends on the prosody settings.
//!
//! Alignment. `offset_s` is audio time minus mocap time. The session
//! timeline is mocap time: frame `k` is centred at `t_k = 0.025·(k+1)` s of
//! mocap time, which is audio time `t_k + offset_s`. The 16 kHz audio is
//! shifted by `round(offset_s · 16000)` samples before prosody extraction
//! (samples dropped when the offset is positive, silence prepended when it
//! is negative), so prosody frame `k` and mocap frame `k` cover the same
//! instant to 1/16000 s. The session has `T = min(mocap frames, shifted audio
//! frames, ground-truth rows)` frames; longer streams are cut to `T`.
//!
//! Length check. The audio after the offset (`wav duration − offset_s`) and
//! any ground-truth CSV (`rows · 25 ms`) must last as long as the mocap
//! within `max(0.5 s, 2 % of the mocap duration)` ([`length_tolerance_s`]):
//! large enough for a trailing clap or silence, small enough to catch a
//! wrong file or a wrong frame rate. (BEAT2's take `2_scott_0_1_1`: its
//! 63.53 s of motion end 0.56 s before its audio, within the 1.27 s allowed.)
//!
//! Groups. Leave-one-group-out needs two groups or more, but a corpus with
//! one group is still fine for training, so `open` accepts it and
//! [`Corpus::require_groups`] is for `eval` to call.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use ndarray::{s, Array2};
use rayon::prelude::*;

use super::affect::{self, AffectCsvError, AffectTrack};
use super::manifest::{Manifest, SessionEntry, MANIFEST_VERSION};
use super::truth::{self, TruthCsvError};
use gestus_core::audio::wav::{WavError, WavSource};
use gestus_core::audio::ANALYSIS_RATE_HZ;
use gestus_core::clock;
use gestus_core::mocap::{is_npz, read_motion, ArmFeatures, JointMap, JointMapSpec, Skeleton};
use gestus_core::prosody::{ProsodyExtractor, ProsodyFrame, ProsodyParams, HOP_SAMPLES};
use gestus_core::settings::TomlError;

/// The manifest's file name inside a corpus folder.
pub const MANIFEST_FILE: &str = "corpus.toml";
/// Smallest allowed disagreement between stream lengths, seconds.
pub const MIN_LENGTH_TOLERANCE_S: f64 = 0.5;
/// Allowed disagreement between stream lengths, as a fraction of the mocap.
pub const LENGTH_TOLERANCE_FRACTION: f64 = 0.02;

/// How far the audio (after `offset_s`) or a ground-truth CSV may be from
/// the mocap's duration `mocap_s`.
pub fn length_tolerance_s(mocap_s: f64) -> f64 {
    MIN_LENGTH_TOLERANCE_S.max(LENGTH_TOLERANCE_FRACTION * mocap_s)
}

/// One thing wrong with a corpus. Each names its session and file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Problem {
    #[error(
        "manifest version {found} is not supported (this build reads version {MANIFEST_VERSION})"
    )]
    UnsupportedVersion { found: u32 },
    #[error("the manifest lists no sessions")]
    NoSessions,
    #[error("session `{session}`: the id is used by {count} sessions")]
    DuplicateId { session: String, count: usize },
    #[error("session `{session}`: has neither `affect_csv` nor `emotion`; give exactly one")]
    NoAffect { session: String },
    #[error("session `{session}`: has both `affect_csv` and `emotion`; give exactly one")]
    BothAffect { session: String },
    #[error("session `{session}`: offset_s = {offset_s} is not a finite number")]
    BadOffset { session: String, offset_s: f64 },
    #[error("session `{session}`: {what} file {} does not exist", path.display())]
    MissingFile {
        session: String,
        what: &'static str,
        path: PathBuf,
    },
    #[error("session `{session}`: {message}")]
    Bvh {
        session: String,
        path: PathBuf,
        message: String,
    },
    #[error("session `{session}`: {}: {message}", path.display())]
    JointMap {
        session: String,
        path: PathBuf,
        message: String,
    },
    #[error("session `{session}`: {message}")]
    Wav {
        session: String,
        path: PathBuf,
        message: String,
    },
    #[error("session `{session}`: {what} {} lasts {other_s:.3} s but the mocap lasts {mocap_s:.3} s (tolerance {tolerance_s:.3} s)", path.display())]
    LengthMismatch {
        session: String,
        /// `"audio (after offset_s)"`, `"labels"` or `"f0"`.
        what: &'static str,
        path: PathBuf,
        other_s: f64,
        mocap_s: f64,
        tolerance_s: f64,
    },
    #[error(
        "session `{session}`: no whole 25 ms frame is covered by both the mocap and the audio"
    )]
    TooShort { session: String },
    #[error("session `{session}`: affect CSV {}: {source}", path.display())]
    AffectCsv {
        session: String,
        path: PathBuf,
        source: AffectCsvError,
    },
    #[error("session `{session}`: affect CSV {}: {source}", path.display())]
    AffectValue {
        session: String,
        path: PathBuf,
        source: AffectCsvError,
    },
    #[error(
        "session `{session}`: unknown emotion `{label}` (known: {})",
        known_emotions()
    )]
    UnknownEmotion { session: String, label: String },
    #[error("session `{session}`: {what} CSV {}: {source}", path.display())]
    TruthCsv {
        session: String,
        what: &'static str,
        path: PathBuf,
        source: TruthCsvError,
    },
}

fn known_emotions() -> String {
    affect::EMOTIONS
        .iter()
        .map(|e| e.label)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Why a corpus could not be opened or loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CorpusError {
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Toml { path: PathBuf, source: TomlError },
    #[error("{}: {} problem(s):\n{}", path.display(), problems.len(), problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid {
        path: PathBuf,
        problems: Vec<Problem>,
    },
    #[error("{}: leave-one-group-out needs at least {needed} groups, the corpus has {found}", path.display())]
    TooFewGroups {
        path: PathBuf,
        found: usize,
        needed: usize,
    },
    #[error("session `{session}`: {source}")]
    Audio { session: String, source: WavError },
    #[error("session `{session}`: {} gave {found} prosody frames, {expected} were expected (the file is shorter than its header says)", path.display())]
    ShortAudio {
        session: String,
        path: PathBuf,
        found: usize,
        expected: usize,
    },
}

/// Where a session's affect comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum SessionAffect {
    /// A continuous annotation (`affect_csv`).
    Track { path: PathBuf, track: AffectTrack },
    /// A categorical label (`emotion`) and its constant A/V/D.
    Emotion { label: String, avd: [f32; 3] },
}

/// One checked session.
#[derive(Clone, Debug)]
pub struct Session {
    id: String,
    group: String,
    bvh_path: PathBuf,
    wav_path: PathBuf,
    offset_s: f64,
    affect: SessionAffect,
    labels: Option<Vec<u32>>,
    f0_hz: Option<Vec<f32>>,
    mocap: ArmFeatures,
    skeleton: Skeleton,
    joint_map: JointMap,
    frames: usize,
}

/// A session's streams, `frames()` rows each, frame `k` at
/// `t_k = 0.025·(k+1)` s of mocap time.
#[derive(Clone, Debug)]
pub struct SessionData {
    pub id: String,
    pub group: String,
    /// `T × 24` arm features ([`ArmFeatures::features`]).
    pub gesture: Array2<f32>,
    /// `T` prosody frames; `prosody[k].index == k`.
    pub prosody: Vec<ProsodyFrame>,
    /// `T × 3`: activation, valence, dominance in [-1, 1].
    pub affect: Array2<f32>,
    /// Ground-truth class per frame, if the session has a labels CSV.
    pub labels: Option<Vec<u32>>,
    /// Ground-truth F0 per frame (Hz; 0 unvoiced, −1 not scored), if given.
    pub f0_hz: Option<Vec<f32>>,
}

impl SessionData {
    /// `T`.
    pub fn frames(&self) -> usize {
        self.prosody.len()
    }

    /// `T × 6`: the normalised prosody features `f^p` of each frame.
    pub fn prosody_features(&self) -> Array2<f32> {
        Array2::from_shape_fn((self.prosody.len(), 6), |(k, c)| {
            self.prosody[k].features[c]
        })
    }
}

impl Session {
    pub fn id(&self) -> &str {
        &self.id
    }

    pub fn group(&self) -> &str {
        &self.group
    }

    pub fn bvh_path(&self) -> &Path {
        &self.bvh_path
    }

    pub fn wav_path(&self) -> &Path {
        &self.wav_path
    }

    /// Audio time minus mocap time, seconds.
    pub fn offset_s(&self) -> f64 {
        self.offset_s
    }

    /// `T`: the frames every stream of the session has.
    pub fn frames(&self) -> usize {
        self.frames
    }

    pub fn affect_source(&self) -> &SessionAffect {
        &self.affect
    }

    /// The arm features of the whole take (may be longer than `T`).
    pub fn mocap(&self) -> &ArmFeatures {
        &self.mocap
    }

    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    pub fn joint_map(&self) -> &JointMap {
        &self.joint_map
    }

    /// `T × 3` affect per frame.
    pub fn affect(&self) -> Array2<f32> {
        match &self.affect {
            SessionAffect::Track { track, .. } => track.resample(self.frames),
            SessionAffect::Emotion { avd, .. } => affect::constant(*avd, self.frames),
        }
    }

    /// The ground-truth classes, cut to `T`.
    pub fn labels(&self) -> Option<&[u32]> {
        self.labels.as_deref().map(|l| &l[..self.frames])
    }

    /// The ground-truth F0, cut to `T`.
    pub fn f0_hz(&self) -> Option<&[f32]> {
        self.f0_hz.as_deref().map(|f| &f[..self.frames])
    }

    /// Streams the WAV through the prosody extractor, shifted by `offset_s`
    /// so that frame `k` is mocap frame `k`; `T` frames.
    pub fn prosody(&self, params: &ProsodyParams) -> Result<Vec<ProsodyFrame>, CorpusError> {
        let audio_err = |source| CorpusError::Audio {
            session: self.id.clone(),
            source,
        };
        let mut source = WavSource::open(&self.wav_path).map_err(audio_err)?;
        let mut input = source.audio_input().map_err(audio_err)?;
        let mut extractor = ProsodyExtractor::new(params.clone());
        let mut frames: Vec<ProsodyFrame> = Vec::with_capacity(self.frames + 1);
        let shift = offset_samples(self.offset_s);
        if shift < 0 {
            // Audio starts after the mocap: silence stands in for it.
            let zeros = vec![0.0f32; HOP_SAMPLES];
            let mut left = shift.unsigned_abs() as usize;
            while left > 0 {
                let n = left.min(zeros.len());
                extractor.process(&zeros[..n], &mut |f| frames.push(*f));
                left -= n;
            }
        }
        let mut skip = shift.max(0) as usize;
        source
            .stream_into(&mut input, &mut |samples| {
                let take = skip.min(samples.len());
                skip -= take;
                let rest = &samples[take..];
                if !rest.is_empty() {
                    extractor.process(rest, &mut |f| frames.push(*f));
                }
            })
            .map_err(audio_err)?;
        extractor.finish(&mut |f| frames.push(*f));
        if frames.len() < self.frames {
            return Err(CorpusError::ShortAudio {
                session: self.id.clone(),
                path: self.wav_path.clone(),
                found: frames.len(),
                expected: self.frames,
            });
        }
        frames.truncate(self.frames);
        Ok(frames)
    }

    /// All streams of the session, `T` frames each.
    pub fn load(&self, params: &ProsodyParams) -> Result<SessionData, CorpusError> {
        Ok(SessionData {
            id: self.id.clone(),
            group: self.group.clone(),
            gesture: self
                .mocap
                .features()
                .slice(s![..self.frames, ..])
                .to_owned(),
            prosody: self.prosody(params)?,
            affect: self.affect(),
            labels: self.labels().map(<[u32]>::to_vec),
            f0_hz: self.f0_hz().map(<[f32]>::to_vec),
        })
    }
}

/// The 16 kHz sample shift for `offset_s`.
fn offset_samples(offset_s: f64) -> i64 {
    (offset_s * ANALYSIS_RATE_HZ as f64).round() as i64
}

/// Prosody frames a WAV of `wav_frames` sample frames at `rate_hz` gives
/// after shifting by `offset_s` (as [`Session::prosody`] computes them).
fn audio_frames(wav_frames: u64, rate_hz: u32, offset_s: f64) -> usize {
    let n16 = (wav_frames * ANALYSIS_RATE_HZ as u64).div_ceil(rate_hz as u64) as i64;
    let shifted = (n16 - offset_samples(offset_s)).max(0) as u64;
    (shifted / HOP_SAMPLES as u64) as usize
}

/// A checked, opened corpus.
#[derive(Clone, Debug)]
pub struct Corpus {
    manifest_path: PathBuf,
    manifest: Manifest,
    sessions: Vec<Session>,
}

impl Corpus {
    /// Opens `path`: a corpus folder (its `corpus.toml` is read) or a
    /// manifest file. Paths in the manifest are relative to its folder.
    pub fn open(path: impl AsRef<Path>) -> Result<Corpus, CorpusError> {
        let path = path.as_ref();
        let manifest_path = if path.is_dir() {
            path.join(MANIFEST_FILE)
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&manifest_path).map_err(|source| CorpusError::Read {
            path: manifest_path.clone(),
            source,
        })?;
        let manifest = Manifest::parse(&text).map_err(|source| CorpusError::Toml {
            path: manifest_path.clone(),
            source,
        })?;
        let dir = manifest_path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let mut problems = manifest_problems(&manifest);
        let spec = manifest.joint_map.as_ref();
        let checked: Vec<Result<Session, Vec<Problem>>> = manifest
            .sessions
            .par_iter()
            .map(|entry| check_session(&dir, entry, spec))
            .collect();
        let mut sessions = Vec::with_capacity(checked.len());
        for result in checked {
            match result {
                Ok(session) => sessions.push(session),
                Err(p) => problems.extend(p),
            }
        }
        if !problems.is_empty() {
            return Err(CorpusError::Invalid {
                path: manifest_path,
                problems,
            });
        }
        Ok(Corpus {
            manifest_path,
            manifest,
            sessions,
        })
    }

    pub fn manifest_path(&self) -> &Path {
        &self.manifest_path
    }

    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    pub fn name(&self) -> &str {
        &self.manifest.name
    }

    /// The sessions, in manifest order.
    pub fn sessions(&self) -> &[Session] {
        &self.sessions
    }

    /// The distinct groups, sorted.
    pub fn groups(&self) -> Vec<&str> {
        let set: BTreeSet<&str> = self.sessions.iter().map(|s| s.group.as_str()).collect();
        set.into_iter().collect()
    }

    /// Fails unless the corpus has at least `needed` groups (`eval` asks
    /// for 2: leave-one-group-out).
    pub fn require_groups(&self, needed: usize) -> Result<(), CorpusError> {
        let found = self.groups().len();
        if found < needed {
            return Err(CorpusError::TooFewGroups {
                path: self.manifest_path.clone(),
                found,
                needed,
            });
        }
        Ok(())
    }

    /// Every session's streams, in manifest order (sessions in parallel; the
    /// first failing session in manifest order is reported).
    pub fn load(&self, params: &ProsodyParams) -> Result<Vec<SessionData>, CorpusError> {
        self.load_with_progress(params, &|| ())
    }

    /// [`Corpus::load`], calling `session_done` as each session is loaded
    /// (from the worker threads; for a progress bar).
    pub fn load_with_progress(
        &self,
        params: &ProsodyParams,
        session_done: &(dyn Fn() + Sync),
    ) -> Result<Vec<SessionData>, CorpusError> {
        let loaded: Vec<Result<SessionData, CorpusError>> = self
            .sessions
            .par_iter()
            .map(|s| {
                let data = s.load(params);
                session_done();
                data
            })
            .collect();
        loaded.into_iter().collect()
    }
}

fn manifest_problems(manifest: &Manifest) -> Vec<Problem> {
    let mut problems = Vec::new();
    if manifest.version != MANIFEST_VERSION {
        problems.push(Problem::UnsupportedVersion {
            found: manifest.version,
        });
    }
    if manifest.sessions.is_empty() {
        problems.push(Problem::NoSessions);
    }
    let mut seen = BTreeSet::new();
    for entry in &manifest.sessions {
        let count = manifest
            .sessions
            .iter()
            .filter(|e| e.id == entry.id)
            .count();
        if count > 1 && seen.insert(entry.id.as_str()) {
            problems.push(Problem::DuplicateId {
                session: entry.id.clone(),
                count,
            });
        }
    }
    problems
}

/// Reads one ground-truth CSV, recording its problem if it has one.
fn truth_rows<T>(
    session: &str,
    what: &'static str,
    path: Option<PathBuf>,
    parse: fn(&str) -> Result<Vec<T>, TruthCsvError>,
    problems: &mut Vec<Problem>,
) -> Option<(PathBuf, Vec<T>)> {
    let path = path?;
    match truth::read(&path).and_then(|text| parse(&text)) {
        Ok(rows) => Some((path, rows)),
        Err(source) => {
            problems.push(Problem::TruthCsv {
                session: session.to_string(),
                what,
                path,
                source,
            });
            None
        }
    }
}

/// Checks one session, collecting all its problems.
fn check_session(
    dir: &Path,
    entry: &SessionEntry,
    spec: Option<&JointMapSpec>,
) -> Result<Session, Vec<Problem>> {
    let session = entry.id.clone();
    let mut problems = Vec::new();
    let existing = |what: &'static str, rel: &Path, problems: &mut Vec<Problem>| {
        let path = dir.join(rel);
        if path.is_file() {
            Some(path)
        } else {
            problems.push(Problem::MissingFile {
                session: session.clone(),
                what,
                path,
            });
            None
        }
    };
    let motion_what = if is_npz(&entry.bvh) {
        "SMPL-X .npz"
    } else {
        "BVH"
    };
    let bvh_path = existing(motion_what, &entry.bvh, &mut problems);
    let wav_path = existing("WAV", &entry.wav, &mut problems);
    let affect_path = entry
        .affect_csv
        .as_deref()
        .and_then(|p| existing("affect CSV", p, &mut problems));
    let labels_path = entry
        .labels_csv
        .as_deref()
        .and_then(|p| existing("labels CSV", p, &mut problems));
    let f0_path = entry
        .f0_csv
        .as_deref()
        .and_then(|p| existing("f0 CSV", p, &mut problems));

    if !entry.offset_s.is_finite() {
        problems.push(Problem::BadOffset {
            session: session.clone(),
            offset_s: entry.offset_s,
        });
    }

    let affect = match (&entry.affect_csv, &entry.emotion) {
        (None, None) => {
            problems.push(Problem::NoAffect {
                session: session.clone(),
            });
            None
        }
        (Some(_), Some(_)) => {
            problems.push(Problem::BothAffect {
                session: session.clone(),
            });
            None
        }
        (Some(_), None) => affect_path.and_then(|path| match AffectTrack::read_csv(&path) {
            Ok(track) => Some(SessionAffect::Track { path, track }),
            Err(source) => {
                let session = session.clone();
                problems.push(if source.is_value_error() {
                    Problem::AffectValue {
                        session,
                        path,
                        source,
                    }
                } else {
                    Problem::AffectCsv {
                        session,
                        path,
                        source,
                    }
                });
                None
            }
        }),
        (None, Some(label)) => match affect::emotion_avd(label) {
            Some(avd) => Some(SessionAffect::Emotion {
                label: label.clone(),
                avd,
            }),
            None => {
                problems.push(Problem::UnknownEmotion {
                    session: session.clone(),
                    label: label.clone(),
                });
                None
            }
        },
    };

    let mocap = bvh_path.as_ref().and_then(|path| match read_motion(path) {
        Err(e) => {
            problems.push(Problem::Bvh {
                session: session.clone(),
                path: path.clone(),
                message: e.to_string(),
            });
            None
        }
        Ok(bvh) => match JointMap::resolve(bvh.skeleton(), spec) {
            Err(e) => {
                problems.push(Problem::JointMap {
                    session: session.clone(),
                    path: path.clone(),
                    message: e.to_string(),
                });
                None
            }
            Ok(map) => {
                let duration_s = bvh.frames() as f64 * bvh.nominal_frame_time_s();
                let features = ArmFeatures::extract(&bvh, &map);
                Some((features, bvh.skeleton().clone(), map, duration_s))
            }
        },
    });

    let wav = wav_path
        .as_ref()
        .and_then(|path| match WavSource::open(path) {
            Err(e) => {
                problems.push(Problem::Wav {
                    session: session.clone(),
                    path: path.clone(),
                    message: e.to_string(),
                });
                None
            }
            Ok(source) => {
                let rate_hz = source.sample_rate_hz();
                let wav_frames = (source.duration_s() * rate_hz as f64).round() as u64;
                Some((source.duration_s(), wav_frames, rate_hz))
            }
        });

    let labels = truth_rows(
        &session,
        "labels",
        labels_path,
        truth::parse_labels,
        &mut problems,
    );
    let f0 = truth_rows(&session, "f0", f0_path, truth::parse_f0, &mut problems);

    let mut frames = None;
    if let (Some((features, _, _, mocap_s)), Some((wav_s, wav_frames, rate_hz)), true) =
        (&mocap, &wav, entry.offset_s.is_finite())
    {
        let tolerance_s = length_tolerance_s(*mocap_s);
        let mut mismatch = |what, path: &Path, other_s: f64| {
            if (other_s - mocap_s).abs() > tolerance_s {
                problems.push(Problem::LengthMismatch {
                    session: session.clone(),
                    what,
                    path: path.to_path_buf(),
                    other_s,
                    mocap_s: *mocap_s,
                    tolerance_s,
                });
            }
        };
        if let Some(path) = &wav_path {
            mismatch("audio (after offset_s)", path, wav_s - entry.offset_s);
        }
        let mut t = features
            .frames()
            .min(audio_frames(*wav_frames, *rate_hz, entry.offset_s));
        if let Some((path, rows)) = &labels {
            mismatch("labels", path, rows.len() as f64 * clock::HOP_S);
            t = t.min(rows.len());
        }
        if let Some((path, rows)) = &f0 {
            mismatch("f0", path, rows.len() as f64 * clock::HOP_S);
            t = t.min(rows.len());
        }
        if t == 0 {
            problems.push(Problem::TooShort {
                session: session.clone(),
            });
        }
        frames = Some(t);
    }

    match (
        problems.is_empty(),
        mocap,
        affect,
        frames,
        bvh_path,
        wav_path,
    ) {
        (
            true,
            Some((mocap, skeleton, joint_map, _)),
            Some(affect),
            Some(frames),
            Some(bvh_path),
            Some(wav_path),
        ) => Ok(Session {
            id: entry.id.clone(),
            group: entry.group.clone(),
            bvh_path,
            wav_path,
            offset_s: entry.offset_s,
            affect,
            labels: labels.map(|(_, l)| l),
            f0_hz: f0.map(|(_, f)| f),
            mocap,
            skeleton,
            joint_map,
            frames,
        }),
        _ => Err(problems),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn audio_frames_follow_the_offset_shift() {
        // 2 s at 16 kHz: 80 frames; +0.1 s drops 4 frames, −0.1 s adds 4.
        assert_eq!(audio_frames(32_000, 16_000, 0.0), 80);
        assert_eq!(audio_frames(32_000, 16_000, 0.1), 76);
        assert_eq!(audio_frames(32_000, 16_000, -0.1), 84);
        // 44.1 kHz: ceil(n·16000/44100) samples at 16 kHz.
        assert_eq!(audio_frames(44_100, 44_100, 0.0), 40);
        assert_eq!(audio_frames(100, 16_000, 1.0), 0);
    }

    #[test]
    fn tolerance_is_half_a_second_or_two_percent() {
        assert_eq!(length_tolerance_s(10.0), 0.5);
        assert!((length_tolerance_s(100.0) - 2.0).abs() < 1e-12);
    }
}
