// The gestus browser demo: streams the microphone (getUserMedia + an
// AudioWorklet) or a WAV file (decodeAudioData) to WS /v1/stream as f32le
// PCM, paced in real time, and draws the skeleton's arms from the server's
// `session` (skeleton) and `frame` (local quaternions) messages, with the
// gesture class and the affect gauges. Protocol: proto/stream-v1.md.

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
  canvas: $("skeleton"),
  klass: $("class"),
  frames: $("frames"),
  time: $("time"),
  latency: $("latency"),
  segment: $("segment"),
  gauges: [...document.querySelectorAll(".gauge")],
};

// ---------------------------------------------------------------- quaternions
// [x, y, z, w], Hamilton product, acting on column vectors (BVH convention).

function qmul(a, b) {
  const [ax, ay, az, aw] = a;
  const [bx, by, bz, bw] = b;
  return [
    aw * bx + ax * bw + ay * bz - az * by,
    aw * by - ax * bz + ay * bw + az * bx,
    aw * bz + ax * by - ay * bx + az * bw,
    aw * bw - ax * bx - ay * by - az * bz,
  ];
}

function qrotate(q, v) {
  const [x, y, z, w] = q;
  // v + 2w(u×v) + 2u×(u×v), u = (x, y, z)
  const tx = 2 * (y * v[2] - z * v[1]);
  const ty = 2 * (z * v[0] - x * v[2]);
  const tz = 2 * (x * v[1] - y * v[0]);
  return [
    v[0] + w * tx + (y * tz - z * ty),
    v[1] + w * ty + (z * tx - x * tz),
    v[2] + w * tz + (x * ty - y * tx),
  ];
}

const IDENTITY = [0, 0, 0, 1];

// ------------------------------------------------------------------- skeleton

// The session's skeleton: joints in BVH order (each parent before its
// children), offsets from the parent, and the VRM bones the frames rotate.
class Skeleton {
  constructor(spec) {
    this.joints = spec.joints;
    this.up = { x: 0, y: 1, z: 2 }[spec.up_axis] ?? 1;
    // Front view: across is x (or y when x is up), depth is the remaining axis.
    this.across = this.up === 0 ? 1 : 0;
    this.depth = 3 - this.up - this.across;
    this.boneOfJoint = new Map();
    for (const [vrm, b] of Object.entries(spec.bones)) this.boneOfJoint.set(b.index, vrm);
    // Arm bones (and what hangs off them, e.g. fingers) in the arm's colour.
    this.side = [];
    this.joints.forEach((j, i) => {
      const vrm = this.boneOfJoint.get(i);
      const parentSide = j.parent === null || j.parent === undefined ? "body" : this.side[j.parent];
      this.side[i] = vrm ? sideOf(vrm) : parentSide;
    });
    const rest = this.positions(new Map());
    this.frame = bounds(rest, this);
  }

  // World positions for the local rotations `bones` (VRM name → quaternion);
  // other joints stay at rest (identity).
  positions(bones) {
    const rot = new Array(this.joints.length);
    const pos = new Array(this.joints.length);
    this.joints.forEach((j, i) => {
      const local = bones.get(this.boneOfJoint.get(i)) ?? IDENTITY;
      if (j.parent === null || j.parent === undefined) {
        rot[i] = local;
        pos[i] = j.offset.slice();
      } else {
        const o = qrotate(rot[j.parent], j.offset);
        const p = pos[j.parent];
        pos[i] = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
        rot[i] = qmul(rot[j.parent], local);
      }
    });
    return pos;
  }
}

function sideOf(vrm) {
  if (vrm.startsWith("left")) return "left";
  if (vrm.startsWith("right")) return "right";
  return "body";
}

// A square-ish box around the rest pose, wide enough for the arms' reach.
function bounds(pos, sk) {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const p of pos) for (let a = 0; a < 3; a++) {
    lo[a] = Math.min(lo[a], p[a]);
    hi[a] = Math.max(hi[a], p[a]);
  }
  const height = hi[sk.up] - lo[sk.up] || 1;
  const centre = [0, 1, 2].map((a) => (lo[a] + hi[a]) / 2);
  return { centre, half: Math.max(height, hi[sk.across] - lo[sk.across]) * 0.58 };
}

// --------------------------------------------------------------------- drawing

const COLOURS = { left: "#2563eb", right: "#ea580c", body: "#9ca3af" };

