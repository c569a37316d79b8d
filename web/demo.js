// The gestus browser demo: streams the microphone (getUserMedia + an
// AudioWorklet) or a WAV file (decodeAudioData) to WS /v1/stream as f32le
// PCM, paced in real time, and shows the server's `session` (skeleton) and
// `frame` (local quaternions) messages in a view: 3-D (view3d.js: a
// mannequin or a dropped `.vrm` avatar) where WebGL 2 works, else 2-D
// (view2d.js); with the gesture class and the affect gauges. Sessions start
// on the `vrm` skeleton profile, the 3-D view's conventions. Protocol:
// proto/stream-v1.md.

import { View2D } from "/assets/view2d.js";

const CHUNK_S = 0.02; // PCM message length, seconds
const token = new URLSearchParams(location.search).get("token");

const $ = (id) => document.getElementById(id);
const ui = {
  mic: $("mic"),
  drop: $("drop"),
  file: $("file"),
  sessions: $("sessions"),
  watch: $("watch"),
  error: $("error"),
  status: $("status"),
  scene: $("scene"),
  canvas: $("skeleton"),
  avatar: $("avatar"),
  vrm: $("vrm"),
  klass: $("class"),
  frames: $("frames"),
  time: $("time"),
  latency: $("latency"),
  segment: $("segment"),
  gauges: [...document.querySelectorAll(".gauge")],
};

// ------------------------------------------------------------------- sessions

let current = null; // the running Session

function webgl2() {
  try {
    return Boolean(document.createElement("canvas").getContext("webgl2"));
  } catch {
    return false;
  }
}

// three.js needs WebGL 2; without it (or if the 3-D view fails to load) the
// 2-D drawing stands in, and the avatar control goes.
async function makeView() {
  if (webgl2()) {
    try {
      const { View3D } = await import("/assets/view3d.js");
      ui.scene.hidden = false;
      return new View3D(ui.scene);
    } catch (e) {
      console.warn(`the 3-D view failed, drawing in 2-D: ${e.message ?? e}`);
    }
  }
  ui.avatar.hidden = true;
  ui.canvas.hidden = false;
  return new View2D(ui.canvas);
}

const view = await makeView();
// For the browser test (and the curious): frame count, view kind, avatar.
window.gestusView = view;

function wsUrl(path) {
  const u = new URL(path, location.href);
  u.protocol = u.protocol === "https:" ? "wss:" : "ws:";
  if (token) u.searchParams.set("token", token);
  return u.href;
}

function showError(text) {
  ui.error.textContent = text;
  ui.error.hidden = !text;
}

function setStatus(text) {
  ui.status.textContent = text;
}

// One WebSocket: /v1/stream (we send audio) or a subscription (we watch).
class Session {
  constructor(path, start) {
    this.frames = 0;
    this.ended = false;
    this.onSession = null;
    this.onClose = null;
    this.ws = new WebSocket(wsUrl(path));
    this.ws.binaryType = "arraybuffer";
    this.ws.onopen = () => {
      if (start) this.ws.send(JSON.stringify(start));
    };
    this.ws.onmessage = (e) => this.message(e.data);
    this.ws.onerror = () => showError(`cannot reach the server at ${wsUrl(path)}`);
    this.ws.onclose = (e) => {
      if (!this.ended && !this.failed && e.code !== 1000) {
        showError(`connection closed (code ${e.code}${e.reason ? `: ${e.reason}` : ""})`);
      }
      this.onClose?.();
    };
  }

  get open() {
    return this.ws.readyState === WebSocket.OPEN;
  }

  send(data) {
    if (this.open) this.ws.send(data);
  }

  stop() {
    this.send(JSON.stringify({ type: "stop" }));
  }

  message(data) {
    if (typeof data !== "string") return;
    let m;
    try {
      m = JSON.parse(data);
    } catch {
      return;
    }
    switch (m.type) {
      case "session":
        view.session(m.skeleton);
        ui.latency.textContent = `${m.latency_ms} ms`;
        setStatus(`session ${m.id}: ${m.structure}, lag ${m.lag_ms} ms, audio sent at ${m.sample_rate} Hz`);
        if (view.vrm && !view.avatarDriven) setStatus(`${ui.status.textContent}; the avatar rests: these frames are on the ${m.skeleton.profile} skeleton`);
        this.onSession?.(m);
        break;
      case "frame":
        this.frames += 1;
        view.frame(m.bones);
        ui.frames.textContent = String(this.frames);
        ui.frames.dataset.count = String(this.frames);
        ui.klass.textContent = String(m.class);
        ui.time.textContent = `${m.t.toFixed(2)} s`;
        break;
      case "segment":
        ui.segment.textContent = `class ${m.class}, ${m.duration} frames${m.committed ? "" : " (provisional)"}`;
        break;
      case "affect":
        m.affect.forEach((value, d) => gauge(d, value));
        break;
      case "dropped":
        setStatus(`this page fell behind: ${m.messages} messages dropped`);
        break;
      case "end":
        this.ended = true;
        setStatus(`ended after ${m.frames} frames`);
        break;
      case "error":
        this.failed = true;
        showError(`${m.code}: ${m.message}`);
        break;
    }
  }
}

