//! gestus's training side, offline, on top of the streaming core
//! (`gestus-core`): [`corpus`] (`corpus.toml` → checked sessions, the
//! synthetic corpus, dataset import), [`cluster`] (arm features → gesture
//! segments in M classes, a parallel-branch HMM, §3.1), [`train`] (corpus →
//! Π, A, D of eq. 1, the emissions, SVRs and gesture pool → a model) and
//! [`eval`] (leave-one-group-out, the metrics of eq. 11–15, Tables 1–4,
//! Fig. 4; §4.3, §5; and the arm-motion figures motion capture is held to,
//! [`eval::motion`]). Progress bars for the long jobs come from a module
//! of their own. Nothing here runs per frame, so nothing here has a delay;
//! the models it writes are what the core runs.

pub mod cluster;
pub mod corpus;
pub mod eval;
pub(crate) mod progress;
pub mod train;