function draw(sk, bones) {
  const ctx = ui.canvas.getContext("2d");
  const { width, height } = ui.canvas;
  ctx.clearRect(0, 0, width, height);
  if (!sk) {
    ctx.fillStyle = "#9ca3af";
    ctx.font = "16px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("start the microphone or drop a WAV file", width / 2, height / 2);
    return;
  }
  const pos = sk.positions(bones);
  const frontW = Math.round(width * 0.64);
  view(ctx, sk, pos, { x: 0, w: frontW, h: height, horizontal: sk.across, sign: 1, title: "front" });
  view(ctx, sk, pos, { x: frontW, w: width - frontW, h: height, horizontal: sk.depth, sign: 1, title: "side" });
}

function view(ctx, sk, pos, v) {
  const { centre, half } = sk.frame;
  const scale = (Math.min(v.w, v.h) / 2 / half) * 0.95;
  const cx = v.x + v.w / 2;
  const cy = v.h / 2;
  const at = (p) => [cx + v.sign * (p[v.horizontal] - centre[v.horizontal]) * scale, cy - (p[sk.up] - centre[sk.up]) * scale];

  ctx.save();
  ctx.beginPath();
  ctx.rect(v.x, 0, v.w, v.h);
  ctx.clip();
  if (v.x > 0) {
    ctx.strokeStyle = "#e5e3dc";
    ctx.beginPath();
    ctx.moveTo(v.x + 0.5, 12);
    ctx.lineTo(v.x + 0.5, v.h - 12);
    ctx.stroke();
  }
  ctx.fillStyle = "#9ca3af";
  ctx.font = "13px system-ui, sans-serif";
  ctx.textAlign = "left";
  ctx.fillText(v.title, v.x + 12, 22);
  ctx.lineCap = "round";
  // Body first, arms on top. The segment parent → joint moves with the
  // parent's rotation, so it takes the parent's colour.
  for (const pass of ["body", "arms"]) {
    sk.joints.forEach((j, i) => {
      if (j.parent === null || j.parent === undefined) return;
      const side = sk.side[j.parent];
      if ((side === "body") !== (pass === "body")) return;
      const [x0, y0] = at(pos[j.parent]);
      const [x1, y1] = at(pos[i]);
      ctx.strokeStyle = COLOURS[side];
      ctx.lineWidth = pass === "body" ? 5 : 7;
      ctx.beginPath();
      ctx.moveTo(x0, y0);
      ctx.lineTo(x1, y1);
      ctx.stroke();
    });
  }
  sk.joints.forEach((j, i) => {
    const [x, y] = at(pos[i]);
    const isBone = sk.boneOfJoint.has(i);
    ctx.fillStyle = isBone ? COLOURS[sk.side[i]] : "#6b7280";
    ctx.beginPath();
    ctx.arc(x, y, isBone ? 6 : 3.5, 0, 2 * Math.PI);
    ctx.fill();
  });
  ctx.restore();
}

// ------------------------------------------------------------------- sessions

let current = null; // the running Session
let skeleton = null;
let pose = new Map();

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
        skeleton = new Skeleton(m.skeleton);
        pose = new Map();
        ui.latency.textContent = `${m.latency_ms} ms`;
        setStatus(`session ${m.id}: ${m.structure}, lag ${m.lag_ms} ms, audio sent at ${m.sample_rate} Hz`);
        this.onSession?.(m);
        break;
      case "frame":
        this.frames += 1;
        pose = new Map(Object.entries(m.bones));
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
  const view = new DataView(bytes);
  const tag = (at) => String.fromCharCode(...new Uint8Array(bytes, at, 4));
  if (bytes.byteLength < 12 || tag(0) !== "RIFF" || tag(8) !== "WAVE") return undefined;
  for (let at = 12; at + 8 <= bytes.byteLength; ) {
    const size = view.getUint32(at + 4, true);
    if (tag(at) === "fmt " && at + 16 <= bytes.byteLength) return view.getUint32(at + 12, true);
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

ui.file.addEventListener("change", () => {
  const f = ui.file.files?.[0];
  if (f) playFile(f);
  ui.file.value = "";
});
ui.drop.addEventListener("dragover", (e) => {
  e.preventDefault();
  ui.drop.classList.add("over");
});
ui.drop.addEventListener("dragleave", () => ui.drop.classList.remove("over"));
ui.drop.addEventListener("drop", (e) => {
  e.preventDefault();
  ui.drop.classList.remove("over");
  const f = e.dataTransfer?.files?.[0];
  if (f) playFile(f);
});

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
  begin(new Session(`/v1/sessions/${encodeURIComponent(id)}/frames`, null));
  setStatus(`watching ${id}…`);
});

// ------------------------------------------------------------------------ loop

function loop() {
  draw(skeleton, pose);
  requestAnimationFrame(loop);
}
listSessions();
loop();
