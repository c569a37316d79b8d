//! The session workers: one pool of OS threads, one per core, that runs
//! every `/v1/stream` session's `Engine` off the async runtime. Not a
//! stage: it adds no delay of its own beyond waiting for a free worker.
//!
//! A pool and not a thread per session: a thread each would be woken for
//! every PCM chunk and wake the connection back, and at a few hundred
//! sessions the scheduler's work would rival the pipelines'. A worker
//! drains the ready queue without sleeping while there is work.
//!
//! A session is an actor: its inputs queue in its `Job`, and the job is
//! in the ready queue at most once. A turn runs at most [`TURN_S`] of audio
//! and then sends the job to the back of the queue, so a session that sends
//! a large chunk (e.g. `asap`, 8 s in one message) delays the others by at
//! most one turn, never by its whole chunk.
//!
//! A worker never blocks on a session: output goes to an unbounded channel,
//! and what bounds it is the connection's input credits
//! ([`INPUT_CREDITS`]): a credit is taken for each message read from the
//! client and comes back only once the connection has taken that message's
//! output, so a slow client stops the reading of its own socket (TCP slows
//! the sender) and holds at most that many messages' output in memory.
//!
//! A turn that panics (a bug) ends only its own session: the worker catches
//! it, the session's connection gets `error` `internal`, the panic is logged
//! and counted (`gestus_session_panics`), and the worker goes on with the
//! next job; without that, each panic would take a worker from the pool.
//! The in-process session (`super::session::LocalSession`, the microphone's)
//! catches its own the same way ([`panic_failure`]).

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Instant;

use axum::body::Bytes;
use tokio::sync::{mpsc, OwnedSemaphorePermit};

use super::engine::Engine;
use super::metrics::Metrics;
use super::outgoing::Outgoing;
use super::protocol::{ErrorCode, Failure};
use gestus_core::pipeline::ClientAffect;

/// Messages a connection may have in flight (read, and their output not
/// yet taken).
pub const INPUT_CREDITS: usize = 16;
/// Audio one turn of a session may run, seconds.
pub const TURN_S: f64 = 0.1;

/// From a connection to its session's engine.
pub(crate) enum Input {
    Pcm(Bytes),
    Affect(Option<ClientAffect>),
    Stop,
}

/// From a session's engine to its connection. The channel closes after
/// `end` (or a failure).
pub(crate) enum Output {
    /// A message and when the engine made it.
    Message(Outgoing, Instant),
    /// The input that took this credit has had all its output sent.
    Credit(OwnedSemaphorePermit),
    Failed(Failure),
}

/// The pool. Dropping it stops the workers once they finish their turns.
pub(crate) struct Workers {
    shared: Arc<Shared>,
}

struct Shared {
    ready: Mutex<Ready>,
    wake: Condvar,
    metrics: Arc<Metrics>,
}

struct Ready {
    queue: VecDeque<Arc<Job>>,
    /// Workers waiting for a job: a notification (a futex system call
    /// each) only when one is.
    idle: usize,
    closed: bool,
}

/// One session's engine and inputs.
pub(crate) struct Job {
    state: Mutex<JobState>,
    pool: Arc<Shared>,
}

struct JobState {
    /// `None` while a worker runs a turn, and after the end. Boxed: the
    /// engine is a few KiB, and a turn takes it out and puts it back.
    engine: Option<Box<Engine>>,
    inputs: VecDeque<(Input, Option<OwnedSemaphorePermit>)>,
    /// Bytes of the front PCM input already run.
    front_offset: usize,
    /// In the ready queue or in a turn.
    scheduled: bool,
    /// `None` after the end: the connection then sees the channel close.
    output: Option<mpsc::UnboundedSender<Output>>,
}

/// A connection's hold on its session's job; dropping it ends the session
/// (its queued input is discarded and the engine freed).
pub(crate) struct JobHandle(Arc<Job>);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A worker that panicked mid-turn leaves the queue and states intact.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Workers {
    /// Starts `threads` workers (at least one).
    pub fn new(threads: usize, metrics: Arc<Metrics>) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            ready: Mutex::new(Ready {
                queue: VecDeque::new(),
                idle: 0,
                closed: false,
            }),
            wake: Condvar::new(),
            metrics,
        });
        for i in 0..threads.max(1) {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name(format!("gestus-worker-{i}"))
                .spawn(move || shared.work())?;
        }
        Ok(Workers { shared })
    }

    /// Hands `engine` to the pool: the handle takes its input, the receiver
    /// gives its output.
    pub fn start(&self, engine: Engine) -> (JobHandle, mpsc::UnboundedReceiver<Output>) {
        let (tx, rx) = mpsc::unbounded_channel();
        let job = Arc::new(Job {
            state: Mutex::new(JobState {
                engine: Some(Box::new(engine)),
                inputs: VecDeque::new(),
                front_offset: 0,
                scheduled: false,
                output: Some(tx),
            }),
            pool: self.shared.clone(),
        });
        (JobHandle(job), rx)
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        lock(&self.shared.ready).closed = true;
        self.shared.wake.notify_all();
    }
}

