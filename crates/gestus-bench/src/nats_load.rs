//! `gestus bench load --nodes 2`: the load benchmark across a cluster of
//! two nodes (`serve --nats`, `src/server/nats.rs`) and a local
//! `nats-server` (JetStream on; Debian's package), all on this machine.
//! Each realtime session streams into node `a` and has two subscribers:
//! one on `a` itself and one on `b`, whose frames cross through NATS. A
//! single server beside them (no `--nats`) runs the same sessions with one
//! subscriber each, run for run, as the baseline of the CPU figures.
//!
//! Per run: the frames each receiver got and their lateness (as `bench
//! load` measures it), the latency the NATS hop adds (per frame, the
//! arrival on `b` minus the arrival on `a`, p50 and p99), and CPU per
//! session of `a`, of the baseline, of `b` and of `nats-server`; `a` minus
//! the baseline is what publishing every message to NATS costs (the
//! directory's heartbeat included). A run passes as in `bench load`: every
//! frame to every receiver, p99 lateness (all receivers pooled) under
//! [`LATENESS_TARGET_MS`](crate::load::LATENESS_TARGET_MS), no error; the largest sustained count likewise.
//!
//! Every process shares this machine's cores with the load generator, so
//! the counts sustained are the cluster's on one machine, not two
//! machines' worth: the figures to read are the added latency and the cost
//! per session, which do not depend on it.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::Context;

use crate::load::{
    check_flags, count_sustained, http_get, measure, print_sustained, spawn_server, speech_s16le,
    BenchError, LoadRun, ServerProcess, Target,
};
use crate::procfs::rss_kib;
use gestus_train::eval::stats::percentile;

/// A `nats-server -js` on a free loopback port with its store in a
/// temporary directory; killed when dropped.
struct NatsProcess {
    child: Child,
    port: u16,
    /// JetStream's store, removed on drop.
    store: std::path::PathBuf,
}

impl NatsProcess {
    fn start() -> Result<NatsProcess, BenchError> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let store =
            std::env::temp_dir().join(format!("gestus-bench-nats-{}-{port}", std::process::id()));
        std::fs::create_dir_all(&store)?;
        let child = Command::new("nats-server")
            .args(["-a", "127.0.0.1", "-p", &port.to_string(), "-js", "-sd"])
            .arg(&store)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|source| BenchError::Spawn {
                exe: "nats-server (Debian's package nats-server)".into(),
                source,
            })?;
        let nats = NatsProcess { child, port, store };
        wait_for(|| std::net::TcpStream::connect(("127.0.0.1", port)).is_ok())?;
        Ok(nats)
    }

    fn url(&self) -> String {
        format!("nats://127.0.0.1:{}", self.port)
    }

    fn pid(&self) -> String {
        self.child.id().to_string()
    }
}

impl Drop for NatsProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.store);
    }
}

