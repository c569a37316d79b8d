//! What a session sends: one [`Outgoing`] message per `frame`, `segment`,
//! `affect`, `end` or notice, made on the worker threads and sent from the
//! connection's task (or the microphone's thread) when its frame is due.
//! No delay of its own.

use axum::extract::ws::Utf8Bytes;

use super::vmc::VmcPacket;
use gestus_core::retarget::Profile;

/// One outgoing message, as JSON text `T`, with the `seq` of the frame it
/// belongs to (which sets its due time).
pub(crate) enum Outgoing<T = String> {
    /// A `frame`: its JSON on the session's profile; its VMC bundle if the
    /// session sends VMC; its JSON on each other profile that subscribers
    /// are on.
    Frame {
        seq: u64,
        text: T,
        vmc: Option<VmcPacket>,
        alt: Vec<(Profile, T)>,
    },
    /// Any other message: `segment`, `affect`, `end`, a `record` notice.
    Message { seq: u64, text: T },
}

impl<T> Outgoing<T> {
    pub fn seq(&self) -> u64 {
        match self {
            Outgoing::Frame { seq, .. } | Outgoing::Message { seq, .. } => *seq,
        }
    }

    /// The JSON as the client's (and its subscribers') socket takes it.
    pub fn into_bytes(self) -> Outgoing<Utf8Bytes>
    where
        T: Into<Utf8Bytes>,
    {
        match self {
            Outgoing::Frame {
                seq,
                text,
                vmc,
                alt,
            } => Outgoing::Frame {
                seq,
                text: text.into(),
                vmc,
                alt: alt.into_iter().map(|(p, t)| (p, t.into())).collect(),
            },
            Outgoing::Message { seq, text } => Outgoing::Message {
                seq,
                text: text.into(),
            },
        }
    }
}
