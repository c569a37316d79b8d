//! `gestus serve --mic [--device NAME]`: a live session named `mic` fed from
//! a sound card (`audio::mic`, cargo feature `mic`). Its subscribers
//! connect to `/v1/sessions/mic/frames`; the server's default lag and
//! structure apply. `Server::start_mic` starts
//! it and the server's shutdown stops it, after the server is marked as
//! draining, so that its subscribers close with 1001. Not a stage: the
//! delay is the session's pipeline's.
//!
//! Without the `mic` feature [`start`] says the binary was built without it.

use std::sync::Arc;

use super::session::Sessions;

/// The session's id.
pub const SESSION_ID: &str = "mic";

/// Why the microphone session did not start. One line each.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MicStartError {
    /// This binary has no microphone support.
    #[error("--mic: this gestus was built without the `mic` feature (build it with `cargo build --release --features mic`)")]
    NotBuilt,
    /// The device could not be opened or started.
    #[cfg(feature = "mic")]
    #[error("--mic: {0}")]
    Device(#[from] gestus_core::audio::mic::MicError),
    /// The server refused the session.
    #[error("--mic: cannot open session '{SESSION_ID}': {0}")]
    Session(String),
}

/// The running microphone session; [`LiveMic::stop`] (or dropping it) stops
/// the capture and ends the session (its subscribers get the tail and `end`).
pub struct LiveMic {
    #[cfg(feature = "mic")]
    _capture: gestus_core::audio::mic::Capture,
}

impl LiveMic {
    /// Stops the capture, joins its thread and flushes the session (blocks
    /// for at most a poll interval plus the pipeline's tail).
    pub fn stop(self) {}
}

/// Opens the input device (`None`: the default one) and the `mic` session.
#[cfg(feature = "mic")]
pub fn start(sessions: &Arc<Sessions>, device: Option<&str>) -> Result<LiveMic, MicStartError> {
    use gestus_core::audio::mic::Microphone;

    let mic = Microphone::open(device)?;
    let session = sessions
        .open_local(SESSION_ID, mic.sample_rate_hz(), mic.channels())
        .map_err(|f| MicStartError::Session(f.message))?;
    tracing::info!(
        device = mic.name(),
        latency_ms = session.latency_ms(),
        "session '{SESSION_ID}' live from the microphone"
    );
    let capture = mic.start(Feed(session))?;
    Ok(LiveMic { _capture: capture })
}

/// Opens the input device (`None`: the default one) and the `mic` session.
#[cfg(not(feature = "mic"))]
pub fn start(_sessions: &Arc<Sessions>, _device: Option<&str>) -> Result<LiveMic, MicStartError> {
    Err(MicStartError::NotBuilt)
}

/// The capture's sink: the local session.
#[cfg(feature = "mic")]
struct Feed(super::session::LocalSession);

#[cfg(feature = "mic")]
impl gestus_core::audio::mic::Sink for Feed {
    fn push(&mut self, samples: &[f32]) -> std::ops::ControlFlow<()> {
        match self.0.push_f32(samples) {
            Ok(()) => std::ops::ControlFlow::Continue(()),
            Err(f) => {
                tracing::error!(
                    code = f.code.as_str(),
                    "session '{SESSION_ID}' ended: {}",
                    f.message
                );
                std::ops::ControlFlow::Break(())
            }
        }
    }

    fn idle(&mut self) {
        self.0.publish_due();
    }

    fn end(self) {
        if let Err(f) = self.0.finish() {
            tracing::error!(
                code = f.code.as_str(),
                "session '{SESSION_ID}': {}",
                f.message
            );
        }
    }
}
