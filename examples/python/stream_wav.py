#!/usr/bin/env python3
"""A Python client of `gestus serve`: streams a 16-bit PCM WAV over the v1
WebSocket protocol (proto/stream-v1.md) and writes the `frame` messages it
gets back, one JSON object a line, exactly as the server sent them.

    pip install -r examples/python/requirements.txt
    gestus serve &
    python3 examples/python/stream_wav.py examples/speech.wav frames.jsonl

Options: --url ws://HOST:PORT/v1/stream (default the server's default
address), --token T (when the server has one), --skeleton P (a retargeting
profile: vrm, unity, mixamo, ...), --realtime (pace the frames to audio
time instead of "asap"). The audio goes in 20 ms messages, as a microphone
front end would send it.
"""

import argparse
import asyncio
import json
import sys
import wave

from websockets.asyncio.client import connect


def read_wav(path):
    with wave.open(path, "rb") as w:
        if w.getsampwidth() != 2 or w.getcomptype() != "NONE":
            sys.exit(f"{path}: this example sends 16-bit PCM WAVs only")
        return w.getframerate(), w.getnchannels(), w.readframes(w.getnframes())


async def send_audio(ws, pcm, rate, channels, realtime):
    chunk = 2 * channels * max(rate // 50, 1)
    for i in range(0, len(pcm), chunk):
        await ws.send(pcm[i : i + chunk])
        if realtime:
            await asyncio.sleep(0.02)
    await ws.send(json.dumps({"type": "stop"}))


async def run(args):
    rate, channels, pcm = read_wav(args.wav)
    headers = {"Authorization": f"Bearer {args.token}"} if args.token else None
    start = {
        "type": "start",
        "sample_rate": rate,
        "format": "s16le",
        "channels": channels,
        "pace": "realtime" if args.realtime else "asap",
    }
    if args.skeleton:
        start["skeleton"] = args.skeleton
    frames = 0
    async with connect(args.url, additional_headers=headers, max_size=None) as ws:
        await ws.send(json.dumps(start))
        # Sending and receiving run together: in "realtime" the server
        # paces its frames while audio still arrives.
        sender = asyncio.create_task(send_audio(ws, pcm, rate, channels, args.realtime))
        with open(args.out, "w", encoding="utf-8") as out:
            async for text in ws:
                message = json.loads(text)
                kind = message.get("type")
                if kind == "frame":
                    out.write(text + "\n")
                    frames += 1
                elif kind == "error":
                    sys.exit(f"gestus: {message['code']}: {message['message']}")
                elif kind == "end":
                    break
        await sender
    print(f"{frames} frames written to {args.out}", file=sys.stderr)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("wav")
    p.add_argument("out")
    p.add_argument("--url", default="ws://127.0.0.1:8040/v1/stream")
    p.add_argument("--token")
    p.add_argument("--skeleton")
    p.add_argument("--realtime", action="store_true")
    asyncio.run(run(p.parse_args()))


if __name__ == "__main__":
    main()
