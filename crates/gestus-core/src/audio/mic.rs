//! Microphone capture (cargo feature `mic`): a cpal input stream whose audio
//! callback only copies samples into a lock-free SPSC ring (ringbuf), and a
//! consumer thread that drains the ring into a sink (the server's local
//! session, which runs the same [`AudioInput`](super::AudioInput) mixing and
//! resampling as every other source).
//!
//! Not from the paper: this is the live audio source of the pipeline of `docs/design.md`.
//! Nothing here is written by hand that cpal or ringbuf does; what is ours is
//! the real-time discipline and the configuration choice:
//!
//! - The callback allocates nothing, takes no lock and logs nothing: it
//!   converts each sample to `f32` (cpal's `FromSample`) straight into the
//!   ring's free space, whole interleaved frames only (so a full ring never
//!   shifts the channels), and counts what did not fit in an atomic
//!   (overrun). Stream errors are counted the same way. The consumer thread
//!   reports both counters through `tracing` when they change.
//! - Configuration: 16 kHz (the analysis rate, so nothing is resampled) in
//!   `f32`, `i16` or `u16` with the fewest channels, if the device offers it;
//!   else the device's default configuration when its format is one of those
//!   three and its rate is 8–192 kHz; else any offered range in those formats
//!   at the rate nearest 16 kHz. The pipeline mixes channels and resamples.
//! - The ring holds [`RING_S`] of audio, so the consumer may fall that far
//!   behind (a pipeline hiccup) before samples are lost; the consumer polls
//!   every [`POLL_MS`] when the ring is empty, which bounds the latency this
//!   stage adds (plus the device's period).
//!
//! Delay in frames: 0 (audio time is preserved; the stage adds the device
//! period plus at most [`POLL_MS`] of latency).

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{
    FromSample, SampleFormat, SizedSample, StreamConfig, SupportedStreamConfig,
    SupportedStreamConfigRange,
};
use ringbuf::traits::{Consumer, Observer, Producer, Split};
use ringbuf::HeapRb;

use super::{ANALYSIS_RATE_HZ, MAX_RATE_HZ, MIN_RATE_HZ};

/// Seconds of audio the ring holds.
pub const RING_S: f64 = 2.0;
/// How long the consumer sleeps when the ring is empty, milliseconds.
pub const POLL_MS: u64 = 5;
/// Largest chunk handed to the sink, seconds of audio.
const CHUNK_S: f64 = 0.02;

/// Errors opening or running the microphone. Each message is one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MicError {
    /// The audio host has no default input device.
    #[error("no input device (available input devices: {available})")]
    NoDevice { available: String },
    /// `--device NAME` names no input device.
    #[error("no input device named '{name}' (available input devices: {available})")]
    UnknownDevice { name: String, available: String },
    /// The device exists but cannot be queried or opened.
    #[error("input device '{device}': {problem} (available input devices: {available})")]
    Device {
        device: String,
        problem: String,
        available: String,
    },
    /// The device offers no `f32`/`i16`/`u16` configuration at 8–192 kHz.
    #[error("input device '{device}' offers no usable configuration (needs f32, i16 or u16 samples at 8000 to 192000 Hz; it offers {offered})")]
    NoUsableConfig { device: String, offered: String },
}

/// An input device with its chosen configuration, not yet capturing.
pub struct Microphone {
    device: cpal::Device,
    name: String,
    config: StreamConfig,
    format: SampleFormat,
}

impl std::fmt::Debug for Microphone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Microphone")
            .field("name", &self.name)
            .field("sample_rate_hz", &self.config.sample_rate)
            .field("channels", &self.config.channels)
            .field("format", &self.format)
            .finish()
    }
}

impl Microphone {
    /// The default input device, or the input device whose ALSA name (e.g.
    /// `hw:CARD=0,DEV=0`, `default`), cpal id (`alsa:…`) or description is
    /// `name`; with its configuration chosen as the module doc says.
    pub fn open(name: Option<&str>) -> Result<Self, MicError> {
        let host = cpal::default_host();
        let available = || available_devices(&host);
        let device = match name {
            None => host
                .default_input_device()
                .ok_or_else(|| MicError::NoDevice {
                    available: available(),
                })?,
            Some(wanted) => host
                .input_devices()
                .map_err(|e| MicError::Device {
                    device: wanted.to_owned(),
                    problem: e.to_string(),
                    available: available(),
                })?
                .find(|d| device_matches(d, wanted))
                .ok_or_else(|| MicError::UnknownDevice {
                    name: wanted.to_owned(),
                    available: available(),
                })?,
        };
        let name = device_name(&device);
        let chosen = choose_config(&device, &name).map_err(|e| match e {
            Choice::Query(problem) => MicError::Device {
                device: name.clone(),
                problem,
                available: available(),
            },
            Choice::None(offered) => MicError::NoUsableConfig {
                device: name.clone(),
                offered,
            },
        })?;
        Ok(Microphone {
            device,
            name,
            config: chosen.config(),
            format: chosen.sample_format(),
        })
    }