function gauge(d, value) {
  const g = ui.gauges[d];
  if (!g) return;
  const v = Math.max(-1, Math.min(1, value));
  const fill = g.querySelector(".fill");
  fill.style.left = `${50 + Math.min(v, 0) * 50}%`;
  fill.style.width = `${Math.abs(v) * 50}%`;
  g.querySelector("output").textContent = v.toFixed(2);
}

function begin(session) {
  current?.ws.close(1000);
  current = session;
  ui.frames.textContent = "0";
  ui.frames.dataset.count = "0";
  showError("");
}

// ----------------------------------------------------------------- microphone

let mic = null; // { ctx, stream, node, session }

async function startMic() {
  showError("");
  if (!navigator.mediaDevices?.getUserMedia) {
    showError("this browser gives no microphone here (it needs https or localhost)");
    return;
  }
  ui.mic.disabled = true;
  let ctx;
  let stream;
  try {
    ctx = new AudioContext();
    await ctx.audioWorklet.addModule("/assets/capture-worklet.js");
    stream = await navigator.mediaDevices.getUserMedia({
      audio: { channelCount: 1, echoCancellation: false, noiseSuppression: false, autoGainControl: false },
    });
  } catch (e) {
    stream?.getTracks().forEach((t) => t.stop());
    ctx?.close();
    showError(`microphone: ${e.name ?? "error"}: ${e.message ?? e}`);
    ui.mic.disabled = false;
    return;
  }
  const source = ctx.createMediaStreamSource(stream);
  const node = new AudioWorkletNode(ctx, "gestus-capture", {
    channelCount: 1,
    channelCountMode: "explicit",
    processorOptions: { chunkFrames: Math.round(ctx.sampleRate * CHUNK_S) },
  });
  // A muted path to the output keeps the node pulled by the graph.
  const mute = ctx.createGain();
  mute.gain.value = 0;
  source.connect(node).connect(mute).connect(ctx.destination);

  const session = new Session("/v1/stream", {
    type: "start",
    sample_rate: ctx.sampleRate,
    format: "f32le",
    channels: 1,
    pace: "realtime",
    skeleton: "vrm",
  });
  begin(session);
  node.port.onmessage = (e) => session.send(e.data);
  session.onClose = () => stopMic();
  mic = { ctx, stream, node, session };
  ui.mic.textContent = "Stop microphone";
  ui.mic.classList.add("live");
  ui.mic.disabled = false;
  setStatus(`microphone: captured at ${ctx.sampleRate} Hz (the browser's rate)…`);
}

function stopMic() {
  if (!mic) return;
  const { ctx, stream, node, session } = mic;
  mic = null;
  node.port.postMessage("stop");
  stream.getTracks().forEach((t) => t.stop());
  ctx.close();
  session.stop();
  ui.mic.textContent = "Start microphone";
  ui.mic.classList.remove("live");
}

ui.mic.addEventListener("click", () => (mic ? stopMic() : startMic()));

// ------------------------------------------------------------------- WAV file

async function playFile(file) {
  showError("");
  stopMic();
  let ctx;
  let audio;
  let fileRate;
  try {
    ctx = new AudioContext();
    const bytes = await file.arrayBuffer();
    fileRate = wavSampleRate(bytes);
    audio = await ctx.decodeAudioData(bytes);
  } catch (e) {
    ctx?.close();
    showError(`${file.name}: cannot decode (${e.message ?? e})`);
    return;
  }
  const rate = audio.sampleRate;
  const mono = new Float32Array(audio.length);
  for (let c = 0; c < audio.numberOfChannels; c++) {
    const data = audio.getChannelData(c);
    for (let i = 0; i < data.length; i++) mono[i] += data[i] / audio.numberOfChannels;
  }
  const session = new Session("/v1/stream", {
    type: "start",
    sample_rate: rate,
    format: "f32le",
    channels: 1,
    pace: "realtime",
    skeleton: "vrm",
  });
  begin(session);
  // The browser decodes to its own rate; the file's is in its header.
  const own = fileRate ? `a ${fileRate} Hz file` : "a file";
  setStatus(`${file.name}: ${audio.duration.toFixed(1)} s, ${own}, decoded by the browser to ${rate} Hz`);
  session.onSession = (s) => {
    // Play it `latency_ms` late, so the gestures meet their syllables.
    const player = ctx.createBufferSource();
    player.buffer = audio;
    player.connect(ctx.destination);
    player.start(ctx.currentTime + s.latency_ms / 1000);
    paceOut(session, mono, rate, () => session.stop());
  };
  session.onClose = () => ctx.close();
}

