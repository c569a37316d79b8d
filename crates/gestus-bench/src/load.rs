//! `gestus bench load`: N concurrent `realtime` sessions, each with one
//! subscriber, over real loopback sockets against a `gestus serve` child
//! process. For each run of N sessions: frame lateness (arrival after
//! `T0 + t_k + latency_ms`, T0 when the first chunk was sent, at the
//! streaming client and at the subscriber), the server's CPU and resident
//! memory per session (from `/proc`; memory above the idle server's before
//! the first run), the load generator's own CPU, and the p99 of how late the
//! generator sent its chunks: the generator shares the cores, and audio it
//! sends late makes frames late, so this tells lateness that began at the
//! client from the server's.
//!
//! The clients send 20 ms of 16 kHz s16le speech every 20 ms, starting at
//! random phases over the first second, and find a frame's `seq` without
//! parsing the JSON, so that the generator costs far less than the server.
//! They all run on one thread: more threads cost the generator CPU (parking
//! and waking its own threads) that the server then lacks.
//!
//! With `--vmc` the server also sends every session's frames as VMC bundles
//! (`serve --vmc`) to a UDP socket of the benchmark's, whose thread counts
//! the datagrams: the load of VMC on, beside the same counts without.
//!
//! Each session count runs several times in a row (`--repeats`), each run a
//! fresh set of sessions. A run *passes* when its p99 lateness is under
//! [`LATENESS_TARGET_MS`] with every frame delivered; a count is
//! *sustained* when a majority of its runs pass, and the largest sustained
//! N is the largest count up to which every count tried is sustained
//! ([`largest_sustained`]), so the bench stops after the first count that
//! is not. A majority, because a machine-wide stall of some tens of
//! milliseconds fails one run's p99 at any N, where saturation fails every
//! run; every count up to it, because a count that passes above counts
//! that fail is luck, not capacity.

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use futures_util::{SinkExt, StreamExt};
use tokio::time::Instant;
use tokio_tungstenite::tungstenite::Bytes;
use tokio_tungstenite::tungstenite::Message;

use crate::procfs::{cpu_ticks, rss_kib, TICKS_PER_S};
use gestus_core::clock::{frame_centre_s, frames_in};
use gestus_core::rng::SeededRng;
use gestus_train::corpus::speech::{synthesise, Voice};
use gestus_train::eval::stats::percentile;

/// The lateness a run must stay under at the 99th percentile.
pub const LATENESS_TARGET_MS: f64 = 10.0;
const CHUNK_MS: u64 = 20;
const RATE_HZ: usize = 16_000;

/// One run's figures: `sessions` sessions for the run's seconds.
#[derive(Clone, Debug)]
pub struct LoadRun {
    pub sessions: usize,
    /// Which run of this session count, from 1.
    pub run: usize,
    pub frames_expected: u64,
    pub frames_received: u64,
    pub lateness_p50_ms: f64,
    pub lateness_p99_ms: f64,
    pub lateness_max_ms: f64,
    /// Server CPU per session, percent of one core.
    pub server_cpu_pct_per_session: f64,
    /// Server resident memory during the run above the idle server's
    /// (before the first run), per session, KiB.
    pub server_rss_kib_per_session: f64,
    /// The load generator's CPU, percent of one core.
    pub client_cpu_pct: f64,
    /// How long after its time the generator's 99th-percentile chunk had
    /// been sent, ms: when this is large, the frames' lateness began at the
    /// client (audio that arrives late makes frames late), not in the
    /// server.
    pub client_send_late_p99_ms: f64,
    pub errors: usize,
    /// With `--vmc`: the VMC datagrams received during the run (one per
    /// frame of each session is all of them; UDP may drop some).
    pub vmc_datagrams: Option<u64>,
}

