//! Recording a live session into the `[record] dir` (`docs/recording.md`):
//! the frames as BVH on the session's skeleton profile, their JSON as JSON
//! lines, and the audio as WAV, exactly as received. Not a stage: it adds
//! no delay (it writes what the engine emits, on the engine's worker
//! thread).
//!
//! A recording is four files named after it (`NAME.bvh`, `NAME.jsonl`,
//! `NAME.wav`, and `NAME.json`, its [`RecordingInfo`]); `NAME` is
//! `YYYYMMDDTHHMMSSZ-SESSION-N`, so names sort by start time.
//!
//! Choices:
//! - **Start.** `"record": true` in `start` records from the first sample
//!   and frame: the WAV is then the audio the engine ran, and `gestus synth`
//!   on it reproduces the BVH and the JSON lines frame for frame (same lag,
//!   structure, affect and `--skeleton`). `POST /v1/sessions/{id}/record`
//!   hands a [`Recorder`] to the session through its [`RecordSlot`], which
//!   the engine polls (one atomic load) before each block of audio: the
//!   recording starts at the next frame boundary of audio time, `k0 = ⌈P /
//!   hop⌉` for `P` the audio already run, and its first frame is session
//!   frame `k0` (frames lag the audio, so that frame is still to come).
//!   The WAV starts at `k0 · 25 ms` of the session's audio, so BVH frame
//!   `i` and the WAV at `i · 25 ms` are the same moment; `synth` on that
//!   WAV gives frames for the same audio but not the same frames (its
//!   decoder and normaliser start afresh). [`RecordingInfo`] keeps `k0`
//!   (`first_seq`) and `audio_start_s`.
//! - **Crash safety.** Motion and JSON lines are kept in memory and written
//!   whole once per second of frames ([`FLUSH_EVERY_FRAMES`]); the BVH's
//!   `Frames:` is a fixed-width field rewritten in place after each write,
//!   and hound's `flush` rewrites the WAV's sizes, so a killed server leaves
//!   valid files missing at most the last second. (The BVH has one window
//!   of a few syscalls, between the lines' write and the count's, where a
//!   crash leaves more lines than `Frames:`.)
//! - **End.** The files are finished (last lines, sizes, `finished` in the
//!   info) on `stop`, on the server's drain (SIGTERM: the drain stops every
//!   session), and when the engine goes without a `stop` (the client left,
//!   an error): then by `Drop`.
//! - **Limits.** `max_bytes` counts all three media files; a write that
//!   would pass it stops the recording (files valid, at most `max_bytes`)
//!   and the session goes on. `max_recordings` counts the recordings in
//!   the directory (their `.json`), live ones included; past it a request is
//!   refused (`record_limit`). A write error (disk full) stops the
//!   recording, not the session, with one log line.
//! - **Telling the client.** The engine emits a `record` message when a
//!   recording starts and when it stops (`reason` `end`, `max_bytes` or
//!   `write_error`); it goes to the client and the subscribers like every
//!   session message.
//!
//! Allocation: files and buffers at the start; per frame, only the buffers'
//! growth during the first second.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::SystemTime;

use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

use super::protocol::{to_json, ErrorCode, Failure, SampleFormat, StreamSettings};
use gestus_core::animation::Frame;
use gestus_core::clock::FPS;
use gestus_core::mocap::{MotionWriter, Skeleton};
use gestus_core::model::Model;
use gestus_core::retarget::Retargeter;

mod config;

pub use config::{RecordConfig, RecordConfigError, RecordParams, MAX_BYTES_LIMIT, MIN_MAX_BYTES};

/// Frames between two writes to disk: a crash loses at most this many.
pub const FLUSH_EVERY_FRAMES: u64 = FPS as u64;
/// Digits of the BVH's `Frames:` field (padded with spaces).
const FRAMES_FIELD_WIDTH: usize = 10;

/// Why a recording could not start or be listed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    #[error("recording is off: the server has no [record] dir")]
    Off,
    #[error("the recording directory holds its maximum of {max} recordings")]
    Limit { max: usize },
    #[error("session {id} is already being recorded")]
    Busy { id: String },
    #[error("no live session {id:?}")]
    UnknownSession { id: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Wav { path: PathBuf, source: hound::Error },
    #[error("the recording's skeleton: {0}")]
    Skeleton(String),
}

