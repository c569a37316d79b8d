//! The server's Prometheus metrics (prometheus-client), served as text at
//! `GET /metrics`. Every update is an atomic operation; nothing is
//! allocated on the frame path. Not a stage (no delay).
//!
//! Latency per stage of a frame's way out, as histograms:
//! `gestus_pipeline_chunk_seconds` (the synchronous pipeline on one PCM
//! message, in the session's thread), `gestus_frame_queue_seconds` (from
//! computed to picked up by the connection), `gestus_frame_send_seconds`
//! (writing one message to the socket), and `gestus_frame_lateness_seconds`
//! (a `realtime` frame leaving after its due time, 0 when on time).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::Registry;

use super::protocol::ErrorCode;

/// The metrics; cheap to share (`Arc`).
pub struct Metrics {
    registry: Registry,
    /// Open TCP connections, HTTP and WebSocket (`super::listen`).
    pub connections: Gauge,
    pub sessions: Gauge,
    pub sessions_opened: Counter,
    pub subscribers: Gauge,
    pub frames_out: Counter,
    pub messages_dropped: Counter,
    /// VMC datagrams sent and dropped (`super::vmc`); 0 with VMC off.
    pub vmc_datagrams_sent: Counter,
    pub vmc_datagrams_dropped: Counter,
    /// Sessions ended by a panic in their pipeline (`super::workers`).
    pub session_panics: Counter,
    errors: Family<Vec<(String, String)>, Counter>,
    /// Model reloads by `result`, `reloaded` or `refused`.
    reloads: Family<Vec<(String, String)>, Counter>,
    pub pipeline_chunk_seconds: Histogram,
    pub frame_queue_seconds: Histogram,
    pub frame_send_seconds: Histogram,
    pub frame_lateness_seconds: Histogram,
    realtime_factor: Gauge<f64, AtomicU64>,
    /// Cluster mode only (`super::cluster`; not shown otherwise): messages
    /// published to and received from NATS, subscribers here to sessions
    /// of other nodes, the last heartbeat's round trip, and whether it
    /// reached NATS and wrote the directory.
    pub nats_published: Counter,
    pub nats_received: Counter,
    pub remote_subscribers: Gauge,
    pub nats_rtt_seconds: Gauge<f64, AtomicU64>,
    pub nats_connected: Gauge,
    audio_ns: AtomicU64,
    pipeline_ns: AtomicU64,
}

fn latency_histogram() -> Histogram {
    // 10 µs to ~10 s.
    Histogram::new(exponential_buckets(1e-5, 2.0, 21))
}

impl Metrics {
    /// A single server's metrics.
    pub fn new() -> Arc<Self> {
        Self::build(false)
    }

    /// A cluster node's: also the `gestus_nats_*` and remote subscribers.
    pub fn with_nats() -> Arc<Self> {
        Self::build(true)
    }

