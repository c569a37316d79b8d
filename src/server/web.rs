//! `GET /`: the browser demo, every asset compiled into the binary from
//! `web/` (no CDN, nothing read from disk at run time). Not a stage (no
//! delay).
//!
//! The page (`web/index.html`, `web/demo.js`) streams the microphone
//! (getUserMedia + the AudioWorklet in `web/capture-worklet.js`) or a
//! dropped WAV file to `WS /v1/stream` as `f32le`, paced in real time, and
//! draws the skeleton's arms (forward kinematics of the `session` skeleton
//! and each `frame`'s local quaternions, front and side view), the gesture
//! class and the affect gauges. `?token=…` in the page's address is passed
//! on to the `/v1` routes.

use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;
use axum::Router;

/// The routes of the web pages, merged into the server's router.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new()
        .route("/", get(|| asset(HTML, INDEX)))
        .route("/assets/demo.js", get(|| asset(JS, DEMO_JS)))
        .route("/assets/capture-worklet.js", get(|| asset(JS, WORKLET_JS)))
        .route("/assets/style.css", get(|| asset(CSS, STYLE_CSS)))
}

const HTML: &str = "text/html; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

const INDEX: &str = include_str!("../../web/index.html");
const DEMO_JS: &str = include_str!("../../web/demo.js");
const WORKLET_JS: &str = include_str!("../../web/capture-worklet.js");
const STYLE_CSS: &str = include_str!("../../web/style.css");

async fn asset(content_type: &'static str, body: &'static str) -> impl IntoResponse {
    // The assets change with the binary; revalidating costs nothing locally.
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
}