impl RecordError {
    /// The `error` a client gets.
    pub fn failure(&self) -> Failure {
        let code = match self {
            RecordError::Off => ErrorCode::RecordingOff,
            RecordError::Limit { .. } => ErrorCode::RecordLimit,
            RecordError::Busy { .. } => ErrorCode::AlreadyRecording,
            RecordError::UnknownSession { .. } => ErrorCode::UnknownSession,
            RecordError::Io { .. } | RecordError::Wav { .. } | RecordError::Skeleton(_) => {
                ErrorCode::Internal
            }
        };
        Failure::new(code, self.to_string())
    }

    /// The HTTP status of `POST /v1/sessions/{id}/record` refused so.
    pub fn http_status(&self) -> u16 {
        match self {
            RecordError::Off => 501,
            RecordError::Limit { .. } => 507,
            RecordError::Busy { .. } => 409,
            RecordError::UnknownSession { .. } => 404,
            RecordError::Io { .. } | RecordError::Wav { .. } | RecordError::Skeleton(_) => 500,
        }
    }
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.to_owned(),
        source,
    }
}

/// A recording's files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingFiles {
    pub bvh: PathBuf,
    pub jsonl: PathBuf,
    pub wav: PathBuf,
}

/// A recording as its `NAME.json` holds it and `GET /v1/recordings` lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingInfo {
    pub name: String,
    /// The recorded session's id.
    pub session: String,
    /// The skeleton profile the BVH and the frames are on.
    pub profile: String,
    /// The WAV's samples as the client sent them: `s16le` or `f32le`.
    pub format: String,
    pub sample_rate: u32,
    pub channels: u16,
    /// The session frame that is the BVH's first (0 when recorded from `start`).
    pub first_seq: u64,
    /// Where the WAV starts in the session's audio, seconds.
    pub audio_start_s: f64,
    /// Frames on disk.
    pub frames: u64,
    /// The three media files' bytes, on disk or about to be.
    pub bytes: u64,
    /// UTC, RFC 3339.
    pub started: String,
    /// UTC, RFC 3339; `None` while live, or if the server died first.
    pub finished: Option<String>,
    /// Why it stopped: `end`, `max_bytes`, `write_error`, `dropped` (the
    /// session went without `stop`), `interrupted` (the server died).
    pub stopped: Option<String>,
    pub live: bool,
    pub files: RecordingFiles,
}

/// A live recording's counters, for the listing.
#[derive(Default)]
struct Progress {
    frames: AtomicU64,
    bytes: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The server's recordings: the directory, its limits, the live ones.
pub struct Recordings {
    params: RecordParams,
    /// Held while counting and creating, so that two requests cannot both
    /// take the last place.
    creating: Mutex<()>,
    live: Mutex<HashMap<String, Arc<Progress>>>,
    next: AtomicU64,
}

impl Recordings {
    /// Creates the directory if recording is on.
    pub fn new(params: RecordParams) -> Result<Self, RecordError> {
        if let Some(dir) = &params.dir {
            std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        }
        Ok(Recordings {
            params,
            creating: Mutex::new(()),
            live: Mutex::new(HashMap::new()),
            next: AtomicU64::new(1),
        })
    }

    pub fn params(&self) -> &RecordParams {
        &self.params
    }

    fn dir(&self) -> Result<&Path, RecordError> {
        self.params.dir.as_deref().ok_or(RecordError::Off)
    }

    /// The `.json` of every recording in the directory.
    fn infos(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).map_err(io_error(dir))? {
            let path = e.map_err(io_error(dir))?.path();
            if path.extension().is_some_and(|x| x == "json") {
                out.push(path);
            }
        }
        Ok(out)
    }

