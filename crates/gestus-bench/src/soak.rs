//! `gestus bench soak`: a `gestus serve` child under hours-long churn, to
//! show that it stays up with flat memory and no leaked descriptors.
//!
//! `--sessions` slots each run `realtime` sessions back to back (16 kHz
//! speech in 20 ms chunks, 10–90 s each, the token on). Of the sessions,
//! [`DROP_FRACTION`] vanish mid-stream: the client drops its TCP connection
//! without a close frame. Each session has one witness subscriber that
//! reads everything; others join at random and leave after 1–20 s (half
//! with a close frame, half by dropping the connection), and
//! [`STALL_FRACTION`] of the sessions get a subscriber that never reads.
//!
//! Every `--sample-s` it prints the server's resident memory and open file
//! descriptors (from `/proc`) and its live sessions and subscribers (from
//! `/metrics`). At the end: every finished session's frames, its witness's,
//! the errors by code (the server's `/metrics` and what clients were
//! sent), and the two checks: memory after the warm-up (the first
//! [`WARM_UP_S`], or a third of a shorter run) grows less than
//! [`MAX_GROWTH_PCT`] % by the end, and the descriptors come back to the
//! idle server's count once the clients are gone. `--svg` draws the curves.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use futures_util::{SinkExt, StreamExt};
use plotters::prelude::*;
use tokio::time::Instant;
use tokio_tungstenite::tungstenite::Bytes;
use tokio_tungstenite::tungstenite::Message;

use crate::load::{
    connect_with_token, frame_seq, http_get, request_with_token, spawn_server, speech_s16le,
    ServerProcess,
};
use crate::procfs::rss_kib;
use gestus_core::clock::frames_in;
use gestus_core::rng::SeededRng;

/// Sessions whose client vanishes mid-stream.
pub const DROP_FRACTION: f64 = 0.1;
/// Sessions that get a subscriber that never reads.
pub const STALL_FRACTION: f64 = 0.1;
/// Warm-up before memory is compared, seconds (a third of shorter runs).
pub const WARM_UP_S: f64 = 300.0;
/// Largest memory growth after the warm-up that passes, percent.
pub const MAX_GROWTH_PCT: f64 = 5.0;
const CHUNK_MS: u64 = 20;
const CHUNK_BYTES: usize = 16_000 * 2 * CHUNK_MS as usize / 1000;
/// How long the descriptors may take to come back after the clients stop.
const SETTLE: Duration = Duration::from_secs(60);

/// What `gestus bench soak` was asked for.
#[derive(Clone, Debug, clap::Args)]
pub struct SoakOptions {
    /// Minutes of churn.
    #[arg(long, default_value_t = 30.0)]
    pub minutes: f64,
    /// Sessions live at once (one slot each, sessions back to back).
    #[arg(long, default_value_t = 100)]
    pub sessions: usize,
    /// Seconds between samples of the server.
    #[arg(long, default_value_t = 10.0)]
    pub sample_s: f64,
    /// Draw the curves into this SVG.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Seed of the churn.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// One sample of the server.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub t_s: f64,
    pub rss_kib: u64,
    pub fds: usize,
    pub sessions: u64,
    pub subscribers: u64,
}

/// What the clients saw.
#[derive(Default, Debug)]
struct Tally {
    sessions_started: u64,
    /// Ran to `end` with every frame, at the client and at its witness.
    sessions_complete: u64,
    /// Ran to `end` but a frame was missing (its id, frames, expected).
    sessions_incomplete: Vec<(String, u64, u64)>,
    sessions_dropped: u64,
    /// Sessions that could not be opened, or broke off otherwise.
    sessions_failed: u64,
    subscribers_joined: u64,
    stalled_subscribers: u64,
    /// `error` codes, and `dropped` notices, sent to clients.
    client_errors: BTreeMap<String, u64>,
}

/// The run's figures.
#[derive(Debug)]
pub struct SoakReport {
    pub samples: Vec<Sample>,
    pub fds_idle: usize,
    pub fds_after: usize,
    pub rss_after_warm_up_kib: u64,
    pub rss_end_kib: u64,
    pub warm_up_s: f64,
    pub sessions_started: u64,
    pub sessions_complete: u64,
    pub sessions_incomplete: usize,
    pub sessions_dropped: u64,
    pub sessions_failed: u64,
    pub subscribers_joined: u64,
    pub stalled_subscribers: u64,
    pub server_errors: BTreeMap<String, u64>,
    pub client_errors: BTreeMap<String, u64>,
}

