//! Any text as a client's WebSocket text message (`start`, `affect`,
//! `stop`, anything else): parsed and, for `start` and `affect`, checked as
//! the server does. Must return an error or a message, never panic.
#![no_main]
use gestus::server::protocol::ClientMessage;
use gestus_core::hsmm::Structure;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    match ClientMessage::parse(text) {
        Ok(ClientMessage::Start(s)) => {
            let _ = s.check(1000, Structure::PROSODY_GIVEN_ESTIMATED_AFFECT);
        }
        Ok(ClientMessage::Affect(a)) => {
            let _ = a.check();
        }
        _ => {}
    }
});