    /// A recorder for session `id` (files created, not yet fed).
    fn begin(
        self: &Arc<Self>,
        model: &Model,
        id: &str,
        settings: &StreamSettings,
    ) -> Result<Recorder, RecordError> {
        let dir = self.dir()?;
        let _creating = lock(&self.creating);
        if Self::infos(dir)?.len() >= self.params.max_recordings {
            return Err(RecordError::Limit {
                max: self.params.max_recordings,
            });
        }
        let retarget = Retargeter::new(&model.skeleton, settings.skeleton)
            .map_err(|e| RecordError::Skeleton(e.to_string()))?;
        let skeleton = retarget
            .target()
            .to_skeleton()
            .map_err(|e| RecordError::Skeleton(e.to_string()))?;
        let frame = retarget
            .frame()
            .map_err(|e| RecordError::Skeleton(e.to_string()))?;
        let bone_joints = frame
            .bones
            .iter()
            .map(|b| skeleton.index_of(&b.joint))
            .collect();
        let now = SystemTime::now();
        let safe_id: String = id
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        // A name already taken (a restarted server's counter) moves on.
        let (name, bvh) = loop {
            let n = self.next.fetch_add(1, Ordering::Relaxed);
            let name = format!("{}-{safe_id}-{n}", utc_compact(now));
            let path = dir.join(format!("{name}.bvh"));
            match File::options().write(true).create_new(true).open(&path) {
                Ok(f) => break (name, f),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(io_error(&path)(e)),
            }
        };
        let files = RecordingFiles {
            bvh: dir.join(format!("{name}.bvh")),
            jsonl: dir.join(format!("{name}.jsonl")),
            wav: dir.join(format!("{name}.wav")),
        };
        let jsonl = File::options()
            .write(true)
            .create_new(true)
            .open(&files.jsonl)
            .map_err(io_error(&files.jsonl))?;
        let spec = hound::WavSpec {
            channels: settings.channels,
            sample_rate: settings.sample_rate_hz,
            bits_per_sample: 8 * settings.format.bytes() as u16,
            sample_format: match settings.format {
                SampleFormat::S16le => hound::SampleFormat::Int,
                SampleFormat::F32le => hound::SampleFormat::Float,
            },
        };
        let wav_file = File::options()
            .write(true)
            .create_new(true)
            .open(&files.wav)
            .map_err(io_error(&files.wav))?;
        let wav = hound::WavWriter::new(BufWriter::new(wav_file), spec).map_err(|source| {
            RecordError::Wav {
                path: files.wav.clone(),
                source,
            }
        })?;
        let mut header = skeleton.hierarchy_text();
        header.push_str("MOTION\nFrames: ");
        let frames_field_at = header.len() as u64;
        let _ = write!(
            header,
            "{:<width$}\nFrame Time: {:.8}\n",
            0,
            1.0 / FPS as f64,
            width = FRAMES_FIELD_WIDTH
        );
        let mut bvh = bvh;
        bvh.write_all(header.as_bytes())
            .map_err(io_error(&files.bvh))?;
        // hound's header: WAVEFORMATEXTENSIBLE past 2 channels or 16 bits.
        let wav_header = if spec.channels > 2 || spec.bits_per_sample > 16 {
            68
        } else {
            44
        };
        let bytes = (header.len() + wav_header) as u64;
        let info = RecordingInfo {
            name: name.clone(),
            session: id.to_string(),
            profile: settings.skeleton.name().to_string(),
            format: settings.format.as_str().to_string(),
            sample_rate: settings.sample_rate_hz,
            channels: settings.channels,
            first_seq: 0,
            audio_start_s: 0.0,
            frames: 0,
            bytes,
            started: utc_rfc3339(now),
            finished: None,
            stopped: None,
            live: true,
            files,
        };
        let progress = Arc::new(Progress::default());
        progress.bytes.store(bytes, Ordering::Relaxed);
        let line_bytes = skeleton.channel_count() * 12;
        let recorder = Recorder {
            recordings: self.clone(),
            motion: MotionWriter::new(&skeleton),
            rotations: vec![UnitQuaternion::identity(); skeleton.len()],
            skeleton,
            bone_joints,
            bvh,
            bvh_lines: String::with_capacity(line_bytes * (FLUSH_EVERY_FRAMES as usize + 1)),
            frames_field_at,
            jsonl,
            jsonl_lines: String::with_capacity(1024 * (FLUSH_EVERY_FRAMES as usize + 1)),
            wav: Some(wav),
            format: settings.format,
            channels: u64::from(settings.channels.max(1)),
            sample_rate_hz: u64::from(settings.sample_rate_hz),
            wav_samples: 0,
            frames_buffered: 0,
            bytes,
            max_bytes: self.params.max_bytes,
            skip_samples: 0,
            progress: progress.clone(),
            info,
            failure: None,
            closed: false,
        };
        recorder.write_info()?;
        lock(&self.live).insert(name.clone(), progress);
        tracing::info!(recording = %name, session = %id, "recording started");
        Ok(recorder)
    }

