//! A client of `gestus serve`: streams a WAV file over the v1 WebSocket
//! protocol (`proto/stream-v1.md`) and writes the `frame` messages it gets
//! back, one JSON object a line.
//!
//! ```sh
//! cargo run --release -- serve &            # the server, on 127.0.0.1:8040
//! cargo run --release --example stream_wav -- examples/speech.wav frames.jsonl
//! ```
//!
//! Options after the two paths: `--url ws://HOST:PORT/v1/stream` (default
//! the server's default address), `--token T` (when the server has one),
//! `--realtime` (pace the frames to audio time instead of `asap`).
//!
//! 16-bit WAVs go as `s16le`, every other encoding as `f32le`; the audio is
//! sent in 20 ms messages, as a microphone front end would.

use std::io::{BufWriter, Write};

use anyhow::{bail, Context, Result};
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

struct Args {
    wav: String,
    out: String,
    url: String,
    token: Option<String>,
    realtime: bool,
}

fn parse_args() -> Result<Args> {
    let mut positional = Vec::new();
    let mut url = "ws://127.0.0.1:8040/v1/stream".to_string();
    let mut token = None;
    let mut realtime = false;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--url" => url = args.next().context("--url needs a value")?,
            "--token" => token = Some(args.next().context("--token needs a value")?),
            "--realtime" => realtime = true,
            _ => positional.push(arg),
        }
    }
    let [wav, out] = <[String; 2]>::try_from(positional).map_err(|_| {
        anyhow::anyhow!("usage: stream_wav IN.wav OUT.jsonl [--url URL] [--token T] [--realtime]")
    })?;
    Ok(Args {
        wav,
        out,
        url,
        token,
        realtime,
    })
}

/// The WAV's samples as the bytes of one `start` format, and that format.
fn pcm_bytes(path: &str) -> Result<(hound::WavSpec, &'static str, Vec<u8>)> {
    let mut reader =
        hound::WavReader::open(path).with_context(|| format!("{path}: cannot open"))?;
    let spec = reader.spec();
    if spec.sample_format == hound::SampleFormat::Int && spec.bits_per_sample == 16 {
        let mut bytes = Vec::new();
        for s in reader.samples::<i16>() {
            bytes.extend_from_slice(
                &s.with_context(|| format!("{path}: bad sample"))?
                    .to_le_bytes(),
            );
        }
        return Ok((spec, "s16le", bytes));
    }
    let scale = match spec.sample_format {
        hound::SampleFormat::Float => 1.0,
        hound::SampleFormat::Int => 1.0 / (1u64 << (spec.bits_per_sample - 1)) as f32,
    };
    let mut bytes = Vec::new();
    if spec.sample_format == hound::SampleFormat::Float {
        for s in reader.samples::<f32>() {
            bytes.extend_from_slice(
                &s.with_context(|| format!("{path}: bad sample"))?
                    .to_le_bytes(),
            );
        }
    } else {
        for s in reader.samples::<i32>() {
            let s = s.with_context(|| format!("{path}: bad sample"))? as f32 * scale;
            bytes.extend_from_slice(&s.to_le_bytes());
        }
    }
    Ok((spec, "f32le", bytes))
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> Result<()> {
    let args = parse_args()?;
    let (spec, format, pcm) = pcm_bytes(&args.wav)?;

    let mut request = args.url.as_str().into_client_request()?;
    if let Some(token) = &args.token {
        request
            .headers_mut()
            .insert("Authorization", format!("Bearer {token}").parse()?);
    }
    let (socket, _) = tokio_tungstenite::connect_async(request)
        .await
        .with_context(|| format!("cannot connect to {}", args.url))?;
    let (mut tx, mut rx) = socket.split();

    let start = serde_json::json!({
        "type": "start",
        "sample_rate": spec.sample_rate,
        "format": format,
        "channels": spec.channels,
        "pace": if args.realtime { "realtime" } else { "asap" },
    });
    tx.send(Message::text(start.to_string())).await?;

    // Sending and receiving run together: in `realtime` the server paces its
    // frames while audio still arrives.
    let bytes_per_frame = usize::from(spec.channels) * if format == "s16le" { 2 } else { 4 };
    let chunk_bytes = bytes_per_frame * (spec.sample_rate as usize / 50).max(1);
    let realtime = args.realtime;
    let sender = tokio::spawn(async move {
        for chunk in pcm.chunks(chunk_bytes) {
            tx.send(Message::binary(chunk.to_vec())).await?;
            if realtime {
                tokio::time::sleep(std::time::Duration::from_millis(20)).await;
            }
        }
        tx.send(Message::text(r#"{"type":"stop"}"#)).await?;
        Ok::<_, anyhow::Error>(())
    });

    let mut out = BufWriter::new(
        std::fs::File::create(&args.out).with_context(|| format!("{}: cannot create", args.out))?,
    );
    let mut frames = 0u64;
    while let Some(message) = rx.next().await {
        let Message::Text(text) = message? else {
            continue;
        };
        let value: serde_json::Value = serde_json::from_str(&text)?;
        match value["type"].as_str() {
            Some("session") => eprintln!("session {} at {} fps", value["id"], value["fps"]),
            Some("frame") => {
                writeln!(out, "{text}")?;
                frames += 1;
            }
            Some("end") => {
                eprintln!("end after {} frames", value["frames"]);
                break;
            }
            Some("error") => bail!("server: {} ({})", value["message"], value["code"]),
            _ => {}
        }
    }
    out.flush()?;
    sender.await??;
    eprintln!("{frames} frames written to {}", args.out);
    Ok(())
}
