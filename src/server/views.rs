//! A session's frames on other skeleton profiles than its own, for
//! subscribers that ask for one (`WS /v1/sessions/{id}/frames?skeleton=P`).
//! Not a stage (no delay of its own).
//!
//! Each profile a subscriber asks for gets a channel of its own, made on
//! the first such subscriber and kept for the session's life: its own
//! `session` message (the same but for `skeleton`) and every message of
//! the session, with each `frame` on that profile's skeleton. The engine
//! retargets and serialises a frame once per profile that has subscribers
//! (their count, an atomic, is all it reads per frame), so frames are still
//! serialised once per profile, not per subscriber. A subscriber joining
//! while frames are queued for pacing gets frames from the first one the
//! engine makes after it joined (its `segment` and `affect` messages
//! start at once); those on the session's own profile are not affected.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use axum::extract::ws::Utf8Bytes;
use tokio::sync::broadcast;

use super::outgoing::Outgoing;
use gestus_core::retarget::Profile;

/// One alternative profile's channel.
pub(crate) struct View {
    pub broadcast: broadcast::Sender<Utf8Bytes>,
    pub session_message: Utf8Bytes,
}

/// The alternative profiles of one session (see the module doc).
#[derive(Default)]
pub(crate) struct Views {
    wanted: [AtomicUsize; Profile::ALL.len()],
    channels: [OnceLock<View>; Profile::ALL.len()],
}

fn index(p: Profile) -> usize {
    Profile::ALL
        .iter()
        .position(|&q| q == p)
        .expect("every profile is in Profile::ALL")
}

impl Views {
    /// The profile's channel, made by `make` on the first call (`make`'s
    /// error, and no channel, if it fails).
    pub fn channel<E>(
        &self,
        p: Profile,
        make: impl FnOnce() -> Result<View, E>,
    ) -> Result<&View, E> {
        let cell = &self.channels[index(p)];
        if let Some(view) = cell.get() {
            return Ok(view);
        }
        let made = make()?;
        Ok(cell.get_or_init(|| made))
    }

    /// Counts a subscriber in (`joined`) or out.
    pub fn count(&self, p: Profile, joined: bool) {
        let n = &self.wanted[index(p)];
        if joined {
            n.fetch_add(1, Ordering::Relaxed);
        } else {
            n.fetch_sub(1, Ordering::Relaxed);
        }
    }

    /// Whether any subscriber wants frames on `p`.
    pub fn wanted(&self, p: Profile) -> bool {
        self.wanted[index(p)].load(Ordering::Relaxed) > 0
    }

    /// Sends one message to every alternative channel: a frame's text for
    /// that profile from `frames` (skipped where there is none: a
    /// subscriber newer than the frame), any other message as it is.
    pub fn send(&self, m: &Outgoing<Utf8Bytes>) {
        for (p, view) in Profile::ALL.iter().zip(&self.channels) {
            let Some(view) = view.get() else { continue };
            match m {
                Outgoing::Message { text, .. } => {
                    let _ = view.broadcast.send(text.clone());
                }
                Outgoing::Frame { alt, .. } => {
                    if let Some((_, t)) = alt.iter().find(|(q, _)| q == p) {
                        let _ = view.broadcast.send(t.clone());
                    }
                }
            }
        }
    }
}