    /// Every recording in the directory, oldest first; the live ones with
    /// their current counts. Empty when recording is off.
    pub fn list(&self) -> Result<Vec<RecordingInfo>, RecordError> {
        let Ok(dir) = self.dir() else {
            return Ok(Vec::new());
        };
        let live = lock(&self.live);
        let mut out = Vec::new();
        for path in Self::infos(dir)? {
            // A file that is not one of ours, or half written, is skipped.
            let Some(mut info) = std::fs::read(&path)
                .ok()
                .and_then(|b| serde_json::from_slice::<RecordingInfo>(&b).ok())
            else {
                continue;
            };
            match live.get(&info.name) {
                Some(p) => {
                    info.frames = p.frames.load(Ordering::Relaxed);
                    info.bytes = p.bytes.load(Ordering::Relaxed);
                }
                None => {
                    info.live = false;
                    if info.stopped.is_none() {
                        info.stopped = Some("interrupted".into());
                    }
                }
            }
            out.push(info);
        }
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(out)
    }
}

/// Starts recording session `id` (on `settings`): the recorder is offered
/// through the session's `slot` to its engine, which takes it before its
/// next audio.
pub(crate) fn start(
    recordings: &Arc<Recordings>,
    model: &Model,
    slot: &RecordSlot,
    id: &str,
    settings: &StreamSettings,
) -> Result<RecordingInfo, RecordError> {
    recordings.dir()?;
    if !slot.reserve() {
        return Err(RecordError::Busy { id: id.to_string() });
    }
    match recordings.begin(model, id, settings) {
        Ok(r) => {
            let info = r.info.clone();
            slot.offer(r);
            Ok(info)
        }
        Err(e) => {
            slot.release();
            Err(e)
        }
    }
}

/// A session's way to its engine's recording: written by a record request,
/// polled by the engine (one atomic load per block of audio).
#[derive(Default)]
pub(crate) struct RecordSlot {
    /// A recording is offered or running (a second request: 409).
    busy: AtomicBool,
    offered: AtomicBool,
    pending: Mutex<Option<Recorder>>,
}

impl RecordSlot {
    /// Takes the session's one recording place, if free.
    fn reserve(&self) -> bool {
        self.busy
            .compare_exchange(false, true, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
    }

    fn release(&self) {
        self.busy.store(false, Ordering::Release);
    }

    fn offer(&self, r: Recorder) {
        *lock(&self.pending) = Some(r);
        self.offered.store(true, Ordering::Release);
    }

    fn take(&self) -> Option<Recorder> {
        if self.offered.load(Ordering::Acquire) && self.offered.swap(false, Ordering::AcqRel) {
            lock(&self.pending).take()
        } else {
            None
        }
    }
}

/// Why a running recording stopped before its end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stop {
    MaxBytes,
    WriteError,
}

impl Stop {
    fn as_str(self) -> &'static str {
        match self {
            Stop::MaxBytes => "max_bytes",
            Stop::WriteError => "write_error",
        }
    }
}

/// `record`: a recording of this session started or stopped.
#[derive(Serialize)]
struct RecordMessage<'a> {
    r#type: &'static str,
    state: &'static str,
    name: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<&'a str>,
    frames: u64,
    bytes: u64,
}

/// One recording being written (see the module doc).
pub(crate) struct Recorder {
    recordings: Arc<Recordings>,
    info: RecordingInfo,
    progress: Arc<Progress>,
    skeleton: Skeleton,
    motion: MotionWriter,
    /// The BVH frame's joint rotations: the rest pose but for the arms.
    rotations: Vec<UnitQuaternion<f64>>,
    /// Per bone of a frame, its joint in `skeleton`.
    bone_joints: Vec<Option<usize>>,
    bvh: File,
    /// Whole motion lines not yet written, so that the file always holds
    /// exactly `Frames:` of them.
    bvh_lines: String,
    /// Where the `Frames:` count is in the BVH.
    frames_field_at: u64,
    jsonl: File,
    jsonl_lines: String,
    /// `None` once finalised.
    wav: Option<hound::WavWriter<BufWriter<File>>>,
    format: SampleFormat,
    channels: u64,
    sample_rate_hz: u64,
    /// Interleaved samples in the WAV.
    wav_samples: u64,
    frames_buffered: u64,
    bytes: u64,
    max_bytes: u64,
    /// Interleaved samples still to leave out, up to the first frame's time.
    skip_samples: u64,
    /// The write error that stopped the recording.
    failure: Option<String>,
    closed: bool,
}

