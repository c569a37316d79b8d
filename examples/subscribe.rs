//! A subscriber of `gestus serve`: follows one live session
//! (`WS /v1/sessions/{id}/frames`, `proto/stream-v1.md`) and prints a line
//! per frame — its number, time, gesture class and each arm bone's local
//! quaternion — until the session ends. What a game engine's bridge does
//! before it sets the rotations on its character.
//!
//! ```sh
//! cargo run --release -- serve &                          # the server
//! cargo run --release --example stream_wav -- --realtime examples/speech.wav /dev/null &
//! cargo run --release --example subscribe -- SESSION_ID   # the id GET /v1/sessions lists
//! ```
//!
//! Options after the id: `--url ws://HOST:PORT` (default the server's
//! default address), `--token T` (when the server has one), `--skeleton P`
//! (the frames on profile `P`: vrm, unity, mixamo, ...; default the
//! session's). The first line names the skeleton profile and its bones.

use anyhow::{bail, Context, Result};
use futures_util::StreamExt;
use serde_json::Value;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

const USAGE: &str = "usage: subscribe SESSION_ID [--url ws://HOST:PORT] [--token T] [--skeleton P]";

struct Args {
    id: String,
    url: String,
    token: Option<String>,
    skeleton: Option<String>,
}

fn parse_args() -> Result<Args> {
    let mut id = None;
    let mut url = "ws://127.0.0.1:8040".to_string();
    let (mut token, mut skeleton) = (None, None);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--url" => url = args.next().context("--url needs a value")?,
            "--token" => token = Some(args.next().context("--token needs a value")?),
            "--skeleton" => skeleton = Some(args.next().context("--skeleton needs a value")?),
            _ if id.is_none() => id = Some(arg),
            _ => bail!(USAGE),
        }
    }
    let id = id.context(USAGE)?;
    Ok(Args {
        id,
        url,
        token,
        skeleton,
    })
}

/// `[x, y, z, w]` to four decimals.
fn quaternion(q: &Value) -> String {
    let parts: Vec<String> = q
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(Value::as_f64)
                .map(|v| format!("{v:.4}"))
                .collect()
        })
        .unwrap_or_default();
    format!("[{}]", parts.join(","))
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> Result<()> {
    let Args {
        id,
        url,
        token,
        skeleton,
    } = parse_args()?;
    let mut address = format!("{}/v1/sessions/{id}/frames", url.trim_end_matches('/'));
    if let Some(p) = &skeleton {
        address.push_str(&format!("?skeleton={p}"));
    }
    let mut request = address.as_str().into_client_request()?;
    if let Some(token) = &token {
        request
            .headers_mut()
            .insert("Authorization", format!("Bearer {token}").parse()?);
    }
    let (mut socket, _) = tokio_tungstenite::connect_async(request)
        .await
        .with_context(|| format!("cannot connect to {address}"))?;
    let mut frames = 0u64;
    while let Some(message) = socket.next().await {
        let text = match message? {
            Message::Text(text) => text,
            Message::Close(_) => break,
            _ => continue,
        };
        let m: Value = serde_json::from_str(&text)?;
        match m["type"].as_str() {
            Some("session") => {
                let skeleton = &m["skeleton"];
                let bones: Vec<String> = skeleton["bones"]
                    .as_object()
                    .map(|b| {
                        b.iter()
                            .map(|(vrm, j)| format!("{vrm}={}", j["joint"].as_str().unwrap_or("?")))
                            .collect()
                    })
                    .unwrap_or_default();
                println!(
                    "session {} profile {} bones {}",
                    m["id"].as_str().unwrap_or("?"),
                    skeleton["profile"].as_str().unwrap_or("?"),
                    bones.join(" ")
                );
            }
            Some("frame") => {
                frames += 1;
                let bones: Vec<String> = m["bones"]
                    .as_object()
                    .map(|b| {
                        b.iter()
                            .map(|(name, q)| format!("{name}={}", quaternion(q)))
                            .collect()
                    })
                    .unwrap_or_default();
                println!(
                    "frame {} t={:.3} class={} {}",
                    m["seq"],
                    m["t"].as_f64().unwrap_or(f64::NAN),
                    m["class"],
                    bones.join(" ")
                );
            }
            Some("error") => bail!("gestus: {}: {}", m["code"], m["message"]),
            Some("end") => {
                eprintln!("session {id} ended after {frames} frames");
                break;
            }
            _ => {}
        }
    }
    Ok(())
}
