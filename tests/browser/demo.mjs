// Drives the gestus demo page in a real headless Chromium (Debian's
// /usr/bin/chromium through playwright-core; WebGL 2 through SwiftShader),
// fed by Chromium's fake microphone playing a WAV. Run by
// tests/server/demo_browser.rs:
//
//   node demo.mjs URL WAV OUT_DIR EXAMPLE_DIR EXAMPLE_PORT
//
// 1. microphone, 3-D mannequin: clicks "Start microphone", waits for
//    frames, measures how many pixels of the 3-D canvas change and how far
//    the mannequin's upper arms turn over 1.5 s of frames, screenshots the
//    page; then examples/threejs (served from EXAMPLE_DIR on
//    127.0.0.1:EXAMPLE_PORT, three.js imported from the gestus server)
//    watches that session: its frames and canvas changes; stops and waits
//    for the session's `end`;
// 2. avatar and WAV file: gives the avatar input a VRM 1.0 file that
//    make-vrm.mjs builds, waits for it to load, gives the file input WAV,
//    measures the avatar's upper-arm bones turning and the canvas changing,
//    waits for `end` and compares the avatar's arms with the mannequin's;
// 3. without WebGL (a second browser): the page falls back to the 2-D
//    drawing, which moves with a WAV's frames.
// Every request the pages make is recorded. Prints one JSON line of
// measurements on stdout (the Rust test asserts on them); exits non-zero
// with a message if a page errs or never gets there.

import { chromium } from "playwright-core";
import { createServer } from "node:http";
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { extname, join, normalize } from "node:path";
import { makeVrm } from "./make-vrm.mjs";

const [url, wav, outDir, exampleDir, examplePort] = process.argv.slice(2);
if (!url || !wav || !outDir || !exampleDir || !examplePort) {
  console.error("usage: node demo.mjs URL WAV OUT_DIR EXAMPLE_DIR EXAMPLE_PORT");
  process.exit(2);
}

const CHROMIUM = process.env.CHROMIUM ?? "/usr/bin/chromium";
const PATIENCE_MS = 60_000;
const SHOT = { x: 0, y: 0, width: 1180, height: 680 };
const COMMON_ARGS = [
  "--headless",
  "--no-sandbox",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
  "--autoplay-policy=no-user-gesture-required",
];
// WebGL on the CPU: SwiftShader, through ANGLE.
const WEBGL_ARGS = ["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"];
const MIC_ARGS = [
  "--use-fake-ui-for-media-stream",
  "--use-fake-device-for-media-stream",
  `--use-file-for-fake-audio-capture=${wav}`,
];

const origin = new URL(url).origin;
const problems = [];
const requests = [];

