//! Streaming fixed-lag decoding: eq. (2) one frame at a time, committing the
//! label of frame `t − L` when frame `t` arrives. Delay: `L` frames.
//!
//! At each frame the decoder finds the best partial path over frames
//! `0..=t`, whose last segment is still open at `t` and so is scored with the
//! survival function (right-censored, as the offline decoder's last
//! segment), and commits the class that path gives frame `t − L`.
//! [`FixedLagDecoder::finish`] commits the remaining frames along the best
//! complete path, so with `L ≥` the stream length the labels are exactly the
//! offline [`super::offline::viterbi`] path.
//!
//! Committed labels are never revised. At small `L` this is a real cost: a
//! committed label may be one that a later, better path would have changed,
//! and consecutive committed labels can even form a sequence the model does
//! not allow (a segment shorter than its class's shortest duration, a
//! transition of probability zero), since each comes from the best path at
//! its own time. That is the price of bounded latency; a larger `L` buys
//! agreement with the offline path.
//!
//! Per frame: O(M² + M·D) for the recursion plus a traceback over the
//! segments of the last `L` frames, whatever the stream length; no
//! allocation after [`FixedLagDecoder::new`]. Memory: O(M·(D + L)) — ring
//! buffers of the last D entering scores and emission sums, and backpointers
//! for the last `L + 1` frames (committing frame `t − L` follows segments
//! back from `t` only as far as the one covering `t − L`).
//!
//! [`FixedLagDecoder::provisional`] gives the best class at `t` now, how long
//! its segment has lasted and its expected remaining duration
//! `E[dur − e | dur ≥ e] = Σ_{u>e} S(u) / S(e)`, from a table built in `new`
//! — what a renderer needs to start a gesture before it is committed.

use std::sync::Arc;

use super::error::DecodeError;
use super::lattice::{trace_back, Lattice};
use super::tables::LatticeTables;
use crate::hsmm::semi_markov::Hsmm;

/// The final label of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Committed {
    pub frame: usize,
    pub class: usize,
}

/// The decoder's current best guess for the latest frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Provisional {
    pub class: usize,
    /// Frames the current segment has lasted, including the latest one (0
    /// before the first frame).
    pub elapsed_frames: usize,
    /// E[duration − elapsed | duration ≥ elapsed] under the class's pmf.
    pub expected_remaining_frames: f64,
}

/// The fixed-lag streaming decoder; see the module doc.
#[derive(Clone, Debug)]
pub struct FixedLagDecoder {
    lattice: Lattice,
    lag_frames: usize,
    /// Frames of backpointers kept: `L + 1`.
    window_frames: usize,
    /// `duration_back` and `entry_from` of frame `s` at row `s mod window`.
    duration_back: Vec<u32>,
    entry_from: Vec<u32>,
    /// Frames committed so far (the next frame to commit).
    committed_frames: usize,
    /// Scratch for `finish`: the labels of the uncommitted frames.
    pending_labels: Vec<usize>,
    tables: Arc<DecoderTables>,
}

/// What every fixed-lag decoder of one HSMM reads and none writes: the
/// recursion's tables and the expected-remaining-duration table, built
/// once. A server hands one to all its sessions, so the 200 KiB they take
/// at M = 40, D = 200 are in the caches once, not once per session.
#[derive(Debug)]
pub struct DecoderTables {
    lattice: Arc<LatticeTables>,
    /// `[i·(D + 1) + e]`: E[dur − e | dur ≥ e] for class `i`, e = 0..=D.
    expected_remaining_frames: Vec<f64>,
    /// The most likely first class, for `provisional` before any frame.
    initial_class: usize,
}

impl DecoderTables {
    pub fn new(hsmm: &Hsmm) -> Arc<Self> {
        let (m, d) = (hsmm.states(), hsmm.max_duration_frames());
        let survival = hsmm.log_survival();
        let mut expected_remaining_frames = vec![0.0; m * (d + 1)];
        for i in 0..m {
            // Σ_{u>e} S(u), accumulated from the tail; S(0) = 1.
            let mut tail = 0.0;
            for e in (0..=d).rev() {
                let s_e = if e == 0 {
                    1.0
                } else {
                    survival[[i, e - 1]].exp()
                };
                expected_remaining_frames[i * (d + 1) + e] =
                    if s_e > 0.0 { tail / s_e } else { 0.0 };
                tail += s_e;
            }
        }
        let initial_class = hsmm
            .log_initial()
            .iter()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| {
                if v > bv {
                    (i, v)
                } else {
                    (bi, bv)
                }
            })
            .0;
        Arc::new(DecoderTables {
            lattice: Arc::new(LatticeTables::new(hsmm)),
            expected_remaining_frames,
            initial_class,
        })
    }
}

