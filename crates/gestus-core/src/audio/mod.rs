//! Audio input: PCM of any rate and channel count in, mono 16 kHz `f32` out.
//!
//! Not from the paper: this is the plumbing in front of §4.1's prosody
//! analysis. [`AudioInput`] is the one streaming entry point; the WAV reader
//! ([`wav`]), the server's WebSocket PCM and the microphone all feed it, so
//! every source goes through the same mixing and resampling.
//!
//! - Mixing: the mean of the channels (so a mono file copied to both channels
//!   of a stereo file analyses the same).
//! - Resampling: rubato's synchronous FFT resampler, fixed ratio, fed in fixed
//!   chunks that `AudioInput` assembles itself — so the output is bit-identical
//!   whatever sizes the caller's chunks have. Its start-up delay is trimmed, so
//!   output sample `n` is the input at time `n / 16 kHz`; the price is that
//!   output leaves in bursts of one resampler chunk (see
//!   [`AudioInput::buffering_samples`]). At 16 kHz input there is no resampler.
//!
//! Delay in frames: 0 (audio time is preserved); processing latency is one
//! resampler chunk.

#[cfg(feature = "mic")]
pub mod mic;
pub mod wav;

use audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Resampler};

/// The analysis rate of every later stage.
pub const ANALYSIS_RATE_HZ: u32 = 16_000;
/// Lowest input rate accepted.
pub const MIN_RATE_HZ: u32 = 8_000;
/// Highest input rate accepted.
pub const MAX_RATE_HZ: u32 = 192_000;
/// Most channels accepted in one stream.
pub const MAX_CHANNELS: u16 = 64;
/// Largest magnitude of an `f32` sample accepted (60 dB over full scale):
/// audio is nominally in [-1, 1], and far larger values overflow the
/// resampler's FFT (a panic inside rubato, found by fuzzing).
pub const MAX_SAMPLE_ABS: f32 = 1000.0;
/// Resampler chunk, seconds of input: the stage's buffering latency (a hint;
/// rubato rounds it up to a whole period of the rate ratio, e.g. 40 ms at
/// 11.025 and 22.05 kHz).
const RESAMPLER_CHUNK_S: f64 = 0.01;
/// Chunk of the pass-through path at 16 kHz.
const PASS_THROUGH_CHUNK_FRAMES: usize = 160;

/// Errors of the audio stage. Each says whether the stream can go on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AudioError {
    /// The sample rate is outside 8–192 kHz.
    #[error("unsupported sample rate {0} Hz (supported: 8000 to 192000 Hz)")]
    UnsupportedRate(u32),
    /// Zero channels, or more than [`MAX_CHANNELS`].
    #[error("unsupported channel count {0} (supported: 1 to 64)")]
    UnsupportedChannels(u16),
    /// A sample is NaN or infinite. The chunk holding it was rejected whole;
    /// the stream is unchanged and may go on.
    #[error("sample {index} is not a finite number ({value})")]
    NonFinite { index: u64, value: f32 },
    /// A sample's magnitude is over [`MAX_SAMPLE_ABS`]; as for `NonFinite`,
    /// the chunk was rejected whole and the stream may go on.
    #[error("sample {index} is {value}, beyond ±1000 (audio is nominally in [-1, 1])")]
    OutOfRange { index: u64, value: f32 },
    /// The resampler failed (an internal error; the stream cannot go on).
    #[error("resampler: {0}")]
    Resampler(#[source] Box<dyn std::error::Error + Send + Sync>),
}

impl AudioError {
    /// Whether the stream is still usable after this error.
    pub fn is_recoverable(&self) -> bool {
        matches!(
            self,
            AudioError::NonFinite { .. } | AudioError::OutOfRange { .. }
        )
    }
}

/// The streaming input stage: interleaved PCM chunks of any size in, mono
/// 16 kHz out, through a callback that borrows the stage's own buffer.
pub struct AudioInput {
    channels: usize,
    /// A frame split across chunks: its first channels so far.
    partial_frame: Vec<f32>,
    /// Mono samples (input rate) waiting for a full resampler chunk.
    chunk: Vec<f32>,
    chunk_fill: usize,
    resampler: Option<Fft<f32>>,
    resampled: Vec<f32>,
    /// Output samples still to drop: the resampler's start-up delay.
    delay_left: usize,
    input_rate_hz: u32,
    mono_in: u64,
    mono_out: u64,
    samples_seen: u64,
}