    fn build(nats: bool) -> Arc<Self> {
        let mut registry = Registry::default();
        let m = Metrics {
            connections: Gauge::default(),
            sessions: Gauge::default(),
            sessions_opened: Counter::default(),
            subscribers: Gauge::default(),
            frames_out: Counter::default(),
            messages_dropped: Counter::default(),
            vmc_datagrams_sent: Counter::default(),
            vmc_datagrams_dropped: Counter::default(),
            session_panics: Counter::default(),
            errors: Family::default(),
            reloads: Family::default(),
            pipeline_chunk_seconds: latency_histogram(),
            frame_queue_seconds: latency_histogram(),
            frame_send_seconds: latency_histogram(),
            frame_lateness_seconds: latency_histogram(),
            realtime_factor: Gauge::default(),
            nats_published: Counter::default(),
            nats_received: Counter::default(),
            remote_subscribers: Gauge::default(),
            nats_rtt_seconds: Gauge::default(),
            nats_connected: Gauge::default(),
            audio_ns: AtomicU64::new(0),
            pipeline_ns: AtomicU64::new(0),
            registry: Registry::default(),
        };
        registry.register(
            "gestus_connections",
            "Open TCP connections, HTTP and WebSocket",
            m.connections.clone(),
        );
        registry.register("gestus_sessions", "Live sessions", m.sessions.clone());
        registry.register(
            "gestus_sessions_opened",
            "Sessions opened",
            m.sessions_opened.clone(),
        );
        registry.register(
            "gestus_subscribers",
            "Live subscriber connections",
            m.subscribers.clone(),
        );
        registry.register(
            "gestus_frames_out",
            "Frames written to stream and subscriber sockets",
            m.frames_out.clone(),
        );
        registry.register(
            "gestus_messages_dropped",
            "Messages slow subscribers lost",
            m.messages_dropped.clone(),
        );
        registry.register(
            "gestus_vmc_datagrams_sent",
            "VMC bundles sent to the receiver",
            m.vmc_datagrams_sent.clone(),
        );
        registry.register(
            "gestus_vmc_datagrams_dropped",
            "VMC bundles dropped (send error or full socket buffer)",
            m.vmc_datagrams_dropped.clone(),
        );
        registry.register("gestus_errors", "Errors sent, by code", m.errors.clone());
        registry.register(
            "gestus_session_panics",
            "Sessions ended by a panic in their pipeline",
            m.session_panics.clone(),
        );
        registry.register(
            "gestus_model_reloads",
            "Model reloads, by result (reloaded, refused)",
            m.reloads.clone(),
        );
        registry.register(
            "gestus_pipeline_chunk_seconds",
            "The pipeline's time on one PCM message",
            m.pipeline_chunk_seconds.clone(),
        );
        registry.register(
            "gestus_frame_queue_seconds",
            "A message's time from computed to picked up by its connection",
            m.frame_queue_seconds.clone(),
        );
        registry.register(
            "gestus_frame_send_seconds",
            "Writing one message to a socket",
            m.frame_send_seconds.clone(),
        );
        registry.register(
            "gestus_frame_lateness_seconds",
            "How late realtime frames left after their due time",
            m.frame_lateness_seconds.clone(),
        );
        registry.register(
            "gestus_realtime_factor",
            "Audio seconds processed per second of pipeline time, all sessions",
            m.realtime_factor.clone(),
        );
        if nats {
            registry.register(
                "gestus_nats_published",
                "Messages published to NATS (sessions' messages to other nodes)",
                m.nats_published.clone(),
            );
            registry.register(
                "gestus_nats_received",
                "Messages received from NATS for subscribers here to other nodes' sessions",
                m.nats_received.clone(),
            );
            registry.register(
                "gestus_remote_subscribers",
                "Subscribers here to sessions of other nodes",
                m.remote_subscribers.clone(),
            );
            registry.register(
                "gestus_nats_rtt_seconds",
                "The last heartbeat's NATS round trip",
                m.nats_rtt_seconds.clone(),
            );
            registry.register(
                "gestus_nats_connected",
                "1 when the last heartbeat reached NATS and wrote the directory",
                m.nats_connected.clone(),
            );
        }
        Arc::new(Metrics { registry, ..m })
    }

    pub fn error(&self, code: ErrorCode) {
        self.errors
            .get_or_create(&vec![("code".to_string(), code.as_str().to_string())])
            .inc();
    }

    /// Counts a model reload (`reloaded`: it was swapped in).
    pub fn reload(&self, reloaded: bool) {
        let result = if reloaded { "reloaded" } else { "refused" };
        self.reloads
            .get_or_create(&vec![("result".to_string(), result.to_string())])
            .inc();
    }

    /// Records the pipeline's time on `audio_s` seconds of audio.
    pub fn pipeline(&self, audio_s: f64, elapsed: std::time::Duration) {
        self.pipeline_chunk_seconds.observe(elapsed.as_secs_f64());
        self.audio_ns
            .fetch_add((audio_s * 1e9) as u64, Ordering::Relaxed);
        self.pipeline_ns
            .fetch_add(elapsed.as_nanos() as u64, Ordering::Relaxed);
    }

    /// The Prometheus text exposition.
    pub fn render(&self) -> String {
        let processing = self.pipeline_ns.load(Ordering::Relaxed);
        if processing > 0 {
            let audio = self.audio_ns.load(Ordering::Relaxed);
            self.realtime_factor.set(audio as f64 / processing as f64);
        }
        let mut out = String::new();
        if encode(&mut out, &self.registry).is_err() {
            out.clear();
        }
        out
    }
}