impl SoakReport {
    /// Memory growth after the warm-up, percent.
    pub fn growth_pct(&self) -> f64 {
        100.0 * (self.rss_end_kib as f64 - self.rss_after_warm_up_kib as f64)
            / self.rss_after_warm_up_kib.max(1) as f64
    }

    /// The checks: memory, descriptors, every finished session whole.
    pub fn passed(&self) -> bool {
        self.growth_pct() < MAX_GROWTH_PCT
            && self.fds_after <= self.fds_idle
            && self.sessions_incomplete == 0
            && self.sessions_failed == 0
            && self.sessions_complete > 0
    }
}

/// `gestus bench soak`: checks the options, runs [`run_soak`] against this
/// executable, prints the report and fails if a check fails.
pub fn soak(options: &SoakOptions) -> anyhow::Result<()> {
    let valid = options.minutes > 0.0 && options.sessions > 0 && options.sample_s >= 0.1;
    if !valid {
        anyhow::bail!("bench soak: --minutes > 0, --sessions ≥ 1 and --sample-s ≥ 0.1");
    }
    let exe = std::env::current_exe().context("cannot find the gestus executable")?;
    let report = run_soak(&exe, options)?;
    if let Some(path) = &options.svg {
        plot(&report, path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        println!("curves: {}", path.display());
    }
    if !report.passed() {
        anyhow::bail!("bench soak: a check failed (see above)");
    }
    Ok(())
}

/// Runs the soak (module doc) and prints as it goes.
pub fn run_soak(exe: &Path, options: &SoakOptions) -> anyhow::Result<SoakReport> {
    let token = format!("soak-{:016x}", SeededRng::new(options.seed).next_u64());
    let server = spawn_server(
        exe,
        &[],
        &[
            ("GESTUS_MAX_SESSIONS", (4 * options.sessions).to_string()),
            ("GESTUS_TOKEN", token.clone()),
        ],
    )?;
    let pid = server.pid();
    let audio = speech_s16le(30.0);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let run_s = options.minutes * 60.0;
    let warm_up_s = WARM_UP_S.min(run_s / 3.0);
    println!(
        "soak: {} slots of realtime sessions (10–90 s of 16 kHz speech each, {:.0} % dropped mid-stream without a close frame), a witness subscriber each, others joining and leaving at random, {:.0} % with a stalled subscriber, the token on; {:.1} min; server {}",
        options.sessions,
        DROP_FRACTION * 100.0,
        STALL_FRACTION * 100.0,
        options.minutes,
        server.addr
    );
    let fds_idle = fd_count(&pid);
    println!(
        "idle server: {} MiB resident, {fds_idle} open descriptors",
        rss_kib(&pid) / 1024
    );
    println!("t (s) | resident (MiB) | descriptors | sessions | subscribers");
    let tally = Arc::new(Mutex::new(Tally::default()));
    let samples = runtime.block_on(async {
        let deadline = Instant::now() + Duration::from_secs_f64(run_s);
        let slots: Vec<_> = (0..options.sessions)
            .map(|slot| {
                tokio::spawn(run_slot(
                    server.addr.clone(),
                    token.clone(),
                    audio.clone(),
                    options.seed ^ (slot as u64) << 20,
                    deadline,
                    tally.clone(),
                ))
            })
            .collect();
        let samples = sample_until(&server, &pid, options.sample_s, deadline).await;
        for s in slots {
            let _ = s.await;
        }
        samples
    });
    // The last connections' ends reach the server; the stalled ones are
    // found out by a failed write or the ping timeout.
    let settle = std::time::Instant::now();
    let mut fds_after = fd_count(&pid);
    while fds_after > fds_idle && settle.elapsed() < SETTLE {
        std::thread::sleep(Duration::from_millis(500));
        fds_after = fd_count(&pid);
    }
    let server_errors = runtime.block_on(server_errors(&server.addr));
    let tally = std::mem::take(&mut *tally.lock().unwrap_or_else(|p| p.into_inner()));
    let mean = |s: &[Sample]| s.iter().map(|s| s.rss_kib).sum::<u64>() / s.len().max(1) as u64;
    let after_warm_up: Vec<Sample> = samples
        .iter()
        .filter(|s| s.t_s >= warm_up_s)
        .take(3)
        .copied()
        .collect();
    let end = &samples[samples.len().saturating_sub(3)..];
    let report = SoakReport {
        fds_idle,
        fds_after,
        rss_after_warm_up_kib: mean(&after_warm_up),
        rss_end_kib: mean(end),
        warm_up_s,
        sessions_started: tally.sessions_started,
        sessions_complete: tally.sessions_complete,
        sessions_incomplete: tally.sessions_incomplete.len(),
        sessions_dropped: tally.sessions_dropped,
        sessions_failed: tally.sessions_failed,
        subscribers_joined: tally.subscribers_joined,
        stalled_subscribers: tally.stalled_subscribers,
        server_errors,
        client_errors: tally.client_errors,
        samples,
    };
    for (id, got, expected) in &tally.sessions_incomplete {
        println!("incomplete: session {id}: {got} of {expected} frames");
    }
    print_report(&report);
    Ok(report)
}

fn print_report(r: &SoakReport) {
    println!(
        "sessions: {} started, {} finished with every frame (client and witness), {} finished with frames missing, {} dropped mid-stream by design, {} failed",
        r.sessions_started, r.sessions_complete, r.sessions_incomplete, r.sessions_dropped, r.sessions_failed
    );
    println!(
        "subscribers: {} joined at random, {} stalled",
        r.subscribers_joined, r.stalled_subscribers
    );
    println!("errors by code, server (/metrics): {:?}", r.server_errors);
    println!(
        "errors by code and dropped notices, clients: {:?}",
        r.client_errors
    );
    println!(
        "memory: {:.1} MiB after the {:.0} s warm-up, {:.1} MiB at the end: {:+.2} % (pass: < {MAX_GROWTH_PCT} %)",
        r.rss_after_warm_up_kib as f64 / 1024.0,
        r.warm_up_s,
        r.rss_end_kib as f64 / 1024.0,
        r.growth_pct()
    );
    println!(
        "descriptors: {} idle, {} after the clients left (pass: back to the idle count)",
        r.fds_idle, r.fds_after
    );
    println!("passed: {}", if r.passed() { "yes" } else { "no" });
}

/// Open file descriptors of process `pid`.
fn fd_count(pid: &str) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// Samples the server every `period_s` until `deadline`, printing each.
async fn sample_until(
    server: &ServerProcess,
    pid: &str,
    period_s: f64,
    deadline: Instant,
) -> Vec<Sample> {
    let t0 = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(period_s));
    let mut samples = Vec::new();
    loop {
        let at = tick.tick().await;
        if at >= deadline {
            break;
        }
        let metrics = http_get(&server.addr, "/metrics").await.unwrap_or_default();
        let s = Sample {
            t_s: t0.elapsed().as_secs_f64(),
            rss_kib: rss_kib(pid),
            fds: fd_count(pid),
            sessions: metric(&metrics, "gestus_sessions"),
            subscribers: metric(&metrics, "gestus_subscribers"),
        };
        println!(
            "{:>7.0} | {:>8.1} | {:>5} | {:>5} | {:>5}",
            s.t_s,
            s.rss_kib as f64 / 1024.0,
            s.fds,
            s.sessions,
            s.subscribers
        );
        samples.push(s);
    }
    samples
}