/// Polls `ready` for up to 30 s.
fn wait_for(mut ready: impl FnMut() -> bool) -> Result<(), BenchError> {
    let started = std::time::Instant::now();
    while !ready() {
        if started.elapsed() > Duration::from_secs(30) {
            return Err(BenchError::NotReady);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// A cluster run's figures besides its [`LoadRun`] (whose server is `a`).
struct NatsRun {
    load: LoadRun,
    /// Lateness p50/p99 at the subscriber on `a` and at the one on `b`.
    local_ms: (f64, f64),
    remote_ms: (f64, f64),
    /// What the NATS hop added per frame, p50/p99.
    added_ms: (f64, f64),
    /// CPU per session, % of a core: `a`, the baseline, `b`, nats-server.
    cpu_a: f64,
    cpu_baseline: f64,
    cpu_b: f64,
    cpu_nats: f64,
}

fn p50_p99(sorted: &[f64]) -> (f64, f64) {
    (percentile(sorted, 50.0), percentile(sorted, 99.0))
}

/// `gestus bench load --nodes 2`: checks the flags and runs [`run`]
/// against this executable.
pub fn load(sessions: &[usize], seconds: f64, repeats: usize) -> anyhow::Result<()> {
    check_flags(sessions, seconds, repeats)?;
    let exe = std::env::current_exe().context("cannot find the gestus executable")?;
    run(&exe, sessions, seconds, repeats)?;
    Ok(())
}

/// Runs each session count `repeats` times against the cluster (and the
/// baseline), printing each run, until a count is not sustained.
pub fn run(
    exe: &Path,
    sessions: &[usize],
    seconds: f64,
    repeats: usize,
) -> Result<Vec<LoadRun>, BenchError> {
    let repeats = repeats.max(1);
    let max = sessions.iter().copied().max().unwrap_or(1).to_string();
    let nats = NatsProcess::start()?;
    let node = |name: &str| -> Result<ServerProcess, BenchError> {
        let args = ["--nats", &nats.url(), "--node", name].map(String::from);
        spawn_server(exe, &args, &[("GESTUS_MAX_SESSIONS", max.clone())])
    };
    let (a, b) = (node("a")?, node("b")?);
    let baseline = spawn_server(exe, &[], &[("GESTUS_MAX_SESSIONS", max.clone())])?;
    let audio = speech_s16le(10.0);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    // Both in the cluster's directory.
    let healthy = |addr: &str| {
        runtime
            .block_on(http_get(addr, "/healthz"))
            .is_ok_and(|b| b == "ok\n")
    };
    wait_for(|| healthy(&a.addr) && healthy(&b.addr))?;
    println!(
        "load --nodes 2: realtime sessions of 16 kHz speech, lag 250 ms, streamed into node a ({}), each with a subscriber on a and one on node b ({}) through nats-server ({}); baseline: the same sessions with one subscriber each on a single server ({}); {seconds} s per run, {repeats} runs per session count",
        a.addr, b.addr, nats.url(), baseline.addr
    );
    println!("sessions | run | frames received/expected | lateness p99 all (ms) | subscriber on a p50 / p99 (ms) | on b p50 / p99 (ms) | added by NATS p50 / p99 (ms) | CPU per session, % of a core: a / baseline / publishing (a - baseline) / b / nats-server | errors | passed");
    let idle = rss_kib(&a.pid());
    let pids = [a.pid(), b.pid(), nats.pid()];
    let mut runs = Vec::new();
    for &n in sessions {
        for run in 1..=repeats {
            let base_target = Target {
                stream: baseline.addr.clone(),
                subscribers: vec![baseline.addr.clone()],
            };
            let base = runtime.block_on(measure(
                base_target,
                &[baseline.pid()],
                &audio,
                n,
                run,
                seconds,
            ));
            let target = Target {
                stream: a.addr.clone(),
                subscribers: vec![a.addr.clone(), b.addr.clone()],
            };
            let m = runtime.block_on(measure(target, &pids, &audio, n, run, seconds));
            let per_session = |pct: f64| pct / n as f64;
            let lateness = |i: usize| {
                m.tally
                    .lateness_ms
                    .get(i)
                    .map_or((f64::NAN, f64::NAN), |l| p50_p99(l))
            };
            let r = NatsRun {
                load: LoadRun::of(&m, n, run, seconds, 3, idle),
                local_ms: lateness(1),
                remote_ms: lateness(2),
                added_ms: p50_p99(&m.tally.added_ms),
                cpu_a: per_session(m.cpu_pct[0]),
                cpu_baseline: per_session(base.cpu_pct[0]),
                cpu_b: per_session(m.cpu_pct[1]),
                cpu_nats: per_session(m.cpu_pct[2]),
            };
            println!(
                "{:>8} | {:>3} | {:>10}/{:<10} | {:>7.2} | {:>6.2} / {:>7.2} | {:>6.2} / {:>7.2} | {:>6.2} / {:>7.2} | {:.3} / {:.3} / {:.3} / {:.3} / {:.3} | {} | {}",
                n,
                run,
                r.load.frames_received,
                r.load.frames_expected,
                r.load.lateness_p99_ms,
                r.local_ms.0,
                r.local_ms.1,
                r.remote_ms.0,
                r.remote_ms.1,
                r.added_ms.0,
                r.added_ms.1,
                r.cpu_a,
                r.cpu_baseline,
                r.cpu_a - r.cpu_baseline,
                r.cpu_b,
                r.cpu_nats,
                r.load.errors,
                if r.load.passed() { "yes" } else { "no" }
            );
            runs.push(r.load);
        }
        if !count_sustained(&runs, n) {
            break;
        }
    }
    print_sustained(&runs, repeats, " at all three receivers");
    Ok(runs)
}