    /// The device's name as [`Microphone::open`] accepts it.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The capture rate.
    pub fn sample_rate_hz(&self) -> u32 {
        self.config.sample_rate
    }

    /// Interleaved channels per frame.
    pub fn channels(&self) -> u16 {
        self.config.channels
    }

    /// The device's sample format (converted to `f32` in the callback).
    pub fn sample_format(&self) -> SampleFormat {
        self.format
    }

    /// Starts capturing into `sink` on a dedicated thread, until the sink
    /// says stop or the [`Capture`] is dropped.
    pub fn start<S: Sink>(self, sink: S) -> Result<Capture, MicError> {
        let channels = usize::from(self.config.channels.max(1));
        let rate = f64::from(self.config.sample_rate);
        let ring_samples = frames_of(RING_S, rate) * channels;
        let chunk_samples = frames_of(CHUNK_S, rate) * channels;
        let (producer, consumer) = HeapRb::<f32>::new(ring_samples).split();
        let counters = Arc::new(Counters::default());

        let stream = match self.format {
            SampleFormat::F32 => self.build::<f32>(producer, channels, &counters),
            SampleFormat::I16 => self.build::<i16>(producer, channels, &counters),
            SampleFormat::U16 => self.build::<u16>(producer, channels, &counters),
            other => {
                return Err(MicError::NoUsableConfig {
                    device: self.name.clone(),
                    offered: other.to_string(),
                })
            }
        }
        .map_err(|e| self.device_error(e))?;
        stream.play().map_err(|e| self.device_error(e))?;

        let stop = Arc::new(AtomicBool::new(false));
        let consumer = {
            let stop = Arc::clone(&stop);
            let counters = Arc::clone(&counters);
            let device = self.name.clone();
            std::thread::Builder::new()
                .name("gestus-mic".into())
                .spawn(move || drain(consumer, chunk_samples, sink, &stop, &counters, &device))
                .map_err(|e| self.device_error(e))?
        };
        tracing::info!(
            device = %self.name,
            sample_rate_hz = self.config.sample_rate,
            channels = self.config.channels,
            format = %self.format,
            "microphone capturing"
        );
        Ok(Capture {
            stream: Some(stream),
            stop,
            counters,
            consumer: Some(consumer),
        })
    }

    fn build<T>(
        &self,
        mut producer: ringbuf::HeapProd<f32>,
        channels: usize,
        counters: &Arc<Counters>,
    ) -> Result<cpal::Stream, cpal::Error>
    where
        T: SizedSample + Send + 'static,
        f32: FromSample<T>,
    {
        let on_data = {
            let counters = Arc::clone(counters);
            move |data: &[T], _: &cpal::InputCallbackInfo| {
                // Real-time thread: no allocation, no lock, no logging.
                let fits = producer.vacant_len().min(data.len()) / channels * channels;
                producer.push_iter(data[..fits].iter().map(|&s| s.to_sample::<f32>()));
                if fits < data.len() {
                    counters
                        .overrun_samples
                        .fetch_add((data.len() - fits) as u64, Ordering::Relaxed);
                }
            }
        };
        let on_error = {
            let counters = Arc::clone(counters);
            move |_: cpal::Error| {
                counters.stream_errors.fetch_add(1, Ordering::Relaxed);
            }
        };
        self.device
            .build_input_stream::<T, _, _>(self.config, on_data, on_error, None)
    }

    fn device_error(&self, e: impl std::fmt::Display) -> MicError {
        MicError::Device {
            device: self.name.clone(),
            problem: e.to_string(),
            available: available_devices(&cpal::default_host()),
        }
    }
}

/// Where captured audio goes (on the capture's consumer thread).
pub trait Sink: Send + 'static {
    /// Interleaved `f32` samples, whole frames, any count.
    /// [`ControlFlow::Break`] ends the capture's consumer.
    fn push(&mut self, samples: &[f32]) -> ControlFlow<()>;
    /// Called when no samples are waiting, before the consumer sleeps for
    /// [`POLL_MS`]: a sink that paces its output sends what is due.
    fn idle(&mut self) {}
    /// The capture stopped (the [`Capture`] was dropped); not called after
    /// `push` said stop.
    fn end(self);
}