// The sample rate in a WAV file's `fmt ` chunk (undefined if not a WAV).
function wavSampleRate(bytes) {
  const data = new DataView(bytes);
  const tag = (at) => String.fromCharCode(...new Uint8Array(bytes, at, 4));
  if (bytes.byteLength < 12 || tag(0) !== "RIFF" || tag(8) !== "WAVE") return undefined;
  for (let at = 12; at + 8 <= bytes.byteLength; ) {
    const size = data.getUint32(at + 4, true);
    if (tag(at) === "fmt " && at + 16 <= bytes.byteLength) return data.getUint32(at + 12, true);
    at += 8 + size + (size % 2);
  }
  return undefined;
}

// Sends `samples` in CHUNK_S messages, no faster than real time.
function paceOut(session, samples, rate, done) {
  const chunk = Math.round(rate * CHUNK_S);
  const t0 = performance.now();
  let sent = 0;
  const tick = () => {
    if (!session.open) return;
    const due = Math.min(samples.length, Math.floor(((performance.now() - t0) / 1000) * rate) + chunk);
    while (sent + chunk <= due || (due === samples.length && sent < due)) {
      const end = Math.min(sent + chunk, samples.length);
      session.send(samples.slice(sent, end).buffer);
      sent = end;
    }
    if (sent < samples.length) setTimeout(tick, CHUNK_S * 500);
    else done();
  };
  tick();
}

// ------------------------------------------------------------------- avatar

async function loadAvatar(file) {
  showError("");
  if (!view.loadVrm) {
    showError("an avatar needs the 3-D view, and this browser gives no WebGL 2");
    return;
  }
  try {
    const vrm = await view.loadVrm(await file.arrayBuffer());
    const name = vrm.meta?.name ?? vrm.meta?.title ?? file.name;
    setStatus(`avatar ${name} (VRM ${vrm.meta?.metaVersion === "0" ? "0.x" : "1.0"}) loaded: its arms follow the frames`);
  } catch (e) {
    showError(`${file.name}: not a VRM avatar (${e.message ?? e})`);
  }
}

// A dropped file is an avatar if it is binary glTF (a .vrm), else audio.
async function openFile(file) {
  const magic = new TextDecoder().decode(await file.slice(0, 4).arrayBuffer());
  if (magic === "glTF") loadAvatar(file);
  else playFile(file);
}

for (const input of [ui.file, ui.vrm]) {
  input.addEventListener("change", () => {
    const f = input.files?.[0];
    if (f) openFile(f);
    input.value = "";
  });
}
for (const zone of [ui.drop, ui.avatar]) {
  zone.addEventListener("dragover", (e) => {
    e.preventDefault();
    zone.classList.add("over");
  });
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (e) => {
    e.preventDefault();
    zone.classList.remove("over");
    const f = e.dataTransfer?.files?.[0];
    if (f) openFile(f);
  });
}

// ------------------------------------------------------------ watch a session

async function listSessions() {
  try {
    const r = await fetch("/v1/sessions", { headers: token ? { Authorization: `Bearer ${token}` } : {} });
    if (!r.ok) {
      const body = await r.json().catch(() => null);
      showError(`sessions: ${body?.message ?? `HTTP ${r.status}`}`);
      return;
    }
    const { sessions } = await r.json();
    const keep = ui.sessions.value;
    ui.sessions.replaceChildren(new Option("live sessions…", ""));
    for (const s of sessions) ui.sessions.add(new Option(`${s.id} (${s.source})`, s.id));
    ui.sessions.value = keep;
  } catch (e) {
    showError(`sessions: ${e.message ?? e}`);
  }
}

ui.sessions.addEventListener("focus", listSessions);
ui.watch.addEventListener("click", () => {
  const id = ui.sessions.value;
  if (!id) return listSessions();
  stopMic();
  // Servers that let a subscriber choose its profile give `vrm` frames, as
  // the page's own sessions are; others give the session's, which the
  // mannequin shows as well.
  begin(new Session(`/v1/sessions/${encodeURIComponent(id)}/frames?skeleton=vrm`, null));
  setStatus(`watching ${id}…`);
});

listSessions();