impl AudioInput {
    /// A stage for `channels` interleaved channels at `sample_rate_hz`.
    pub fn new(sample_rate_hz: u32, channels: u16) -> Result<Self, AudioError> {
        if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&sample_rate_hz) {
            return Err(AudioError::UnsupportedRate(sample_rate_hz));
        }
        if channels == 0 || channels > MAX_CHANNELS {
            return Err(AudioError::UnsupportedChannels(channels));
        }
        let (resampler, chunk_len, out_len, delay) = if sample_rate_hz == ANALYSIS_RATE_HZ {
            (
                None,
                PASS_THROUGH_CHUNK_FRAMES,
                PASS_THROUGH_CHUNK_FRAMES,
                0,
            )
        } else {
            let r = Fft::<f32>::new(
                sample_rate_hz as usize,
                ANALYSIS_RATE_HZ as usize,
                (sample_rate_hz as f64 * RESAMPLER_CHUNK_S).ceil() as usize,
                1,
                FixedSync::Both,
            )
            .map_err(|e| AudioError::Resampler(e.into()))?;
            let (i, o, d) = (
                r.input_frames_next(),
                r.output_frames_max(),
                r.output_delay(),
            );
            (Some(r), i, o, d)
        };
        Ok(AudioInput {
            channels: channels as usize,
            partial_frame: Vec::with_capacity(channels as usize),
            chunk: vec![0.0; chunk_len],
            chunk_fill: 0,
            resampler,
            resampled: vec![0.0; out_len],
            delay_left: delay,
            input_rate_hz: sample_rate_hz,
            mono_in: 0,
            mono_out: 0,
            samples_seen: 0,
        })
    }

    /// Input samples (mono, input rate) that may wait inside the stage before
    /// they come out: one resampler chunk.
    pub fn buffering_samples(&self) -> usize {
        self.chunk.len()
    }

    /// The input sample rate.
    pub fn input_rate_hz(&self) -> u32 {
        self.input_rate_hz
    }

    /// Feeds interleaved `f32` samples (nominally in [-1, 1]); `emit` receives
    /// the 16 kHz mono output as it becomes available. A chunk with a NaN,
    /// infinite or out-of-range ([`MAX_SAMPLE_ABS`]) sample is rejected
    /// before anything of it is used.
    pub fn process_f32(
        &mut self,
        interleaved: &[f32],
        emit: &mut impl FnMut(&[f32]),
    ) -> Result<(), AudioError> {
        if let Some(i) = interleaved
            .iter()
            .position(|s| s.is_nan() || s.abs() > MAX_SAMPLE_ABS)
        {
            let (index, value) = (self.samples_seen + i as u64, interleaved[i]);
            return Err(if value.is_finite() {
                AudioError::OutOfRange { index, value }
            } else {
                AudioError::NonFinite { index, value }
            });
        }
        self.push_interleaved(interleaved, |s| s, emit)
    }

    /// Feeds interleaved signed 16-bit samples.
    pub fn process_i16(
        &mut self,
        interleaved: &[i16],
        emit: &mut impl FnMut(&[f32]),
    ) -> Result<(), AudioError> {
        self.push_interleaved(interleaved, |s| f32::from(s) / 32768.0, emit)
    }

    /// Interleaved samples of any type, each made `f32` by `to_f32`: mono a
    /// run at a time, more channels a frame at a time through their mean.
    fn push_interleaved<T: Copy>(
        &mut self,
        interleaved: &[T],
        to_f32: impl Fn(T) -> f32,
        emit: &mut impl FnMut(&[f32]),
    ) -> Result<(), AudioError> {
        self.samples_seen += interleaved.len() as u64;
        if self.channels == 1 {
            return self.push_mono_run(interleaved, to_f32, emit);
        }
        for &s in interleaved {
            self.push_sample(to_f32(s), emit)?;
        }
        Ok(())
    }

    /// Mono samples into the resampler chunk, one copy per chunk rather than
    /// a call per sample (the per-sample path was a few per cent of a
    /// server's CPU); each full chunk is run.
    fn push_mono_run<T: Copy>(
        &mut self,
        samples: &[T],
        to_f32: impl Fn(T) -> f32,
        emit: &mut impl FnMut(&[f32]),
    ) -> Result<(), AudioError> {
        let mut rest = samples;
        while !rest.is_empty() {
            let n = (self.chunk.len() - self.chunk_fill).min(rest.len());
            let (run, tail) = rest.split_at(n);
            for (c, &s) in self.chunk[self.chunk_fill..].iter_mut().zip(run) {
                *c = to_f32(s);
            }
            self.chunk_fill += n;
            self.mono_in += n as u64;
            rest = tail;
            if self.chunk_fill == self.chunk.len() {
                self.run_chunk(self.expected_output(), emit)?;
            }
        }
        Ok(())
    }

    fn push_sample(&mut self, s: f32, emit: &mut impl FnMut(&[f32])) -> Result<(), AudioError> {
        self.partial_frame.push(s);
        if self.partial_frame.len() == self.channels {
            let mono = self.partial_frame.iter().sum::<f32>() / self.channels as f32;
            self.partial_frame.clear();
            self.push_mono_run(&[mono], |s| s, emit)?;
        }
        Ok(())
    }

    /// Resamples the assembled chunk; emits at most up to `limit` output
    /// samples in all (the rest is the zero padding of `finish`).
    fn run_chunk(&mut self, limit: u64, emit: &mut impl FnMut(&[f32])) -> Result<(), AudioError> {
        let n = self.chunk_fill;
        self.chunk_fill = 0;
        let Some(r) = self.resampler.as_mut() else {
            self.mono_out += n as u64;
            if n > 0 {
                emit(&self.chunk[..n]);
            }
            return Ok(());
        };
        let input = InterleavedSlice::new(&self.chunk[..], 1, self.chunk.len())
            .map_err(|e| AudioError::Resampler(e.into()))?;
        let cap = self.resampled.len();
        let mut output = InterleavedSlice::new_mut(&mut self.resampled[..], 1, cap)
            .map_err(|e| AudioError::Resampler(e.into()))?;
        let (_, written) = r
            .process_into_buffer(&input, &mut output, None)
            .map_err(|e| AudioError::Resampler(e.into()))?;
        let skip = self.delay_left.min(written);
        self.delay_left -= skip;
        let out = &self.resampled[skip..written];
        let room = limit.saturating_sub(self.mono_out) as usize;
        let out = &out[..out.len().min(room)];
        self.mono_out += out.len() as u64;
        if !out.is_empty() {
            emit(out);
        }
        Ok(())
    }

    /// Output samples the input so far corresponds to.
    fn expected_output(&self) -> u64 {
        (self.mono_in * ANALYSIS_RATE_HZ as u64).div_ceil(self.input_rate_hz as u64)
    }

    /// Ends the stream: pushes out everything still buffered (a partial frame
    /// of channels is dropped). Total output is `ceil(n · 16000 / rate)`
    /// samples for `n` input frames.
    pub fn finish(&mut self, emit: &mut impl FnMut(&[f32])) -> Result<(), AudioError> {
        self.partial_frame.clear();
        let target = self.expected_output();
        if self.resampler.is_none() {
            return self.run_chunk(target, emit);
        }
        // Zero chunks flush the resampler's delay line.
        while self.mono_out < target {
            let fill = self.chunk_fill;
            self.chunk[fill..].fill(0.0);
            self.chunk_fill = self.chunk.len();
            self.run_chunk(target, emit)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(rate: u32, channels: u16, x: &[f32], chunk: usize) -> Vec<f32> {
        let mut a = AudioInput::new(rate, channels).unwrap();
        let mut out = Vec::new();
        for c in x.chunks(chunk) {
            a.process_f32(c, &mut |s| out.extend_from_slice(s)).unwrap();
        }
        a.finish(&mut |s| out.extend_from_slice(s)).unwrap();
        out
    }

    #[test]
    fn output_length_is_the_input_duration_at_16k() {
        for &(rate, n) in &[
            (16_000u32, 16_001usize),
            (44_100, 44_100),
            (48_000, 4_801),
            (8_000, 999),
        ] {
            let x = vec![0.1f32; n];
            let out = collect(rate, 1, &x, 333);
            let want = (n as u64 * 16_000).div_ceil(rate as u64) as usize;
            assert_eq!(out.len(), want, "rate {rate}");
        }
    }

    #[test]
    fn resampled_sine_keeps_its_phase() {
        // 200 Hz at 44.1 kHz; after resampling, sample n must be sin(2π·200·n/16k).
        let rate = 44_100;
        let x: Vec<f32> = (0..rate)
            .map(|i| (2.0 * std::f32::consts::PI * 200.0 * i as f32 / rate as f32).sin() * 0.5)
            .collect();
        let out = collect(rate, 1, &x, 1000);
        let err = out[2000..14000]
            .iter()
            .enumerate()
            .map(|(i, y)| {
                let n = (i + 2000) as f32;
                (y - 0.5 * (2.0 * std::f32::consts::PI * 200.0 * n / 16_000.0).sin()).abs()
            })
            .fold(0.0f32, f32::max);
        assert!(err < 0.01, "max error {err}");
    }

    #[test]
    fn mono_output_is_the_same_whatever_the_chunk_sizes() {
        for rate in [16_000u32, 44_100] {
            let x: Vec<f32> = (0..rate as usize / 2)
                .map(|i| ((i * 7919) % 2003) as f32 / 2003.0 - 0.5)
                .collect();
            let whole = collect(rate, 1, &x, x.len());
            assert_eq!(
                whole.len(),
                (x.len() as u64 * 16_000).div_ceil(rate as u64) as usize
            );
            for chunk in [1, 7, 160, 441, 1000] {
                assert_eq!(
                    collect(rate, 1, &x, chunk),
                    whole,
                    "rate {rate}, chunk {chunk}"
                );
            }
            // The same samples as i16 through `process_i16`.
            let ints: Vec<i16> = x.iter().map(|&v| (v * 32768.0) as i16).collect();
            let as_f32: Vec<f32> = ints.iter().map(|&v| f32::from(v) / 32768.0).collect();
            let mut a = AudioInput::new(rate, 1).unwrap();
            let mut out = Vec::new();
            for c in ints.chunks(333) {
                a.process_i16(c, &mut |s| out.extend_from_slice(s)).unwrap();
            }
            a.finish(&mut |s| out.extend_from_slice(s)).unwrap();
            assert_eq!(out, collect(rate, 1, &as_f32, 97), "rate {rate}, i16");
        }
    }

    #[test]
    fn stereo_is_mixed_to_mono_across_chunk_splits() {
        let x: Vec<f32> = (0..2000).flat_map(|i| [i as f32 / 4000.0, 0.0]).collect();
        let a = collect(16_000, 2, &x, 3);
        assert_eq!(a.len(), 2000);
        assert!((a[1000] - 1000.0 / 8000.0).abs() < 1e-6);
    }

    #[test]
    fn nan_chunk_is_rejected_and_nothing_else_is_lost() {
        let mut a = AudioInput::new(16_000, 1).unwrap();
        let mut out = Vec::new();
        a.process_f32(&[0.5; 100], &mut |s| out.extend_from_slice(s))
            .unwrap();
        let e = a
            .process_f32(&[0.1, f32::NAN], &mut |s| out.extend_from_slice(s))
            .unwrap_err();
        assert!(e.is_recoverable());
        assert!(matches!(e, AudioError::NonFinite { index: 101, .. }));
        a.process_f32(&[0.5; 100], &mut |s| out.extend_from_slice(s))
            .unwrap();
        a.finish(&mut |s| out.extend_from_slice(s)).unwrap();
        assert_eq!(out, vec![0.5; 200]);
    }

    #[test]
    fn bad_rates_and_channel_counts_are_refused() {
        assert!(matches!(
            AudioInput::new(7_999, 1),
            Err(AudioError::UnsupportedRate(7_999))
        ));
        assert!(matches!(
            AudioInput::new(192_001, 1),
            Err(AudioError::UnsupportedRate(_))
        ));
        assert!(matches!(
            AudioInput::new(16_000, 0),
            Err(AudioError::UnsupportedChannels(0))
        ));
        assert!(AudioInput::new(192_000, 64).is_ok());
    }
}
