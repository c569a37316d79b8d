//! `GET /`: the browser demo, every asset compiled into the binary from
//! `web/` (no CDN, nothing read from disk at run time), three.js and
//! three-vrm included (`web/vendor/`, served under `/assets/vendor/`). Not
//! a stage (no delay).
//!
//! The page (`web/index.html`, `web/demo.js`) streams the microphone
//! (getUserMedia + the AudioWorklet in `web/capture-worklet.js`) or a
//! dropped WAV file to `WS /v1/stream` as `f32le`, paced in real time, and
//! shows the gesture class and the affect gauges. Its sessions start on the
//! `vrm` skeleton profile, so the frames are local rotations of a Y-up,
//! metre, T-pose skeleton with identity rest rotations, facing +Z: three.js
//! conventions, and those of three-vrm's normalised bones. `web/view3d.js`
//! draws them in 3-D (three.js, lit, orbitable): a mannequin built from the
//! `session` message's skeleton, or a `.vrm` avatar the user drops
//! (three-vrm), its normalised arm bones set from each frame. Without WebGL
//! 2 the page falls back to `web/view2d.js`, the arms drawn on a 2-D canvas
//! (front and side view) by forward kinematics. `?token=…` in the page's
//! address is passed on to the `/v1` routes.
//!
//! The vendored libraries are served with `Access-Control-Allow-Origin: *`,
//! so that a page elsewhere (`examples/threejs/`) can import three.js from
//! the gestus server it watches.

use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;

/// The routes of the web pages, merged into the server's router.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    ASSETS
        .iter()
        .fold(Router::new(), |router, &(path, content_type, body)| {
            router.route(path, get(move || asset(path, content_type, body)))
        })
}

/// Where the vendored libraries are served.
pub const VENDOR: &str = "/assets/vendor/";

const HTML: &str = "text/html; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

/// Route, content type, body. The vendored files keep their paths under
/// `web/vendor/`, so the addons' relative imports resolve among them.
pub const ASSETS: &[(&str, &str, &str)] = &[
    ("/", HTML, include_str!("../../web/index.html")),
    ("/assets/demo.js", JS, include_str!("../../web/demo.js")),
    ("/assets/view3d.js", JS, include_str!("../../web/view3d.js")),
    ("/assets/view2d.js", JS, include_str!("../../web/view2d.js")),
    (
        "/assets/capture-worklet.js",
        JS,
        include_str!("../../web/capture-worklet.js"),
    ),
    (
        "/assets/style.css",
        CSS,
        include_str!("../../web/style.css"),
    ),
    (
        "/assets/vendor/three/build/three.module.js",
        JS,
        include_str!("../../web/vendor/three/build/three.module.js"),
    ),
    (
        "/assets/vendor/three/build/three.core.js",
        JS,
        include_str!("../../web/vendor/three/build/three.core.js"),
    ),
    (
        "/assets/vendor/three/examples/jsm/controls/OrbitControls.js",
        JS,
        include_str!("../../web/vendor/three/examples/jsm/controls/OrbitControls.js"),
    ),
    (
        "/assets/vendor/three/examples/jsm/loaders/GLTFLoader.js",
        JS,
        include_str!("../../web/vendor/three/examples/jsm/loaders/GLTFLoader.js"),
    ),
    (
        "/assets/vendor/three/examples/jsm/utils/BufferGeometryUtils.js",
        JS,
        include_str!("../../web/vendor/three/examples/jsm/utils/BufferGeometryUtils.js"),
    ),
    (
        "/assets/vendor/three/examples/jsm/utils/SkeletonUtils.js",
        JS,
        include_str!("../../web/vendor/three/examples/jsm/utils/SkeletonUtils.js"),
    ),
    (
        "/assets/vendor/three-vrm/three-vrm.module.min.js",
        JS,
        include_str!("../../web/vendor/three-vrm/three-vrm.module.min.js"),
    ),
];

async fn asset(path: &'static str, content_type: &'static str, body: &'static str) -> Response {
    // The assets change with the binary; revalidating costs nothing locally.
    let mut response = (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response();
    // The libraries are public code: pages of other origins may import them
    // as modules (`examples/threejs/`), which takes CORS.
    if path.starts_with(VENDOR) {
        response.headers_mut().insert(
            header::ACCESS_CONTROL_ALLOW_ORIGIN,
            HeaderValue::from_static("*"),
        );
    }
    response
}