impl Shared {
    fn work(&self) {
        loop {
            let job = {
                let mut ready = lock(&self.ready);
                loop {
                    if ready.closed {
                        return;
                    }
                    if let Some(job) = ready.queue.pop_front() {
                        break job;
                    }
                    ready.idle += 1;
                    ready = self.wake.wait(ready).unwrap_or_else(|p| p.into_inner());
                    ready.idle -= 1;
                }
            };
            if let Err(panic) = catch_unwind(AssertUnwindSafe(|| job.clone().turn(&self.metrics))) {
                job.panicked(panic.as_ref(), &self.metrics);
            }
        }
    }

    fn schedule(&self, job: Arc<Job>) {
        let mut ready = lock(&self.ready);
        ready.queue.push_back(job);
        if ready.idle > 0 {
            drop(ready);
            self.wake.notify_one();
        }
    }
}

impl Job {
    /// Runs up to [`TURN_S`] of audio, then requeues the job if input is
    /// left.
    fn turn(self: Arc<Self>, metrics: &Metrics) {
        let Some((mut engine, output)) = ({
            let mut s = lock(&self.state);
            s.engine.take().zip(s.output.clone())
        }) else {
            lock(&self.state).scheduled = false;
            return;
        };
        let mut emit = |m: Outgoing| {
            let _ = output.send(Output::Message(m, Instant::now()));
        };
        let mut budget = engine.bytes_in(TURN_S);
        let mut ended = false;
        while budget > 0 && !ended {
            // The front input (of PCM, the part this turn runs), taken so
            // that the lock is not held while the engine runs.
            let step = {
                let s = lock(&self.state);
                let offset = s.front_offset;
                match s.inputs.front() {
                    None => break,
                    Some((Input::Pcm(b), _)) => {
                        let end = b.len().min(offset + budget);
                        Input::Pcm(b.slice(offset..end))
                    }
                    Some((Input::Affect(a), _)) => Input::Affect(*a),
                    Some((Input::Stop, _)) => Input::Stop,
                }
            };
            let result = match step {
                Input::Pcm(bytes) => {
                    let started = Instant::now();
                    let r = engine.push_bytes(&bytes, &mut emit);
                    metrics.pipeline(engine.audio_s(bytes.len()), started.elapsed());
                    budget = budget.saturating_sub(bytes.len());
                    let mut s = lock(&self.state);
                    s.front_offset += bytes.len();
                    let done = match s.inputs.front() {
                        Some((Input::Pcm(b), _)) => s.front_offset >= b.len(),
                        _ => true,
                    };
                    if done {
                        s.front_offset = 0;
                        Self::pop(&mut s, &output);
                    }
                    r
                }
                Input::Affect(a) => {
                    engine.set_affect(a);
                    Self::pop(&mut lock(&self.state), &output);
                    Ok(())
                }
                Input::Stop => {
                    ended = true;
                    engine.finish(&mut emit)
                }
            };
            if let Err(f) = result {
                let _ = output.send(Output::Failed(f));
                ended = true;
            }
        }
        let mut s = lock(&self.state);
        if ended {
            // The engine goes with the turn; closing the channel says "done".
            s.inputs.clear();
            s.output = None;
            s.scheduled = false;
        } else if s.output.is_some() {
            s.engine = Some(engine);
            if s.inputs.is_empty() {
                s.scheduled = false;
            } else {
                drop(s);
                self.pool.clone().schedule(self);
            }
        } else {
            // The connection left during the turn.
            s.scheduled = false;
        }
    }

    /// Ends a session whose turn panicked: its engine went with the
    /// unwinding; its input is dropped and its connection told.
    fn panicked(&self, panic: &(dyn std::any::Any + Send), metrics: &Metrics) {
        let failure = panic_failure(panic, metrics);
        let mut s = lock(&self.state);
        s.inputs.clear();
        s.engine = None;
        s.scheduled = false;
        if let Some(output) = s.output.take() {
            let _ = output.send(Output::Failed(failure));
        }
    }