function watch(page, name) {
  page.on("pageerror", (e) => problems.push(`${name}: page error: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error") problems.push(`${name}: console error: ${m.text()}`);
  });
  page.on("request", (r) => requests.push({ from: name, url: r.url() }));
}

// The page's helpers: frames, status, errors, canvas snapshots (kept in the
// page, compared there), the upper arms' world rotations.
function probe(page) {
  const p = {
    frames: () => page.$eval("#frames", (e) => Number(e.dataset.count ?? e.textContent)),
    status: () => page.$eval("#status", (e) => e.textContent),
    error: () => page.$eval("#error", (e) => (e.hidden ? "" : e.textContent)),
    async waitFor(what, ok) {
      const deadline = Date.now() + PATIENCE_MS;
      while (Date.now() < deadline) {
        const err = await p.error();
        if (err) throw new Error(`the page shows an error while waiting for ${what}: ${err}`);
        if (await ok()) return;
        await page.waitForTimeout(100);
      }
      throw new Error(`timed out waiting for ${what} (frames: ${await p.frames()}, status: ${await p.status()})`);
    },
    arms: () => page.evaluate(() => ({ left: window.gestusView.upperArm?.("left"), right: window.gestusView.upperArm?.("right") })),
  };
  return p;
}

// Copies the shown canvas (WebGL keeps its drawing buffer: the page asks
// for preserveDrawingBuffer) into a 2-D one and keeps its pixels as `name`.
const snap = (page, selector, name) =>
  page.evaluate(
    ([selector, name]) => {
      const c = document.querySelector(selector);
      const copy = document.createElement("canvas");
      copy.width = c.width;
      copy.height = c.height;
      const ctx = copy.getContext("2d");
      ctx.drawImage(c, 0, 0);
      (window.__snaps ??= {})[name] = ctx.getImageData(0, 0, c.width, c.height).data;
    },
    [selector, name],
  );
// Pixels whose colour differs between two snapshots.
const changed = (page, a, b) =>
  page.evaluate(
    ([a, b]) => {
      const x = window.__snaps[a];
      const y = window.__snaps[b];
      let n = 0;
      for (let i = 0; i < x.length; i += 4) if (x[i] !== y[i] || x[i + 1] !== y[i + 1] || x[i + 2] !== y[i + 2]) n++;
      return n;
    },
    [a, b],
  );

// Degrees between two rotations [x, y, z, w].
function angle(a, b) {
  const dot = Math.abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]);
  return (2 * Math.acos(Math.min(1, dot)) * 180) / Math.PI;
}
// The widest turn among samples of each upper arm, against the first.
function turns(samples) {
  const out = {};
  for (const side of ["left", "right"]) {
    const first = samples[0][side];
    out[side] = Math.round(Math.max(...samples.map((s) => angle(first, s[side]))) * 10) / 10;
  }
  return out;
}
async function sampleArms(page, p, ms) {
  const samples = [];
  const end = Date.now() + ms;
  while (Date.now() < end) {
    samples.push(await p.arms());
    await page.waitForTimeout(100);
  }
  return samples;
}

// examples/threejs, served as a web developer would serve it.
const TYPES = { ".html": "text/html", ".js": "text/javascript" };
const files = createServer((req, res) => {
  const path = normalize(new URL(req.url, "http://x").pathname).replace(/^\/+/, "") || "index.html";
  try {
    const body = readFileSync(join(exampleDir, path));
    res.writeHead(200, { "content-type": TYPES[extname(path)] ?? "application/octet-stream" });
    res.end(body);
  } catch {
    res.writeHead(404).end();
  }
});
await new Promise((ok) => files.listen(Number(examplePort), "127.0.0.1", ok));
const exampleOrigin = `http://127.0.0.1:${examplePort}`;

const scratch = mkdtempSync(join(tmpdir(), "gestus-chromium-"));
const launch = (dir, args) =>
  chromium.launchPersistentContext(join(scratch, dir), {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1180, height: 820 },
    args: [...COMMON_ARGS, ...args],
  });
const contexts = [];

try {
  const context = await launch("webgl", [...WEBGL_ARGS, ...MIC_ARGS]);
  contexts.push(context);
  const page = context.pages()[0] ?? (await context.newPage());
  watch(page, "demo");
  await page.goto(url);
  await page.waitForFunction(() => window.gestusView);
  const p = probe(page);
  const viewKind = await page.evaluate(() => window.gestusView.kind);
  const scene = viewKind === "3d" ? "#scene" : "#skeleton";

  // 1. The microphone, on the mannequin.
  await snap(page, scene, "idle");
  await page.click("#mic");
  await p.waitFor("40 frames from the microphone", async () => (await p.frames()) >= 40);
  const framesA = await p.frames();
  await snap(page, scene, "A");
  const micArms = await sampleArms(page, p, 1500);
  const framesB = await p.frames();
  await snap(page, scene, "B");
  const classText = await page.$eval("#class", (e) => e.textContent);
  const gauges = await page.$$eval(".gauge output", (os) => os.map((o) => Number(o.textContent)));
  await page.screenshot({ path: join(outDir, "demo-3d.png"), clip: SHOT });

  // The example watches the microphone session, which runs until it is
  // stopped: however long the example takes to load, it cannot miss it.
  const micSession = (await p.status()).match(/^session (\S+):/)?.[1];
  if (!micSession) throw new Error(`no session id in the status: ${await p.status()}`);
  const example = await context.newPage();
  watch(example, "example");
  await example.goto(`${exampleOrigin}/?server=${encodeURIComponent(origin)}&session=${encodeURIComponent(micSession)}`);
  const exampleFrames = () => example.$eval("#info", (e) => Number(e.dataset.frames ?? 0));
  await p.waitFor("the example's first frames", async () => (await exampleFrames()) >= 20);
  await snap(example, "#view", "exampleA");
  const exampleFramesA = await exampleFrames();
  await p.waitFor("40 more frames in the example", async () => (await exampleFrames()) >= exampleFramesA + 40);
  await snap(example, "#view", "exampleB");
  const exampleFramesB = await exampleFrames();
  const exampleChange = await changed(example, "exampleA", "exampleB");
  await example.screenshot({ path: join(outDir, "example-threejs.png") });
  await example.close();

  await page.click("#mic");
  await p.waitFor("the microphone session's end", async () => (await p.status()).startsWith("ended after"));
  const micFrames = await p.frames();

  // 2. The avatar, then a WAV file.
  const vrmPath = join(scratch, "test-figure.vrm");
  writeFileSync(vrmPath, makeVrm());
  await page.setInputFiles("#vrm", vrmPath);
  await p.waitFor("the avatar", () => page.evaluate(() => Boolean(window.gestusView.vrm)));
  const avatarStatus = await p.status();
  await snap(page, scene, "avatar");
  // The status still reads the avatar's until the page has decoded the
  // file and the session began: wait for that, or the microphone session's
  // old "ended after" would pass for the file session's end.
  await page.setInputFiles("#file", wav);
  await p.waitFor("the WAV session", async () => /^session \S+:/.test(await p.status()));
  await p.waitFor("the WAV's first frames", async () => (await p.frames()) >= 10);
  await snap(page, scene, "avatarA");
  const fileArms = await sampleArms(page, p, 2000);
  await snap(page, scene, "avatarB");
  await p.waitFor("the WAV session's end", async () => (await p.status()).startsWith("ended after"));
  const fileFrames = await p.frames();
  const fileStatus = await p.status();
  // The last frame, on the avatar (through three-vrm's normalised bones,
  // copied to its own at its next update) and on the hidden mannequin
  // (straight onto the session skeleton's nodes): the test figure's bones
  // have identity rest rotations, so the two agree.
  await page.waitForTimeout(200);
  const last = await page.evaluate(() =>
    Object.fromEntries(
      ["avatar", "mannequin"].map((of) => [of, { left: window.gestusView.upperArm("left", of), right: window.gestusView.upperArm("right", of) }]),
    ),
  );
  const avatarVsMannequinDeg = {
    left: angle(last.avatar.left, last.mannequin.left),
    right: angle(last.avatar.right, last.mannequin.right),
  };
  await page.screenshot({ path: join(outDir, "demo-avatar.png"), clip: SHOT });

  const measured = {
    viewKind,
    idleVsLive: await changed(page, "idle", "A"),
    liveChange: await changed(page, "A", "B"),
    framesA,
    framesB,
    micFrames,
    class: classText,
    gauges,
    mannequinTurn: turns(micArms),
    avatarStatus,
    avatarVsMannequin: await changed(page, "B", "avatar"),
    avatarTurn: turns(fileArms),
    avatarVsMannequinDeg,
    avatarChange: await changed(page, "avatarA", "avatarB"),
    fileFrames,
    fileStatus,
    exampleFramesA,
    exampleFramesB,
    exampleChange,
  };

  // 3. No WebGL: the 2-D drawing.
  const flat = await launch("flat", ["--disable-webgl", "--disable-3d-apis"]);
  contexts.push(flat);
  const page2 = flat.pages()[0] ?? (await flat.newPage());
  watch(page2, "2-D demo");
  await page2.goto(url);
  await page2.waitForFunction(() => window.gestusView);
  const p2 = probe(page2);
  measured.fallbackKind = await page2.evaluate(() => window.gestusView.kind);
  measured.fallbackAvatarHidden = await page2.$eval("#avatar", (e) => e.hidden);
  await page2.setInputFiles("#file", wav);
  await p2.waitFor("40 frames in 2-D", async () => (await p2.frames()) >= 40);
  await snap(page2, "#skeleton", "A");
  await page2.waitForTimeout(1500);
  await snap(page2, "#skeleton", "B");
  measured.fallbackChange = await changed(page2, "A", "B");
  await page2.screenshot({ path: join(outDir, "demo-2d.png"), clip: SHOT });

  if (problems.length) throw new Error(problems.join("; "));
  const own = (r) => [`${origin}/`, `${exampleOrigin}/`, "data:", "blob:"].some((start) => r.url.startsWith(start));
  const vendored = (from) => [
    ...new Set(requests.filter((r) => r.from === from && r.url.startsWith(`${origin}/assets/vendor/`)).map((r) => new URL(r.url).pathname)),
  ].sort();
  measured.requests = requests.length;
  measured.foreignRequests = requests.filter((r) => !own(r)).map((r) => r.url);
  measured.demoVendor = vendored("demo");
  measured.exampleVendor = vendored("example");
  measured.fallbackVendor = vendored("2-D demo");
  console.log(JSON.stringify(measured));
} catch (e) {
  console.error(`${e.message}${problems.length ? ` (also: ${problems.join("; ")})` : ""}`);
  process.exitCode = 1;
} finally {
  for (const c of contexts) await c.close();
  files.close();
  rmSync(scratch, { recursive: true, force: true });
}
