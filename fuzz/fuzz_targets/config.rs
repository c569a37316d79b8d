//! Any text as `gestus serve --config`'s file: parsed, then checked into
//! the server's settings as `serve` does.
#![no_main]
use gestus::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    if let Ok(config) = Config::parse(text) {
        let _ = config.server.check();
        let _ = config.vmc.check();
    }
});