/// A metric's value from Prometheus text (0 if absent).
fn metric(text: &str, name: &str) -> u64 {
    text.lines()
        .find_map(|l| {
            l.strip_prefix(name)?
                .strip_prefix(' ')?
                .trim()
                .parse::<f64>()
                .ok()
        })
        .map_or(0, |v| v as u64)
}

/// `gestus_errors_total{code="…"} N` lines of `/metrics`.
async fn server_errors(addr: &str) -> BTreeMap<String, u64> {
    let text = http_get(addr, "/metrics").await.unwrap_or_default();
    text.lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("gestus_errors_total{code=\"")?;
            let (code, value) = rest.split_once("\"} ")?;
            Some((code.to_string(), value.trim().parse::<f64>().ok()? as u64))
        })
        .collect()
}

/// One slot: sessions back to back until `deadline`.
async fn run_slot(
    addr: String,
    token: String,
    audio: Bytes,
    seed: u64,
    deadline: Instant,
    tally: Arc<Mutex<Tally>>,
) {
    let mut rng = SeededRng::new(seed);
    // Slots start spread over the first 5 s.
    tokio::time::sleep(Duration::from_millis(rng.next_u64() % 5000)).await;
    while Instant::now() + Duration::from_secs(10) < deadline {
        let left_s = (deadline - Instant::now()).as_secs_f64();
        let seconds = (10.0 + rng.uniform() * 80.0).min(left_s - 1.0);
        let drop_at_s = (rng.uniform() < DROP_FRACTION).then(|| rng.uniform() * seconds);
        let stall = rng.uniform() < STALL_FRACTION;
        session(
            &addr, &token, &audio, &mut rng, seconds, drop_at_s, stall, &tally,
        )
        .await;
    }
}