    /// Drops the front input; its credit goes back through the output, after
    /// everything the input produced.
    fn pop(s: &mut JobState, output: &mpsc::UnboundedSender<Output>) {
        if let Some((_, Some(credit))) = s.inputs.pop_front() {
            let _ = output.send(Output::Credit(credit));
        }
    }
}

/// Logs and counts a session's panic; the `internal` failure its clients
/// are told (a stream's here, the in-process session's in `super::session`).
pub(crate) fn panic_failure(panic: &(dyn std::any::Any + Send), metrics: &Metrics) -> Failure {
    let what = panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("a panic without a message");
    tracing::error!("a session's pipeline panicked ({what}): that session ends, the others go on");
    metrics.session_panics.inc();
    Failure::new(
        ErrorCode::Internal,
        "the session's pipeline failed (a bug, logged by the server); the session is over",
    )
}

impl JobHandle {
    /// Queues `input` (never blocks). `credit` comes back in the output
    /// once the input's output has all been sent.
    pub fn push(&self, input: Input, credit: Option<OwnedSemaphorePermit>) {
        let job = &self.0;
        let mut s = lock(&job.state);
        if s.output.is_none() {
            return;
        }
        s.inputs.push_back((input, credit));
        if !s.scheduled {
            s.scheduled = true;
            drop(s);
            job.pool.schedule(job.clone());
        }
    }
}