/// A running capture; dropping it stops the stream and joins the consumer.
pub struct Capture {
    stream: Option<cpal::Stream>,
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    consumer: Option<JoinHandle<()>>,
}

impl Capture {
    /// Samples lost because the ring was full.
    pub fn overrun_samples(&self) -> u64 {
        self.counters.overrun_samples.load(Ordering::Relaxed)
    }

    /// Errors the stream reported (xruns, a vanished device).
    pub fn stream_errors(&self) -> u64 {
        self.counters.stream_errors.load(Ordering::Relaxed)
    }

    /// Whether the consumer has ended (its sink said stop).
    pub fn is_finished(&self) -> bool {
        self.consumer.as_ref().is_none_or(JoinHandle::is_finished)
    }
}

impl Drop for Capture {
    fn drop(&mut self) {
        // Stop the callbacks first, then let the consumer hand over the rest.
        drop(self.stream.take());
        self.stop.store(true, Ordering::Relaxed);
        if let Some(consumer) = self.consumer.take() {
            if consumer.join().is_err() {
                tracing::error!("microphone consumer thread panicked");
            }
        }
    }
}

#[derive(Default)]
struct Counters {
    overrun_samples: AtomicU64,
    stream_errors: AtomicU64,
}

/// The consumer thread: ring → sink in chunks of at most `chunk_samples`.
fn drain<S: Sink>(
    mut ring: ringbuf::HeapCons<f32>,
    chunk_samples: usize,
    mut sink: S,
    stop: &AtomicBool,
    counters: &Counters,
    device: &str,
) {
    let mut chunk = vec![0.0f32; chunk_samples];
    let (mut overruns_seen, mut errors_seen) = (0, 0);
    loop {
        let n = ring.pop_slice(&mut chunk);
        if n > 0 {
            if sink.push(&chunk[..n]).is_break() {
                return;
            }
            continue;
        }
        if stop.load(Ordering::Relaxed) {
            sink.end();
            return;
        }
        let overruns = counters.overrun_samples.load(Ordering::Relaxed);
        if overruns != overruns_seen {
            tracing::warn!(device, lost_samples = overruns, "microphone ring overrun");
            overruns_seen = overruns;
        }
        let errors = counters.stream_errors.load(Ordering::Relaxed);
        if errors != errors_seen {
            tracing::warn!(device, stream_errors = errors, "microphone stream error");
            errors_seen = errors;
        }
        sink.idle();
        std::thread::sleep(Duration::from_millis(POLL_MS));
    }
}

/// Frames in `seconds` at `rate_hz`, at least one.
fn frames_of(seconds: f64, rate_hz: f64) -> usize {
    ((seconds * rate_hz).ceil() as usize).max(1)
}

fn device_name(device: &cpal::Device) -> String {
    device
        .id()
        .map(|id| id.id().to_owned())
        .or_else(|_| device.description().map(|d| d.name().to_owned()))
        .unwrap_or_else(|_| "unknown device".to_owned())
}

fn device_matches(device: &cpal::Device, wanted: &str) -> bool {
    let by_id = device
        .id()
        .is_ok_and(|id| id.id() == wanted || id.to_string() == wanted);
    by_id || device.description().is_ok_and(|d| d.name() == wanted)
}

/// The input devices' names, comma-separated, or "none".
fn available_devices(host: &cpal::Host) -> String {
    let names: Vec<String> = host
        .input_devices()
        .map(|devices| devices.map(|d| device_name(&d)).collect())
        .unwrap_or_default();
    if names.is_empty() {
        "none".to_owned()
    } else {
        names.join(", ")
    }
}

fn usable_format(format: SampleFormat) -> bool {
    matches!(
        format,
        SampleFormat::F32 | SampleFormat::I16 | SampleFormat::U16
    )
}

fn usable_rate(rate_hz: u32) -> bool {
    (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate_hz)
}

/// Why no configuration was chosen.
enum Choice {
    /// The device could not be queried.
    Query(String),
    /// It answered, with nothing usable (what it offers, for the message).
    None(String),
}

fn choose_config(device: &cpal::Device, name: &str) -> Result<SupportedStreamConfig, Choice> {
    let ranges: Vec<_> = device
        .supported_input_configs()
        .map_err(|e| Choice::Query(e.to_string()))?
        .collect();
    let default = device
        .default_input_config()
        .inspect_err(
            |e| tracing::debug!(device = name, error = %e, "no default input configuration"),
        )
        .ok();
    choose(&ranges, default).ok_or_else(|| Choice::None(describe(&ranges)))
}

