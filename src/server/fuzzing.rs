//! A `/v1/stream` session's PCM path without its socket, for the fuzz
//! targets in `fuzz/` only: compiled with `--cfg fuzzing`, which cargo-fuzz
//! sets. The same `start` check, whole-sample check and [`Engine`] a stream
//! connection runs, on the caller's thread. Delay: the engine's.

use super::engine::Engine;
use super::protocol::{ClientMessage, ErrorCode, Failure};
use gestus_core::hsmm::Structure;
use gestus_core::model::Model;
use gestus_core::pipeline::SharedModel;

/// One session fed through [`PcmSession::push`].
pub struct PcmSession {
    engine: Engine,
    format: super::protocol::SampleFormat,
    messages: u64,
}

impl PcmSession {
    /// A session for the `start` message `start` (checked with a 1 s
    /// default lag and `p|ahat`, as the default configuration does).
    pub fn start(model: &Model, shared: &SharedModel, start: &str) -> Result<Self, Failure> {
        let ClientMessage::Start(request) = ClientMessage::parse(start)? else {
            return Err(Failure::new(ErrorCode::BadMessage, "not a `start`"));
        };
        let settings = request.check(1000, Structure::PROSODY_GIVEN_ESTIMATED_AFFECT)?;
        Ok(PcmSession {
            engine: Engine::new(model, shared, &settings)?,
            format: settings.format,
            messages: 0,
        })
    }

    /// One binary message of PCM.
    pub fn push(&mut self, bytes: &[u8]) -> Result<(), Failure> {
        self.format.check_message(bytes.len())?;
        let messages = &mut self.messages;
        self.engine.push_bytes(bytes, &mut |_| *messages += 1)
    }

    /// Ends the stream; the messages the session sent, `end` included.
    pub fn finish(mut self) -> Result<u64, Failure> {
        let messages = &mut self.messages;
        self.engine.finish(&mut |_| *messages += 1)?;
        Ok(self.messages)
    }
}