impl FixedLagDecoder {
    /// A decoder for `hsmm` committing each frame `lag_frames` frames after
    /// it arrives. Allocates everything it will use.
    pub fn new(hsmm: &Hsmm, lag_frames: usize) -> Self {
        FixedLagDecoder::with_tables(DecoderTables::new(hsmm), lag_frames)
    }

    /// [`FixedLagDecoder::new`] on tables shared with other decoders.
    pub fn with_tables(tables: Arc<DecoderTables>, lag_frames: usize) -> Self {
        let lattice = Lattice::new(tables.lattice.clone());
        let m = lattice.states();
        let window_frames = lag_frames + 1;
        FixedLagDecoder {
            lattice,
            lag_frames,
            window_frames,
            duration_back: vec![0; window_frames * m],
            entry_from: vec![0; window_frames * m],
            committed_frames: 0,
            pending_labels: vec![0; lag_frames.max(1)],
            tables,
        }
    }

    /// The delay L, frames: frame `t − L` is committed when frame `t` arrives.
    pub fn lag_frames(&self) -> usize {
        self.lag_frames
    }

    /// Frames taken since the start of the stream.
    pub fn frames(&self) -> usize {
        self.lattice.frames()
    }

    /// Takes the next frame's log emission scores (one per state) and, once
    /// `L` frames have arrived before it, commits the label of frame
    /// `t − L`. A frame with the wrong length, a NaN or +∞ score, or scores
    /// that rule out every path ([`DecodeError::ImpossibleFrame`]) is refused
    /// and leaves the decoder as it was.
    pub fn push(&mut self, log_emissions: &[f64]) -> Result<Option<Committed>, DecodeError> {
        let m = self.lattice.states();
        let t = self.lattice.frames();
        let row = (t % self.window_frames) * m;
        // A refused frame may leave its row written: that row belonged to
        // frame t − L − 1, which nothing reads any more.
        self.lattice.step(
            log_emissions,
            true,
            &mut self.duration_back[row..row + m],
            &mut self.entry_from[row..row + m],
        )?;
        if t < self.lag_frames {
            return Ok(None);
        }
        let frame = t - self.lag_frames;
        let Some(open) = self.lattice.open() else {
            return Ok(None);
        };
        let mut class = open.class;
        let (w, back, entries) = (self.window_frames, &self.duration_back, &self.entry_from);
        trace_back(
            open,
            t,
            frame,
            |s| {
                let r = (s % w) * m;
                (&back[r..r + m], &entries[r..r + m])
            },
            |c, _, _| class = c,
        );
        self.committed_frames = frame + 1;
        Ok(Some(Committed { frame, class }))
    }

    /// The best class at the latest frame, how long its segment has lasted
    /// and how much longer it is expected to last.
    pub fn provisional(&self) -> Provisional {
        let d = self.lattice.max_duration_frames();
        let (class, elapsed_frames) = match self.lattice.open() {
            Some(open) => (open.class, open.elapsed_frames),
            None => (self.tables.initial_class, 0),
        };
        Provisional {
            class,
            elapsed_frames,
            expected_remaining_frames: self.tables.expected_remaining_frames
                [class * (d + 1) + elapsed_frames],
        }
    }

    /// Commits every frame not yet committed, in order, along the best
    /// complete path (last segment right-censored), and returns that path's
    /// log score (0 for an empty stream). The decoder is then ready for a
    /// new stream, as after [`FixedLagDecoder::reset`].
    pub fn finish(&mut self, mut emit: impl FnMut(Committed)) -> f64 {
        let frames = self.lattice.frames();
        let log_score = match self.lattice.open() {
            Some(open) if frames > 0 => {
                let m = self.lattice.states();
                let first = self.committed_frames;
                let (w, back, entries) =
                    (self.window_frames, &self.duration_back, &self.entry_from);
                let pending = &mut self.pending_labels;
                trace_back(
                    open,
                    frames - 1,
                    first,
                    |s| {
                        let r = (s % w) * m;
                        (&back[r..r + m], &entries[r..r + m])
                    },
                    |class, start, duration| {
                        pending[start.max(first) - first..start + duration - first].fill(class)
                    },
                );
                for (k, &class) in pending[..frames - first].iter().enumerate() {
                    emit(Committed {
                        frame: first + k,
                        class,
                    });
                }
                open.log_score
            }
            _ => 0.0,
        };
        self.reset();
        log_score
    }

    /// Forgets the stream: the next frame pushed is frame 0 of a new one.
    pub fn reset(&mut self) {
        self.lattice.reset();
        self.committed_frames = 0;
    }
}
