//! WAV files through hound: 8/16/24/32-bit integer PCM and 32-bit float, any
//! channel count, 8–192 kHz, streamed block by block into [`AudioInput`] — the
//! same path the server's PCM takes.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use super::{AudioError, AudioInput, ANALYSIS_RATE_HZ};

/// Samples read from the file per block.
const BLOCK_SAMPLES: usize = 8192;

/// What can go wrong with a WAV file; every message names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WavError {
    #[error("{path}: cannot open: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a WAV file ({reason})")]
    NotWav { path: PathBuf, reason: String },
    #[error("{path}: unsupported encoding: {what}")]
    Unsupported { path: PathBuf, what: String },
    #[error(
        "{path}: truncated: the header promises {expected} samples, the file ends after {read}"
    )]
    Truncated {
        path: PathBuf,
        expected: u64,
        read: u64,
    },
    #[error("{path}: no audio samples")]
    Empty { path: PathBuf },
    #[error("{path}: {source}")]
    Audio { path: PathBuf, source: AudioError },
}

/// An open WAV file, read in blocks.
pub struct WavSource {
    path: PathBuf,
    reader: hound::WavReader<Box<dyn Read + Send>>,
    /// Sample frames: the header's count, at most what the file's size can
    /// hold (so that a lying header cannot size a reservation).
    frames: u64,
    spec: hound::WavSpec,
    block: Vec<f32>,
}