impl Drop for JobHandle {
    fn drop(&mut self) {
        let mut s = lock(&self.0.state);
        s.inputs.clear();
        s.output = None;
        s.engine = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::protocol::{Pace, SampleFormat, StreamSettings};
    use crate::server::settings::ServerParams;
    use gestus_core::model::Model;
    use gestus_core::pipeline::SharedModel;

    fn engine(model: &Model, shared: &SharedModel) -> Engine {
        let params = ServerParams::default();
        let settings = StreamSettings {
            sample_rate_hz: 16_000,
            format: SampleFormat::F32le,
            channels: 1,
            pace: Pace::Asap,
            lag_ms: params.lag_ms,
            structure: params.structure,
            affect: None,
            skeleton: gestus_core::retarget::Profile::Model,
        };
        Engine::new(model, shared, &settings).unwrap()
    }

    /// `seconds` of a 150 Hz tone as f32le.
    fn pcm(seconds: f64) -> Bytes {
        (0..(seconds * 16_000.0) as usize)
            .flat_map(|n| {
                let x = 0.3 * (2.0 * std::f64::consts::PI * 150.0 * n as f64 / 16_000.0).sin();
                (x as f32).to_le_bytes()
            })
            .collect::<Vec<u8>>()
            .into()
    }

    /// Receives until the channel closes; the texts of the messages.
    fn drain(rx: &mut mpsc::UnboundedReceiver<Output>) -> Vec<String> {
        let mut texts = Vec::new();
        while let Some(o) = rx.blocking_recv() {
            if let Output::Message(
                Outgoing::Frame { text, .. } | Outgoing::Message { text, .. },
                _,
            ) = o
            {
                texts.push(text);
            }
        }
        texts
    }

    #[test]
    fn a_long_chunk_is_run_in_turns_so_a_short_session_finishes_first() {
        let model = Model::default_model().unwrap();
        let shared = SharedModel::new(&model).unwrap();
        let workers = Workers::new(1, Metrics::new()).unwrap();
        let (long, mut long_rx) = workers.start(engine(&model, &shared));
        let (short, mut short_rx) = workers.start(engine(&model, &shared));
        long.push(Input::Pcm(pcm(20.0)), None);
        long.push(Input::Stop, None);
        short.push(Input::Pcm(pcm(0.5)), None);
        short.push(Input::Stop, None);
        let short_texts = drain(&mut short_rx);
        assert!(short_texts.last().unwrap().starts_with(r#"{"type":"end""#));
        // The long session is still running: its `end` has not come.
        let mut long_so_far = Vec::new();
        while let Ok(o) = long_rx.try_recv() {
            if let Output::Message(
                Outgoing::Frame { text, .. } | Outgoing::Message { text, .. },
                _,
            ) = o
            {
                long_so_far.push(text);
            }
        }
        assert!(long_so_far
            .iter()
            .all(|t| !t.starts_with(r#"{"type":"end""#)));
        let rest = drain(&mut long_rx);
        let frames = long_so_far
            .iter()
            .chain(&rest)
            .filter(|t| t.starts_with(r#"{"type":"frame""#))
            .count();
        assert_eq!(frames as u64, gestus_core::clock::frames_in(20.0));
    }

    #[test]
    fn a_credit_comes_back_after_its_input_s_output() {
        let model = Model::default_model().unwrap();
        let shared = SharedModel::new(&model).unwrap();
        let workers = Workers::new(1, Metrics::new()).unwrap();
        let credits = Arc::new(tokio::sync::Semaphore::new(1));
        let (job, mut rx) = workers.start(engine(&model, &shared));
        let credit = credits.clone().try_acquire_owned().unwrap();
        job.push(Input::Pcm(pcm(3.0)), Some(credit));
        let mut frames = 0;
        loop {
            match rx.blocking_recv().unwrap() {
                Output::Message(m, _) => frames += usize::from(matches!(m, Outgoing::Frame { .. })),
                Output::Credit(c) => break drop(c),
                Output::Failed(f) => panic!("{f:?}"),
            }
        }
        assert_eq!(credits.available_permits(), 1);
        // The credit came after the frames 3 s of audio completes: all but
        // the pipeline's delay (the default lag is 1 s).
        assert!((40..120).contains(&frames), "{frames} frames");
        assert!(rx.try_recv().is_err(), "output after the credit");
    }

    #[test]
    fn dropping_the_handle_discards_the_input_and_frees_the_engine() {
        let model = Model::default_model().unwrap();
        let shared = SharedModel::new(&model).unwrap();
        let workers = Workers::new(1, Metrics::new()).unwrap();
        let (job, mut rx) = workers.start(engine(&model, &shared));
        for _ in 0..50 {
            job.push(Input::Pcm(pcm(1.0)), None);
        }
        drop(job);
        // The channel closes without `end`, and nothing holds the model's
        // tables but us.
        let texts = drain(&mut rx);
        assert!(texts.iter().all(|t| !t.starts_with(r#"{"type":"end""#)));
        assert!(texts.len() < 50 * 40, "the queued input was run");
        for _ in 0..1000 {
            if Arc::strong_count(&shared) == 1 {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        panic!("the engine was not freed");
    }

    #[test]
    fn a_panicking_session_ends_alone_and_the_worker_goes_on() {
        let model = Model::default_model().unwrap();
        let shared = SharedModel::new(&model).unwrap();
        let metrics = Metrics::new();
        // One worker: the session after the panic must still be run by it.
        let workers = Workers::new(1, metrics.clone()).unwrap();
        let (bad, mut bad_rx) = workers.start(engine(&model, &shared));
        let (good, mut good_rx) = workers.start(engine(&model, &shared));
        good.push(Input::Pcm(pcm(2.0)), None);
        let mut planted = crate::server::engine::TEST_PANIC_PCM.to_vec();
        planted.resize(planted.len().next_multiple_of(4), 0);
        bad.push(Input::Pcm(pcm(0.5)), None);
        bad.push(Input::Pcm(planted.into()), None);
        bad.push(Input::Pcm(pcm(0.5)), None);
        good.push(Input::Pcm(pcm(2.0)), None);
        good.push(Input::Stop, None);
        let mut failure = None;
        while let Some(o) = bad_rx.blocking_recv() {
            if let Output::Failed(f) = o {
                failure = Some(f);
            }
        }
        let f = failure.expect("the panicking session is told");
        assert_eq!(f.code, ErrorCode::Internal);
        let texts = drain(&mut good_rx);
        let frames = texts
            .iter()
            .filter(|t| t.starts_with(r#"{"type":"frame""#))
            .count();
        assert_eq!(frames as u64, gestus_core::clock::frames_in(4.0));
        assert!(texts.last().unwrap().starts_with(r#"{"type":"end""#));
        assert_eq!(metrics.session_panics.get(), 1);
        // The worker survived: a session started after the panic finishes.
        let (after, mut after_rx) = workers.start(engine(&model, &shared));
        after.push(Input::Pcm(pcm(0.5)), None);
        after.push(Input::Stop, None);
        assert!(drain(&mut after_rx)
            .last()
            .unwrap()
            .starts_with(r#"{"type":"end""#));
        // The panicking session's engine was freed with the unwinding.
        drop((bad, good, after));
        for _ in 0..1000 {
            if Arc::strong_count(&shared) == 1 {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        panic!("an engine was not freed");
    }
}