impl LoadRun {
    /// Whether this run met the target: p99 lateness under
    /// [`LATENESS_TARGET_MS`], every frame delivered, no error.
    pub fn passed(&self) -> bool {
        self.errors == 0
            && self.frames_received == self.frames_expected
            && self.lateness_p99_ms < LATENESS_TARGET_MS
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    #[error("cannot start the server {exe}: {source}")]
    Spawn { exe: String, source: std::io::Error },
    #[error("the server did not say where it listens")]
    NoAddress,
    #[error("the servers were not ready (listening, in their cluster) within 30 s")]
    NotReady,
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

pub(crate) struct ServerProcess {
    child: Child,
    pub addr: String,
}

impl ServerProcess {
    /// The child's process id, as `/proc` names it.
    pub fn pid(&self) -> String {
        self.child.id().to_string()
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A loopback UDP socket whose thread counts the datagrams it receives.
struct VmcCounter {
    addr: SocketAddr,
    received: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl VmcCounter {
    fn bind() -> Result<Self, BenchError> {
        let socket = UdpSocket::bind("127.0.0.1:0")?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        let addr = socket.local_addr()?;
        let (received, stop) = (
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicBool::new(false)),
        );
        let (count, stopped) = (received.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !stopped.load(Ordering::Relaxed) {
                if socket.recv(&mut buf).is_ok() {
                    count.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
        Ok(VmcCounter {
            addr,
            received,
            stop,
        })
    }
}

impl Drop for VmcCounter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// A `gestus serve` child on a free loopback port, with the further
/// `args` and `env` set (no token unless `env` sets one, no limit of
/// connections per address).
pub(crate) fn spawn_server(
    exe: &Path,
    args: &[String],
    env: &[(&str, String)],
) -> Result<ServerProcess, BenchError> {
    use std::io::BufRead;
    let mut command = Command::new(exe);
    command
        .args(["serve", "--listen", "127.0.0.1:0"])
        .args(args)
        // A load generator opens all its connections from one address.
        .env("GESTUS_MAX_CONNECTIONS_PER_IP", "0")
        .env_remove("GESTUS_TOKEN");
    for (name, value) in env {
        command.env(name, value);
    }
    let mut child = command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| BenchError::Spawn {
            exe: exe.display().to_string(),
            source,
        })?;
    let stderr = child.stderr.take().ok_or(BenchError::NoAddress)?;
    let mut lines = std::io::BufReader::new(stderr).lines();
    let addr = loop {
        match lines.next() {
            Some(Ok(l)) => {
                if let Some(rest) = l.strip_prefix("gestus: listening on ") {
                    break rest.split_whitespace().next().unwrap_or("").to_string();
                }
            }
            _ => return Err(BenchError::NoAddress),
        }
    };
    // Keep reading so the server never blocks on a full stderr pipe.
    std::thread::spawn(move || for _ in lines {});
    Ok(ServerProcess { child, addr })
}

/// A plain HTTP/1.1 GET's body.
pub(crate) async fn http_get(addr: &str, path: &str) -> std::io::Result<String> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut tcp = tokio::net::TcpStream::connect(addr).await?;
    tcp.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await?;
    let mut response = String::new();
    tcp.read_to_string(&mut response).await?;
    Ok(response
        .split_once("\r\n\r\n")
        .map_or(String::new(), |(_, body)| body.to_string()))
}

/// Finds `"seq":N` at the start of a frame message without parsing JSON.
pub(crate) fn frame_seq(text: &str) -> Option<u64> {
    let rest = text.strip_prefix(r#"{"type":"frame","seq":"#)?;
    let end = rest.find(',')?;
    rest[..end].parse().ok()
}

/// What a run's clients saw.
#[derive(Default)]
pub(crate) struct Tally {
    /// Frame lateness by receiver: 0 the streaming client, then each
    /// subscriber in the order of [`Target::subscribers`].
    pub lateness_ms: Vec<Vec<f64>>,
    /// Per frame, how much later the second subscriber got it than the
    /// first (with two: across nodes against on the session's own).
    pub added_ms: Vec<f64>,
    pub send_late_ms: Vec<f64>,
    pub frames: u64,
    pub errors: usize,
}

impl Tally {
    /// Every receiver's lateness, pooled and sorted.
    fn pooled_ms(&self) -> Vec<f64> {
        let mut all: Vec<f64> = self.lateness_ms.iter().flatten().copied().collect();
        all.sort_by(f64::total_cmp);
        all
    }
}

/// Reads a session's messages until the close: each frame's `seq` and
/// arrival (seconds after `t0`), and the errors and `dropped` notices.
async fn receive<S>(mut ws: S, t0: Instant) -> (Vec<(u64, f64)>, usize)
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let mut arrivals = Vec::new();
    let mut errors = 0;
    while let Some(m) = ws.next().await {
        match m {
            Ok(Message::Text(t)) => {
                if let Some(seq) = frame_seq(&t) {
                    arrivals.push((seq, t0.elapsed().as_secs_f64()));
                } else if t.starts_with(r#"{"type":"error""#)
                    || t.starts_with(r#"{"type":"dropped""#)
                {
                    errors += 1;
                }
            }
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    (arrivals, errors)
}

/// Counts one session's receivers into `tally` (`received[0]` the stream's,
/// then the subscribers').
fn count(tally: &Mutex<Tally>, received: Vec<(Vec<(u64, f64)>, usize)>, latency_s: f64) {
    let mut t = tally.lock().unwrap_or_else(|p| p.into_inner());
    if t.lateness_ms.len() < received.len() {
        t.lateness_ms.resize(received.len(), Vec::new());
    }
    if let [_, first, second] = &received[..] {
        let on_first: std::collections::HashMap<u64, f64> = first.0.iter().copied().collect();
        let added = second
            .0
            .iter()
            .filter_map(|(seq, at)| Some((at - on_first.get(seq)?) * 1e3));
        t.added_ms.extend(added);
    }
    for (i, (arrivals, errors)) in received.into_iter().enumerate() {
        t.frames += arrivals.len() as u64;
        t.errors += errors;
        let lateness = arrivals
            .iter()
            .map(|&(seq, at)| ((at - frame_centre_s(seq) - latency_s) * 1e3).max(0.0));
        t.lateness_ms[i].extend(lateness);
    }
}

/// A WebSocket client with Nagle's algorithm off, as a real-time client
/// would have it, and a read buffer of 4 KiB (tungstenite's 128 KiB
/// default is zero-filled before every read: the generator would cost more
/// than the server).
async fn connect(
    url: String,
) -> tokio_tungstenite::tungstenite::Result<(
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
    tokio_tungstenite::tungstenite::handshake::client::Response,
)> {
    let config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
        .read_buffer_size(4 * 1024);
    tokio_tungstenite::connect_async_with_config(url, Some(config), true).await
}

/// A WebSocket request for `url` with the bearer token in the
/// `Authorization` header.
pub(crate) fn request_with_token(
    url: &str,
    token: &str,
) -> tokio_tungstenite::tungstenite::Result<
    tokio_tungstenite::tungstenite::handshake::client::Request,
> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut request = url.into_client_request()?;
    let bearer = format!("Bearer {token}").parse().map_err(
        |e: tokio_tungstenite::tungstenite::http::header::InvalidHeaderValue| {
            tokio_tungstenite::tungstenite::Error::HttpFormat(e.into())
        },
    )?;
    request.headers_mut().insert("authorization", bearer);
    Ok(request)
}

/// [`connect`] with the bearer token in the `Authorization` header.
pub(crate) async fn connect_with_token(
    url: &str,
    token: &str,
) -> tokio_tungstenite::tungstenite::Result<
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
> {
    let config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
        .read_buffer_size(4 * 1024);
    let request = request_with_token(url, token)?;
    Ok(
        tokio_tungstenite::connect_async_with_config(request, Some(config), true)
            .await?
            .0,
    )
}

/// `seconds` of the synthetic corpus's speech as 16 kHz s16le.
pub(crate) fn speech_s16le(seconds: f64) -> Bytes {
    let speech = synthesise(seconds, &Voice::default(), &[], 1).samples;
    Bytes::from(
        speech
            .iter()
            .flat_map(|&s| ((s.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes())
            .collect::<Vec<u8>>(),
    )
}

/// One streaming client to `target.stream` and a subscriber to its session
/// on each of `target.subscribers`.
async fn session(
    target: Arc<Target>,
    audio: Bytes,
    phase: Duration,
    offset_bytes: usize,
    seconds: f64,
    tally: Arc<Mutex<Tally>>,
) {
    let fail =
        |tally: &Arc<Mutex<Tally>>| tally.lock().unwrap_or_else(|p| p.into_inner()).errors += 1;
    tokio::time::sleep(phase).await;
    let Ok((mut ws, _)) = connect(format!("ws://{}/v1/stream", target.stream)).await else {
        return fail(&tally);
    };
    let start = r#"{"type":"start","sample_rate":16000,"format":"s16le","channels":1,"pace":"realtime","lag_ms":250}"#;
    if ws.send(Message::Text(start.into())).await.is_err() {
        return fail(&tally);
    }
    let session: serde_json::Value = match ws.next().await {
        Some(Ok(Message::Text(t))) => serde_json::from_str(&t).unwrap_or_default(),
        _ => return fail(&tally),
    };
    let (Some(id), Some(latency_ms)) = (session["id"].as_str(), session["latency_ms"].as_f64())
    else {
        return fail(&tally);
    };
    let mut subscribers = Vec::new();
    for addr in &target.subscribers {
        let Ok((mut sub, _)) = connect(format!("ws://{addr}/v1/sessions/{id}/frames")).await else {
            return fail(&tally);
        };
        if !matches!(sub.next().await, Some(Ok(Message::Text(_)))) {
            return fail(&tally);
        }
        subscribers.push(sub);
    }
    let chunk_bytes = RATE_HZ * 2 * CHUNK_MS as usize / 1000;
    let chunks = (seconds * 1000.0 / CHUNK_MS as f64) as usize;
    let (mut sink, stream) = ws.split();
    let mut at = offset_bytes - offset_bytes % chunk_bytes;
    let mut next_chunk = || {
        if at + chunk_bytes > audio.len() {
            at = 0;
        }
        at += chunk_bytes;
        Message::Binary(audio.slice(at - chunk_bytes..at))
    };
    if sink.send(next_chunk()).await.is_err() {
        return fail(&tally);
    }
    // T0 is when the first chunk has left, as the server's clock starts
    // when it arrives: a clock read before the send also counted this
    // thread's own delay in sending it, as lateness of every frame.
    let t0 = Instant::now();
    let latency_s = latency_ms / 1000.0;
    let owner = tokio::spawn(receive(stream, t0));
    let readers: Vec<_> = subscribers
        .into_iter()
        .map(|sub| tokio::spawn(receive(sub, t0)))
        .collect();
    let period = Duration::from_millis(CHUNK_MS);
    let mut tick = tokio::time::interval_at(t0 + period, period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut send_late_ms = Vec::with_capacity(chunks);
    for _ in 1..chunks {
        let due = tick.tick().await;
        if sink.send(next_chunk()).await.is_err() {
            return fail(&tally);
        }
        send_late_ms.push(due.elapsed().as_secs_f64() * 1e3);
    }
    tally
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .send_late_ms
        .extend(send_late_ms);
    let _ = sink.send(Message::Text(r#"{"type":"stop"}"#.into())).await;
    let mut received = vec![owner.await.unwrap_or_default()];
    for r in readers {
        received.push(r.await.unwrap_or_default());
    }
    count(&tally, received, latency_s);
}

/// Whether a majority of `runs` passed.
fn majority_passed(runs: &[&LoadRun]) -> bool {
    2 * runs.iter().filter(|s| s.passed()).count() > runs.len()
}

/// The largest session count up to which every count in `runs` is
/// sustained (a majority of its runs passed); `None` if the smallest is not.
pub fn largest_sustained(runs: &[LoadRun]) -> Option<usize> {
    let mut counts: Vec<usize> = runs.iter().map(|s| s.sessions).collect();
    counts.sort_unstable();
    counts.dedup();
    counts
        .into_iter()
        .map_while(|n| {
            let this_count: Vec<&LoadRun> = runs.iter().filter(|s| s.sessions == n).collect();
            majority_passed(&this_count).then_some(n)
        })
        .last()
}

/// Where a run's clients connect: the streams to one server, a subscriber
/// to each session on each of `subscribers` (servers' `ADDR:PORT`).
pub(crate) struct Target {
    pub stream: String,
    pub subscribers: Vec<String>,
}

/// What [`measure`] saw of a run.
pub(crate) struct Measured {
    pub tally: Tally,
    /// CPU of each of the processes measured in the steady state, percent
    /// of one core.
    pub cpu_pct: Vec<f64>,
    /// Resident memory of each, KiB, at the end of the steady state.
    pub rss_kib: Vec<u64>,
    /// The load generator's CPU, percent of one core.
    pub client_cpu_pct: f64,
}

/// Runs `n` sessions for `seconds` against `target` (run number `run` of
/// this count), measuring the processes `pids` in the steady state: from
/// when every session has started to before any stops.
pub(crate) async fn measure(
    target: Target,
    pids: &[String],
    audio: &Bytes,
    n: usize,
    run: usize,
    seconds: f64,
) -> Measured {
    let target = Arc::new(target);
    let tally = Arc::new(Mutex::new(Tally::default()));
    // Each run its own phases and offsets.
    let mut rng = SeededRng::new(n as u64 ^ ((run as u64) << 32));
    let mut next = || rng.next_u64();
    let tasks: Vec<_> = (0..n)
        .map(|_| {
            let phase = Duration::from_micros(next() % 1_000_000);
            let offset = (next() as usize) % audio.len();
            tokio::spawn(session(
                target.clone(),
                audio.clone(),
                phase,
                offset,
                seconds,
                tally.clone(),
            ))
        })
        .collect();
    tokio::time::sleep(Duration::from_secs_f64(1.5)).await;
    let cpu = || pids.iter().map(|p| cpu_ticks(p)).collect::<Vec<_>>();
    let (cpu0, self0, t0) = (cpu(), cpu_ticks("self"), std::time::Instant::now());
    let window = (seconds - 1.0).max(0.5);
    tokio::time::sleep(Duration::from_secs_f64(window)).await;
    let (cpu1, self1, wall) = (cpu(), cpu_ticks("self"), t0.elapsed().as_secs_f64());
    let rss_kib = pids.iter().map(|p| rss_kib(p)).collect();
    for t in tasks {
        let _ = t.await;
    }
    let pct = |a: u64, b: u64| 100.0 * b.saturating_sub(a) as f64 / TICKS_PER_S / wall;
    let mut tally = std::mem::take(&mut *tally.lock().unwrap_or_else(|p| p.into_inner()));
    tally.send_late_ms.sort_by(f64::total_cmp);
    tally.added_ms.sort_by(f64::total_cmp);
    for l in &mut tally.lateness_ms {
        l.sort_by(f64::total_cmp);
    }
    Measured {
        tally,
        cpu_pct: cpu0.iter().zip(&cpu1).map(|(&a, &b)| pct(a, b)).collect(),
        rss_kib,
        client_cpu_pct: pct(self0, self1),
    }
}

impl LoadRun {
    /// A run's figures from what [`measure`] saw, with `receivers` clients
    /// per session (the stream and its subscribers); the server is the
    /// first process measured, its memory above `rss_idle_kib`.
    pub(crate) fn of(
        m: &Measured,
        n: usize,
        run: usize,
        seconds: f64,
        receivers: usize,
        rss_idle_kib: u64,
    ) -> LoadRun {
        let lateness = m.tally.pooled_ms();
        LoadRun {
            sessions: n,
            run,
            frames_expected: (receivers * n) as u64 * frames_in(seconds),
            frames_received: m.tally.frames,
            lateness_p50_ms: percentile(&lateness, 50.0),
            lateness_p99_ms: percentile(&lateness, 99.0),
            lateness_max_ms: lateness.last().copied().unwrap_or(f64::NAN),
            server_cpu_pct_per_session: m.cpu_pct[0] / n as f64,
            server_rss_kib_per_session: m.rss_kib[0].saturating_sub(rss_idle_kib) as f64 / n as f64,
            client_cpu_pct: m.client_cpu_pct,
            client_send_late_p99_ms: percentile(&m.tally.send_late_ms, 99.0),
            errors: m.tally.errors,
            vmc_datagrams: None,
        }
    }
}

/// Runs `n` sessions for `seconds` against `server`: run number `run` of
/// this count.
async fn run_sessions(
    server: &ServerProcess,
    rss_idle_kib: u64,
    audio: &Bytes,
    n: usize,
    run: usize,
    seconds: f64,
    vmc: Option<&VmcCounter>,
) -> LoadRun {
    let vmc_before = vmc.map(|v| v.received.load(Ordering::Relaxed));
    let target = Target {
        stream: server.addr.clone(),
        subscribers: vec![server.addr.clone()],
    };
    let measured = measure(target, &[server.pid()], audio, n, run, seconds).await;
    // The last datagrams left with the last frames; loopback delivers them
    // within this.
    if vmc.is_some() {
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let mut load = LoadRun::of(&measured, n, run, seconds, 2, rss_idle_kib);
    load.vmc_datagrams = vmc
        .zip(vmc_before)
        .map(|(v, before)| v.received.load(Ordering::Relaxed) - before);
    load
}

/// `gestus bench load`: checks the flags and runs [`run_load`] against this
/// executable.
/// `gestus bench load` on one server.
pub fn load(sessions: &[usize], seconds: f64, repeats: usize, vmc: bool) -> anyhow::Result<()> {
    check_flags(sessions, seconds, repeats)?;
    let exe = std::env::current_exe().context("cannot find the gestus executable")?;
    run_load(&exe, sessions, seconds, repeats, vmc)?;
    Ok(())
}

/// The checks of `bench load`'s flags.
pub(crate) fn check_flags(sessions: &[usize], seconds: f64, repeats: usize) -> anyhow::Result<()> {
    if sessions.is_empty()
        || sessions.contains(&0)
        || seconds.is_nan()
        || seconds < 2.0
        || repeats == 0
    {
        anyhow::bail!(
            "bench load: --sessions takes counts ≥ 1, --seconds at least 2, --repeats at least 1"
        );
    }
    Ok(())
}

/// Runs each session count `repeats` times, in order, printing each run,
/// until a count is not sustained (no larger count can then be the
/// answer); returns every run. `vmc`: every session also sends VMC.
pub fn run_load(
    exe: &Path,
    sessions: &[usize],
    seconds: f64,
    repeats: usize,
    vmc: bool,
) -> Result<Vec<LoadRun>, BenchError> {
    let repeats = repeats.max(1);
    let max = sessions.iter().copied().max().unwrap_or(1);
    let counter = if vmc { Some(VmcCounter::bind()?) } else { None };
    let vmc_args = match &counter {
        Some(c) => vec!["--vmc".to_string(), c.addr.to_string()],
        None => Vec::new(),
    };
    let server = spawn_server(
        exe,
        &vmc_args,
        &[("GESTUS_MAX_SESSIONS", max.max(1).to_string())],
    )?;
    let audio = speech_s16le(10.0);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let with_vmc = match &counter {
        Some(c) => format!(", every frame also sent as VMC to {}", c.addr),
        None => String::new(),
    };
    println!(
        "load: realtime sessions of 16 kHz speech in {CHUNK_MS} ms chunks, lag 250 ms, one subscriber each{with_vmc}, {seconds} s per run, {repeats} runs per session count; server {}",
        server.addr
    );
    let vmc_column = if vmc {
        " | VMC datagrams received/frames"
    } else {
        ""
    };
    println!("sessions | run | frames received/expected | lateness p50 / p99 / max (ms) | server CPU per session (% of a core) | server RSS per session (KiB) | load generator CPU (%) | generator send lateness p99 (ms) | errors | passed{vmc_column}");
    // Before any session: the allocator keeps what a run frees, so a
    // baseline taken between runs would hide the memory of the sessions.
    let rss_idle_kib = rss_kib(&server.pid());
    let mut runs = Vec::new();
    for &n in sessions {
        for run in 1..=repeats {
            let s = runtime.block_on(run_sessions(
                &server,
                rss_idle_kib,
                &audio,
                n,
                run,
                seconds,
                counter.as_ref(),
            ));
            let vmc_cell = match s.vmc_datagrams {
                Some(d) => format!(" | {d}/{}", s.frames_expected / 2),
                None => String::new(),
            };
            println!(
                "{:>8} | {:>3} | {:>10}/{:<10} | {:>6.2} / {:>7.2} / {:>8.2} | {:>6.2} | {:>8.0} | {:>6.1} | {:>6.2} | {} | {}{vmc_cell}",
                s.sessions,
                s.run,
                s.frames_received,
                s.frames_expected,
                s.lateness_p50_ms,
                s.lateness_p99_ms,
                s.lateness_max_ms,
                s.server_cpu_pct_per_session,
                s.server_rss_kib_per_session,
                s.client_cpu_pct,
                s.client_send_late_p99_ms,
                s.errors,
                if s.passed() { "yes" } else { "no" }
            );
            runs.push(s);
        }
        if !count_sustained(&runs, n) {
            break;
        }
    }
    print_sustained(&runs, repeats, "");
    Ok(runs)
}

/// Whether count `n` is sustained by its runs so far (a majority passed).
pub(crate) fn count_sustained(runs: &[LoadRun], n: usize) -> bool {
    let this_count: Vec<&LoadRun> = runs.iter().filter(|s| s.sessions == n).collect();
    majority_passed(&this_count)
}

/// Prints the largest sustained count of `runs` (`at`: where, e.g. " at
/// all three receivers").
pub(crate) fn print_sustained(runs: &[LoadRun], repeats: usize, at: &str) {
    let majority = repeats / 2 + 1;
    let rule = format!("p99 lateness < {LATENESS_TARGET_MS} ms{at}, every frame delivered");
    match largest_sustained(runs) {
        Some(n) => println!("largest sustained: {n} sessions (every count up to it passed in at least {majority} of its {repeats} runs: {rule})"),
        None => println!("no session count sustained (passed in at least {majority} of {repeats} runs: {rule})"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(sessions: usize, run: usize, p99_ms: f64) -> LoadRun {
        LoadRun {
            sessions,
            run,
            frames_expected: 80,
            frames_received: 80,
            lateness_p50_ms: 1.0,
            lateness_p99_ms: p99_ms,
            lateness_max_ms: p99_ms,
            server_cpu_pct_per_session: 0.2,
            server_rss_kib_per_session: 20.0,
            client_cpu_pct: 30.0,
            client_send_late_p99_ms: 2.0,
            errors: 0,
            vmc_datagrams: None,
        }
    }

    #[test]
    fn a_count_is_sustained_when_most_of_its_runs_pass() {
        let runs = [
            run(100, 1, 3.0),
            run(100, 2, 80.0),
            run(100, 3, 3.0),
            run(200, 1, 4.0),
            run(200, 2, 12.0),
            run(200, 3, 11.0),
        ];
        assert_eq!(largest_sustained(&runs), Some(100));
    }

    #[test]
    fn a_count_that_passes_above_one_that_fails_does_not_count() {
        let runs = [run(100, 1, 3.0), run(200, 1, 30.0), run(300, 1, 4.0)];
        assert_eq!(largest_sustained(&runs), Some(100));
        assert_eq!(largest_sustained(&runs[1..]), None);
    }

    #[test]
    fn a_lost_frame_or_an_error_fails_a_run() {
        let mut lost = run(100, 1, 3.0);
        lost.frames_received -= 1;
        let mut error = run(100, 2, 3.0);
        error.errors = 1;
        assert!(run(100, 3, 3.0).passed());
        assert!(!lost.passed() && !error.passed());
        assert_eq!(largest_sustained(&[lost, error, run(100, 3, 3.0)]), None);
        // An even split is not a majority.
        assert_eq!(
            largest_sustained(&[run(100, 1, 3.0), run(100, 2, 20.0)]),
            None
        );
    }
}
