//! `GET /`: the page a person opens in a browser. This minimal page lists
//! the endpoints; the browser demo replaces it (the seam is [`router`]).
//! Not a stage (no delay).

use axum::response::Html;
use axum::routing::get;
use axum::Router;

/// The routes of the web pages, merged into the server's router.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new().route("/", get(|| async { Html(INDEX) }))
}

const INDEX: &str = r#"<!doctype html>
<html lang="en">
<head><meta charset="utf-8"><title>gestus</title></head>
<body>
<h1>gestus</h1>
<p>Live speech in, arm-gesture animation out (protocol v1, see <code>proto/stream-v1.md</code>).</p>
<ul>
<li><code>WS /v1/stream</code> — send <code>start</code>, binary PCM and <code>stop</code>; receive <code>session</code>, <code>frame</code>, <code>segment</code>, <code>affect</code>, <code>end</code></li>
<li><code>WS /v1/sessions/{id}/frames</code> — subscribe to a live session</li>
<li><a href="/v1/sessions"><code>GET /v1/sessions</code></a> — the live sessions</li>
<li><a href="/healthz"><code>GET /healthz</code></a> — health</li>
<li><a href="/metrics"><code>GET /metrics</code></a> — Prometheus metrics</li>
</ul>
</body>
</html>
"#;