/// The configuration the module doc describes, from what a device offers.
fn choose(
    ranges: &[SupportedStreamConfigRange],
    default: Option<SupportedStreamConfig>,
) -> Option<SupportedStreamConfig> {
    let format_rank = |f: SampleFormat| match f {
        SampleFormat::F32 => 0,
        SampleFormat::I16 => 1,
        _ => 2,
    };
    let usable = || ranges.iter().filter(|r| usable_format(r.sample_format()));
    let at_analysis_rate = usable()
        .filter(|r| (r.min_sample_rate()..=r.max_sample_rate()).contains(&ANALYSIS_RATE_HZ))
        .min_by_key(|r| (r.channels(), format_rank(r.sample_format())));
    if let Some(range) = at_analysis_rate {
        return Some((*range).with_sample_rate(ANALYSIS_RATE_HZ));
    }
    if let Some(c) =
        default.filter(|c| usable_format(c.sample_format()) && usable_rate(c.sample_rate()))
    {
        return Some(c);
    }
    usable()
        .filter_map(|r| {
            let rate = ANALYSIS_RATE_HZ.clamp(r.min_sample_rate(), r.max_sample_rate());
            usable_rate(rate).then(|| (*r).with_sample_rate(rate))
        })
        .min_by_key(|c| (c.sample_rate().abs_diff(ANALYSIS_RATE_HZ), c.channels()))
}

/// What a device offers, for an error message.
fn describe(ranges: &[SupportedStreamConfigRange]) -> String {
    if ranges.is_empty() {
        return "nothing".to_owned();
    }
    let offered: Vec<String> = ranges
        .iter()
        .map(|r| {
            format!(
                "{} {}-{} Hz x{}",
                r.sample_format(),
                r.min_sample_rate(),
                r.max_sample_rate(),
                r.channels()
            )
        })
        .collect();
    offered.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpal::SupportedBufferSize;

    fn range(
        format: SampleFormat,
        channels: u16,
        min_hz: u32,
        max_hz: u32,
    ) -> SupportedStreamConfigRange {
        SupportedStreamConfigRange::new(
            channels,
            min_hz,
            max_hz,
            SupportedBufferSize::Unknown,
            format,
        )
    }

    fn picked(c: &SupportedStreamConfig) -> (SampleFormat, u16, u32) {
        (c.sample_format(), c.channels(), c.sample_rate())
    }

    #[test]
    fn prefers_16_khz_with_fewest_channels_then_f32() {
        let ranges = [
            range(SampleFormat::I16, 2, 8_000, 48_000),
            range(SampleFormat::U16, 1, 8_000, 48_000),
            range(SampleFormat::I16, 1, 8_000, 48_000),
            range(SampleFormat::F32, 2, 8_000, 48_000),
        ];
        let default = Some(range(SampleFormat::F32, 2, 48_000, 48_000).with_max_sample_rate());
        let c = choose(&ranges, default).unwrap();
        assert_eq!(picked(&c), (SampleFormat::I16, 1, 16_000));
    }

    #[test]
    fn without_16_khz_takes_the_default() {
        let ranges = [
            range(SampleFormat::F32, 2, 44_100, 44_100),
            range(SampleFormat::I16, 2, 48_000, 48_000),
        ];
        let default = Some(ranges[1].with_max_sample_rate());
        let c = choose(&ranges, default).unwrap();
        assert_eq!(picked(&c), (SampleFormat::I16, 2, 48_000));
    }

    #[test]
    fn an_unusable_default_falls_back_to_the_nearest_rate() {
        let ranges = [
            range(SampleFormat::I32, 1, 16_000, 16_000),
            range(SampleFormat::U16, 2, 44_100, 96_000),
            range(SampleFormat::F32, 1, 22_050, 22_050),
        ];
        let default = Some(ranges[0].with_max_sample_rate());
        let c = choose(&ranges, default).unwrap();
        assert_eq!(picked(&c), (SampleFormat::F32, 1, 22_050));
    }

    #[test]
    fn nothing_usable_is_none_and_says_what_is_offered() {
        let ranges = [
            range(SampleFormat::I32, 1, 16_000, 48_000),
            range(SampleFormat::F32, 1, 200_000, 384_000),
        ];
        assert!(choose(&ranges, None).is_none());
        assert_eq!(
            describe(&ranges),
            "i32 16000-48000 Hz x1, f32 200000-384000 Hz x1"
        );
        assert_eq!(describe(&[]), "nothing");
    }
}