impl Recorder {
    /// Aligns a recording that starts after `samples_in` interleaved samples
    /// of the session's audio, before frame `next_seq` (module doc).
    fn align(&mut self, samples_in: u64, next_seq: u64) {
        let (ch, rate, fps) = (self.channels, self.sample_rate_hz, u64::from(FPS));
        let whole = samples_in.div_ceil(ch);
        let k0 = (whole * fps).div_ceil(rate).max(next_seq);
        let start = (k0 * rate).div_ceil(fps);
        self.skip_samples = (start * ch).saturating_sub(samples_in);
        self.info.first_seq = k0;
        self.info.audio_start_s = start as f64 / rate as f64;
    }

    fn add_bytes(&mut self, n: u64) -> Result<(), Stop> {
        if self.bytes + n > self.max_bytes {
            return Err(Stop::MaxBytes);
        }
        self.bytes += n;
        self.progress.bytes.store(self.bytes, Ordering::Relaxed);
        Ok(())
    }

    /// Writes audio (`bytes` in the stream's format, whole samples).
    fn audio_bytes(&mut self, bytes: &[u8]) -> Result<(), Stop> {
        let size = self.format.bytes();
        let skip = (self.skip_samples as usize).min(bytes.len() / size);
        self.skip_samples -= skip as u64;
        let bytes = &bytes[skip * size..];
        self.add_bytes(bytes.len() as u64)?;
        let Some(wav) = self.wav.as_mut() else {
            return Ok(());
        };
        let written = match self.format {
            SampleFormat::S16le => bytes
                .chunks_exact(2)
                .try_for_each(|b| wav.write_sample(i16::from_le_bytes([b[0], b[1]]))),
            SampleFormat::F32le => bytes
                .chunks_exact(4)
                .try_for_each(|b| wav.write_sample(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
        };
        self.wav_samples += (bytes.len() / size) as u64;
        written.map_err(|e| self.write_failed(&e))
    }

    /// Writes `f32` audio (an in-process session's).
    fn audio_f32(&mut self, pcm: &[f32]) -> Result<(), Stop> {
        let skip = (self.skip_samples as usize).min(pcm.len());
        self.skip_samples -= skip as u64;
        let pcm = &pcm[skip..];
        self.add_bytes(4 * pcm.len() as u64)?;
        let Some(wav) = self.wav.as_mut() else {
            return Ok(());
        };
        let written = pcm.iter().try_for_each(|&s| wav.write_sample(s));
        self.wav_samples += pcm.len() as u64;
        written.map_err(|e| self.write_failed(&e))
    }

    /// Adds frame `f` (on the recording's skeleton) and its JSON `text`.
    fn frame(&mut self, f: &Frame, text: &str) -> Result<(), Stop> {
        if f.seq < self.info.first_seq {
            return Ok(());
        }
        for (bone, j) in f.bones.iter().zip(&self.bone_joints) {
            if let Some(j) = *j {
                self.rotations[j] = bone.rotation();
            }
        }
        let before = self.bvh_lines.len();
        let skeleton = &self.skeleton;
        self.motion.write_line(
            skeleton,
            &self.rotations,
            |j| skeleton.joints()[j].offset,
            &mut self.bvh_lines,
        );
        let added = (self.bvh_lines.len() - before + text.len() + 1) as u64;
        if let Err(stop) = self.add_bytes(added) {
            self.bvh_lines.truncate(before);
            return Err(stop);
        }
        self.jsonl_lines.push_str(text);
        self.jsonl_lines.push('\n');
        self.frames_buffered += 1;
        if self.frames_buffered >= FLUSH_EVERY_FRAMES {
            self.flush().map_err(|e| self.write_failed(&e))?;
        }
        Ok(())
    }

    /// Keeps the write error for `close` to log, and stops.
    fn write_failed(&mut self, e: &dyn std::fmt::Display) -> Stop {
        self.failure.get_or_insert_with(|| e.to_string());
        Stop::WriteError
    }

    /// Writes the buffered lines and updates the headers and the info.
    fn flush(&mut self) -> Result<(), RecordError> {
        let bvh_path = &self.info.files.bvh;
        self.bvh
            .write_all(self.bvh_lines.as_bytes())
            .map_err(io_error(bvh_path))?;
        self.bvh_lines.clear();
        self.info.frames += self.frames_buffered;
        self.frames_buffered = 0;
        let count = format!("{:<width$}", self.info.frames, width = FRAMES_FIELD_WIDTH);
        self.bvh
            .seek(SeekFrom::Start(self.frames_field_at))
            .and_then(|_| self.bvh.write_all(count.as_bytes()))
            .and_then(|()| self.bvh.seek(SeekFrom::End(0)))
            .map_err(io_error(bvh_path))?;
        self.jsonl
            .write_all(self.jsonl_lines.as_bytes())
            .map_err(io_error(&self.info.files.jsonl))?;
        self.jsonl_lines.clear();
        // hound's `flush` mid-frame would fail having moved the file
        // position: the sizes wait for the next flush then.
        if self.wav_samples.is_multiple_of(self.channels) {
            if let Some(wav) = self.wav.as_mut() {
                wav.flush().map_err(|source| RecordError::Wav {
                    path: self.info.files.wav.clone(),
                    source,
                })?;
            }
        }
        self.progress
            .frames
            .store(self.info.frames, Ordering::Relaxed);
        self.info.bytes = self.bytes;
        self.write_info()
    }

    /// Writes `NAME.json` (through a rename: never half written).
    fn write_info(&self) -> Result<(), RecordError> {
        let dir = self.info.files.bvh.parent().unwrap_or(Path::new("."));
        let path = dir.join(format!("{}.json", self.info.name));
        let tmp = dir.join(format!("{}.json.tmp", self.info.name));
        std::fs::write(&tmp, to_json(&self.info))
            .and_then(|()| std::fs::rename(&tmp, &path))
            .map_err(io_error(&path))
    }

    /// Finishes the files: the last lines, the sizes, the info.
    fn close(&mut self, reason: &str) {
        if self.closed {
            return;
        }
        self.closed = true;
        let flushed = self.flush();
        let mut problem = self.failure.take().or(flushed.err().map(|e| e.to_string()));
        if let Some(mut wav) = self.wav.take() {
            // A last frame of channels the client never completed.
            while !self.wav_samples.is_multiple_of(self.channels) {
                let padded = match self.format {
                    SampleFormat::S16le => wav.write_sample(0i16),
                    SampleFormat::F32le => wav.write_sample(0.0f32),
                };
                if padded.is_err() {
                    break;
                }
                self.wav_samples += 1;
            }
            if let Err(e) = wav.finalize() {
                problem.get_or_insert_with(|| e.to_string());
            }
        }
        self.info.bytes = self.bytes;
        self.info.finished = Some(utc_rfc3339(SystemTime::now()));
        self.info.stopped = Some(reason.to_string());
        self.info.live = false;
        if let Err(e) = self.write_info() {
            problem.get_or_insert_with(|| e.to_string());
        }
        lock(&self.recordings.live).remove(&self.info.name);
        match problem {
            Some(p) => {
                tracing::warn!(recording = %self.info.name, reason, "recording stopped: cannot write: {p}")
            }
            None => tracing::info!(
                recording = %self.info.name,
                frames = self.info.frames,
                bytes = self.bytes,
                reason,
                "recording finished"
            ),
        }
    }

    fn message(&self, state: &'static str, reason: Option<&str>) -> String {
        to_json(&RecordMessage {
            r#type: "record",
            state,
            name: &self.info.name,
            reason,
            frames: self.info.frames + self.frames_buffered,
            bytes: self.bytes,
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.close("dropped");
    }
}

/// The engine's side: its slot, the running recorder, and how much audio
/// it has run (to align a recording that starts mid-session).
#[derive(Default)]
pub(crate) struct Recording {
    slot: Option<Arc<RecordSlot>>,
    active: Option<Recorder>,
    /// Interleaved samples the engine has been given.
    samples_in: u64,
}

impl Recording {
    /// Listens to `slot` for record requests.
    pub fn attach(&mut self, slot: Arc<RecordSlot>) {
        self.slot = Some(slot);
    }

    /// Takes a recorder the slot offers; `notice` gets `record` messages.
    fn poll(&mut self, next_seq: u64, notice: &mut impl FnMut(String)) {
        let Some(mut r) = self.slot.as_ref().and_then(|s| s.take()) else {
            return;
        };
        r.align(self.samples_in, next_seq);
        if let Err(e) = r.write_info() {
            tracing::warn!(recording = %r.info.name, "{e}");
        }
        notice(r.message("started", None));
        self.active = Some(r);
    }

    fn stopped(&mut self, reason: &str, notice: &mut impl FnMut(String)) {
        if let Some(mut r) = self.active.take() {
            r.close(reason);
            notice(r.message("stopped", Some(reason)));
        }
        if let Some(s) = &self.slot {
            s.release();
        }
    }

    fn check(&mut self, written: Result<(), Stop>, notice: &mut impl FnMut(String)) {
        if let Err(stop) = written {
            self.stopped(stop.as_str(), notice);
        }
    }

    /// Audio in the stream's format, before the engine runs it.
    pub fn audio_bytes(
        &mut self,
        bytes: &[u8],
        format: SampleFormat,
        next_seq: u64,
        notice: &mut impl FnMut(String),
    ) {
        self.poll(next_seq, notice);
        self.samples_in += (bytes.len() / format.bytes()) as u64;
        if let Some(r) = self.active.as_mut() {
            let written = r.audio_bytes(bytes);
            self.check(written, notice);
        }
    }

    /// `f32` audio, before the engine runs it.
    pub fn audio_f32(&mut self, pcm: &[f32], next_seq: u64, notice: &mut impl FnMut(String)) {
        self.poll(next_seq, notice);
        self.samples_in += pcm.len() as u64;
        if let Some(r) = self.active.as_mut() {
            let written = r.audio_f32(pcm);
            self.check(written, notice);
        }
    }

    /// A frame as sent: on the session's skeleton, and its JSON.
    pub fn frame(&mut self, f: &Frame, text: &str, notice: &mut impl FnMut(String)) {
        if let Some(r) = self.active.as_mut() {
            let written = r.frame(f, text);
            self.check(written, notice);
        }
    }

    /// The session's end: the files are finished.
    pub fn finish(&mut self, next_seq: u64, notice: &mut impl FnMut(String)) {
        self.poll(next_seq, notice);
        if self.active.is_some() {
            self.stopped("end", notice);
        }
    }
}

/// Days since 1970-01-01 as (year, month, day) (H. Hinnant's algorithm).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = (if mp < 10 { mp + 3 } else { mp - 9 }) as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// UTC date and time of `t`, to the second.
fn utc_parts(t: SystemTime) -> (i64, u32, u32, u64, u64, u64) {
    let secs = t
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (y, m, d) = civil_from_days((secs / 86_400) as i64);
    let s = secs % 86_400;
    (y, m, d, s / 3600, s / 60 % 60, s % 60)
}

/// `2026-12-22T05:13:31Z`.
fn utc_rfc3339(t: SystemTime) -> String {
    let (y, mo, d, h, mi, s) = utc_parts(t);
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z")
}

/// `20261222T051331Z`, for file names.
fn utc_compact(t: SystemTime) -> String {
    let (y, mo, d, h, mi, s) = utc_parts(t);
    format!("{y:04}{mo:02}{d:02}T{h:02}{mi:02}{s:02}Z")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn utc_times_are_the_calendar_s() {
        let t = SystemTime::UNIX_EPOCH + Duration::from_secs(1_798_521_211);
        assert_eq!(utc_rfc3339(t), "2026-12-29T05:13:31Z");
        assert_eq!(utc_compact(SystemTime::UNIX_EPOCH), "19700101T000000Z");
        let leap = SystemTime::UNIX_EPOCH + Duration::from_secs(951_782_400);
        assert_eq!(utc_rfc3339(leap), "2000-02-29T00:00:00Z");
    }
}