fn lock(tally: &Mutex<Tally>) -> std::sync::MutexGuard<'_, Tally> {
    tally.lock().unwrap_or_else(|p| p.into_inner())
}

/// What a reader of a session's messages saw.
#[derive(Default)]
struct Seen {
    frames: u64,
    ended: bool,
}

/// Reads messages until the close, counting frames and noting errors.
async fn read<S>(mut ws: S, tally: Arc<Mutex<Tally>>) -> Seen
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let mut seen = Seen::default();
    while let Some(Ok(m)) = ws.next().await {
        let Message::Text(t) = m else { continue };
        if frame_seq(&t).is_some() {
            seen.frames += 1;
        } else if t.starts_with(r#"{"type":"end""#) {
            seen.ended = true;
        } else if let Some(rest) = t.strip_prefix(r#"{"type":"error","code":""#) {
            let code = rest.split('"').next().unwrap_or("?").to_string();
            *lock(&tally).client_errors.entry(code).or_default() += 1;
        } else if t.starts_with(r#"{"type":"dropped""#) {
            *lock(&tally)
                .client_errors
                .entry("dropped".into())
                .or_default() += 1;
        }
    }
    seen
}

/// One session: the client streams `seconds` of audio (or drops at
/// `drop_at_s`), its witness reads all, random subscribers come and go.
#[allow(clippy::too_many_arguments)]
async fn session(
    addr: &str,
    token: &str,
    audio: &Bytes,
    rng: &mut SeededRng,
    seconds: f64,
    drop_at_s: Option<f64>,
    stall: bool,
    tally: &Arc<Mutex<Tally>>,
) {
    let failed = || lock(tally).sessions_failed += 1;
    lock(tally).sessions_started += 1;
    let Ok(mut ws) = connect_with_token(&format!("ws://{addr}/v1/stream"), token).await else {
        return failed();
    };
    let start = r#"{"type":"start","sample_rate":16000,"format":"s16le","channels":1,"pace":"realtime","lag_ms":250}"#;
    if ws.send(Message::Text(start.into())).await.is_err() {
        return failed();
    }
    let id = match ws.next().await {
        Some(Ok(Message::Text(t))) => serde_json::from_str::<serde_json::Value>(&t)
            .ok()
            .and_then(|v| v["id"].as_str().map(str::to_string)),
        _ => None,
    };
    let Some(id) = id else { return failed() };
    let frames_url = format!("ws://{addr}/v1/sessions/{id}/frames");
    let Ok(mut witness) = connect_with_token(&frames_url, token).await else {
        return failed();
    };
    if !matches!(witness.next().await, Some(Ok(Message::Text(_)))) {
        return failed();
    }
    let witness = tokio::spawn(read(witness, tally.clone()));
    let stalled = if stall {
        lock(tally).stalled_subscribers += 1;
        stalled_subscriber(addr, &id, token).await
    } else {
        None
    };
    let (mut sink, stream) = ws.split();
    let owner = tokio::spawn(read(stream, tally.clone()));
    let chunks = (seconds * 1000.0 / CHUNK_MS as f64) as usize;
    let mut at = (rng.next_u64() as usize % (audio.len() / CHUNK_BYTES)) * CHUNK_BYTES;
    let period = Duration::from_millis(CHUNK_MS);
    let t0 = Instant::now();
    let mut tick = tokio::time::interval_at(t0, period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut visitors = Vec::new();
    for k in 0..chunks {
        tick.tick().await;
        if drop_at_s.is_some_and(|d| k as f64 * CHUNK_MS as f64 / 1000.0 >= d) {
            // Gone without a close frame: the TCP connection just ends.
            drop(sink);
            owner.abort();
            let _ = witness.await;
            lock(tally).sessions_dropped += 1;
            return;
        }
        if at + CHUNK_BYTES > audio.len() {
            at = 0;
        }
        if sink
            .send(Message::Binary(audio.slice(at..at + CHUNK_BYTES)))
            .await
            .is_err()
        {
            return failed();
        }
        at += CHUNK_BYTES;
        // About one visiting subscriber every 10 s of a session.
        if rng.next_u64().is_multiple_of(500) {
            lock(tally).subscribers_joined += 1;
            let stay = Duration::from_millis(1000 + rng.next_u64() % 19_000);
            let polite = rng.next_u64().is_multiple_of(2);
            visitors.push(tokio::spawn(visitor(
                frames_url.clone(),
                token.to_string(),
                stay,
                polite,
            )));
        }
    }
    let _ = sink.send(Message::Text(r#"{"type":"stop"}"#.into())).await;
    let (owner, witness) = (owner.await, witness.await);
    drop(stalled);
    for v in visitors {
        let _ = v.await;
    }
    let expected = frames_in(chunks as f64 * CHUNK_MS as f64 / 1000.0);
    match (owner, witness) {
        (Ok(o), Ok(w)) if o.ended && w.ended && o.frames == expected && w.frames == expected => {
            lock(tally).sessions_complete += 1;
        }
        (Ok(o), Ok(w)) if o.ended => {
            lock(tally)
                .sessions_incomplete
                .push((id, o.frames.min(w.frames), expected));
        }
        _ => failed(),
    }
}

/// A subscriber that reads for `stay`, then leaves: with a close frame if
/// `polite`, else by dropping the connection.
async fn visitor(url: String, token: String, stay: Duration, polite: bool) {
    let Ok(mut ws) = connect_with_token(&url, &token).await else {
        return;
    };
    let _ = tokio::time::timeout(stay, async { while let Some(Ok(_)) = ws.next().await {} }).await;
    if polite {
        let _ = ws.close(None).await;
    }
}

/// A subscriber whose socket has a tiny receive buffer and is never read.
async fn stalled_subscriber(
    addr: &str,
    id: &str,
    token: &str,
) -> Option<
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
> {
    let socket = tokio::net::TcpSocket::new_v4().ok()?;
    socket.set_recv_buffer_size(1024).ok()?;
    let tcp = socket.connect(addr.parse().ok()?).await.ok()?;
    let request =
        request_with_token(&format!("ws://{addr}/v1/sessions/{id}/frames"), token).ok()?;
    tokio_tungstenite::client_async(request, tokio_tungstenite::MaybeTlsStream::Plain(tcp))
        .await
        .ok()
        .map(|(ws, _)| ws)
}

/// The curves: resident memory, and descriptors with live sessions.
fn plot(r: &SoakReport, path: &Path) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let root = SVGBackend::new(path, (960, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(280);
    let minutes = |s: &Sample| s.t_s / 60.0;
    let t_max = r.samples.last().map_or(1.0, minutes).max(0.1);
    let rss_max = r.samples.iter().map(|s| s.rss_kib).max().unwrap_or(1) as f64 / 1024.0;
    let mut chart = ChartBuilder::on(&top)
        .caption(
            format!(
                "gestus serve under soak: resident memory ({:+.2} % after the warm-up)",
                r.growth_pct()
            ),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..rss_max * 1.15)?;
    chart
        .configure_mesh()
        .x_desc("minutes")
        .y_desc("resident (MiB)")
        .draw()?;
    chart.draw_series(LineSeries::new(
        r.samples
            .iter()
            .map(|s| (minutes(s), s.rss_kib as f64 / 1024.0)),
        BLUE.stroke_width(2),
    ))?;
    let warm = r.warm_up_s / 60.0;
    chart.draw_series(LineSeries::new(
        [(warm, 0.0), (warm, rss_max * 1.15)],
        BLACK.mix(0.4),
    ))?;
    let count_max = r
        .samples
        .iter()
        .map(|s| s.fds.max(s.sessions as usize).max(s.subscribers as usize))
        .max()
        .unwrap_or(1) as f64;
    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            format!(
                "open descriptors ({} idle, {} after), live sessions and subscribers",
                r.fds_idle, r.fds_after
            ),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..count_max * 1.15)?;
    chart
        .configure_mesh()
        .x_desc("minutes")
        .y_desc("count")
        .draw()?;
    type Series = (&'static str, RGBColor, fn(&Sample) -> f64);
    let series: [Series; 3] = [
        ("descriptors", RED, |s| s.fds as f64),
        ("sessions", GREEN, |s| s.sessions as f64),
        ("subscribers", MAGENTA, |s| s.subscribers as f64),
    ];
    for (name, colour, value) in series {
        chart
            .draw_series(LineSeries::new(
                r.samples.iter().map(|s| (minutes(s), value(s))),
                colour.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(())
}