impl WavSource {
    /// Opens `path` and checks its format (not its samples: see
    /// [`WavSource::stream_into`]).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, WavError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|source| WavError::Open {
            path: path.clone(),
            source,
        })?;
        // A header may promise more than the file holds (a streamed WAV's
        // placeholder length, or a damaged one).
        let file_bytes = file.metadata().map_or(u64::MAX, |m| m.len());
        Self::from_reader(path, BufReader::new(file), file_bytes)
    }

    /// Reads a WAV file held in memory; `name` only names it in errors.
    /// Checks as [`WavSource::open`] does.
    pub fn from_bytes(name: impl Into<PathBuf>, bytes: Vec<u8>) -> Result<Self, WavError> {
        let len = bytes.len() as u64;
        Self::from_reader(name.into(), std::io::Cursor::new(bytes), len)
    }

    /// `total_bytes`: the size of the whole file, which bounds the samples
    /// it can hold whatever its header says.
    fn from_reader(
        path: PathBuf,
        reader: impl Read + Send + 'static,
        total_bytes: u64,
    ) -> Result<Self, WavError> {
        let boxed: Box<dyn Read + Send> = Box::new(reader);
        let reader = hound::WavReader::new(boxed).map_err(|e| match e {
            hound::Error::Unsupported => WavError::Unsupported {
                path: path.clone(),
                what: "only 8/16/24/32-bit integer PCM and 32-bit float are read".into(),
            },
            // hound reports a float WAV of other than 32 bits as a format error.
            hound::Error::FormatError(reason) if reason.starts_with("bits per sample is not") => {
                WavError::Unsupported {
                    path: path.clone(),
                    what: format!("{reason} (only 8/16/24/32-bit PCM and 32-bit float are read)"),
                }
            }
            hound::Error::FormatError(reason) => WavError::NotWav {
                path: path.clone(),
                reason: reason.to_string(),
            },
            hound::Error::IoError(e) => WavError::NotWav {
                path: path.clone(),
                reason: format!("header unreadable: {e}"),
            },
            other => WavError::NotWav {
                path: path.clone(),
                reason: other.to_string(),
            },
        })?;
        let spec = reader.spec();
        let ok = match spec.sample_format {
            hound::SampleFormat::Int => matches!(spec.bits_per_sample, 8 | 16 | 24 | 32),
            hound::SampleFormat::Float => spec.bits_per_sample == 32,
        };
        if !ok {
            return Err(WavError::Unsupported {
                path,
                what: format!("{}-bit {:?}", spec.bits_per_sample, spec.sample_format),
            });
        }
        if reader.len() == 0 {
            return Err(WavError::Empty { path });
        }
        let frame_bytes = u64::from(spec.bits_per_sample / 8) * u64::from(spec.channels.max(1));
        let held_frames = total_bytes / frame_bytes;
        Ok(WavSource {
            path,
            frames: u64::from(reader.duration()).min(held_frames),
            reader,
            spec,
            block: Vec::with_capacity(BLOCK_SAMPLES),
        })
    }

    pub fn sample_rate_hz(&self) -> u32 {
        self.spec.sample_rate
    }

    pub fn channels(&self) -> u16 {
        self.spec.channels
    }

    /// Duration in seconds: the header's, or, if the header promises more
    /// than the file's size can hold, that much (reading it then ends in
    /// [`WavError::Truncated`]).
    pub fn duration_s(&self) -> f64 {
        self.frames as f64 / self.spec.sample_rate as f64
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// An [`AudioInput`] for this file's rate and channels.
    pub fn audio_input(&self) -> Result<AudioInput, WavError> {
        AudioInput::new(self.spec.sample_rate, self.spec.channels).map_err(|source| {
            WavError::Audio {
                path: self.path.clone(),
                source,
            }
        })
    }

    /// Reads every sample through `input` (which it finishes), handing the
    /// 16 kHz mono output to `emit`.
    pub fn stream_into(
        &mut self,
        input: &mut AudioInput,
        emit: &mut impl FnMut(&[f32]),
    ) -> Result<(), WavError> {
        let path = self.path.clone();
        let audio_err = |source| WavError::Audio {
            path: path.clone(),
            source,
        };
        let mut failure = None;
        self.stream_pcm(&mut |block| {
            if failure.is_none() {
                failure = input.process_f32(block, emit).err();
            }
        })?;
        if let Some(e) = failure {
            return Err(audio_err(e));
        }
        input.finish(emit).map_err(audio_err)
    }

    /// Every sample, as mono 16 kHz.
    pub fn analysis_samples(mut self) -> Result<Vec<f32>, WavError> {
        let mut input = self.audio_input()?;
        let n = (self.duration_s() * ANALYSIS_RATE_HZ as f64).ceil() as usize;
        let mut out = Vec::with_capacity(n);
        self.stream_into(&mut input, &mut |s| out.extend_from_slice(s))?;
        Ok(out)
    }

    /// Hands the file's interleaved samples, as `f32` in [-1, 1], to `emit`
    /// block by block (for a caller with its own [`AudioInput`]).
    pub fn stream_pcm(&mut self, emit: &mut impl FnMut(&[f32])) -> Result<(), WavError> {
        let expected = self.reader.len() as u64;
        let mut read = 0u64;
        loop {
            self.block.clear();
            self.fill_block(&mut read, expected)?;
            if self.block.is_empty() {
                break;
            }
            emit(&self.block);
        }
        if read == 0 {
            return Err(WavError::Empty {
                path: self.path.clone(),
            });
        }
        Ok(())
    }

    fn fill_block(&mut self, read: &mut u64, expected: u64) -> Result<(), WavError> {
        let truncated = |read| WavError::Truncated {
            path: self.path.clone(),
            expected,
            read,
        };
        match self.spec.sample_format {
            hound::SampleFormat::Float => {
                for s in self.reader.samples::<f32>().take(BLOCK_SAMPLES) {
                    self.block.push(s.map_err(|_| truncated(*read))?);
                    *read += 1;
                }
            }
            hound::SampleFormat::Int => {
                let scale = 1.0 / (1u64 << (self.spec.bits_per_sample - 1)) as f32;
                for s in self.reader.samples::<i32>().take(BLOCK_SAMPLES) {
                    self.block
                        .push(s.map_err(|_| truncated(*read))? as f32 * scale);
                    *read += 1;
                }
            }
        }
        Ok(())
    }
}

/// Reads a whole WAV file as mono 16 kHz samples.
pub fn read_analysis(path: impl AsRef<Path>) -> Result<Vec<f32>, WavError> {
    WavSource::open(path)?.analysis_samples()
}

/// Writes mono `f32` samples as a 16-bit PCM WAV (tests, examples, tools).
pub fn write_mono_i16(
    path: impl AsRef<Path>,
    rate_hz: u32,
    samples: &[f32],
) -> Result<(), hound::Error> {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: rate_hz,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec)?;
    for &s in samples {
        w.write_sample((s.clamp(-1.0, 1.0) * 32767.0).round() as i16)?;
    }
    w.finalize()
}
