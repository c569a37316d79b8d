// Drives the gestus demo page in a real headless Chromium (Debian's
// /usr/bin/chromium through playwright-core), fed by Chromium's fake
// microphone playing a WAV. Run by tests/server/demo_browser.rs:
//
//   node demo.mjs URL WAV OUT_DIR
//
// 1. microphone: clicks "Start microphone", waits for frames, measures how
//    many canvas pixels change over 1.5 s of frames, screenshots the page,
//    stops and waits for the session's `end`;
// 2. WAV file: gives the file input WAV, waits for `end`.
// Prints one JSON line of measurements on stdout (the Rust test asserts on
// them); exits non-zero with a message if the page errs or never gets there.

import { chromium } from "playwright-core";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";

const [url, wav, outDir] = process.argv.slice(2);
if (!url || !wav || !outDir) {
  console.error("usage: node demo.mjs URL WAV OUT_DIR");
  process.exit(2);
}

const CHROMIUM = process.env.CHROMIUM ?? "/usr/bin/chromium";
const PATIENCE_MS = 60_000;
const SHOT = { x: 0, y: 0, width: 1180, height: 680 };

const profile = mkdtempSync(join(tmpdir(), "gestus-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: CHROMIUM,
  headless: true,
  viewport: { width: 1180, height: 820 },
  args: [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--autoplay-policy=no-user-gesture-required",
    "--use-fake-ui-for-media-stream",
    "--use-fake-device-for-media-stream",
    `--use-file-for-fake-audio-capture=${wav}`,
  ],
});

const problems = [];
try {
  const page = context.pages()[0] ?? (await context.newPage());
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error") problems.push(`console error: ${m.text()}`);
  });
  await page.goto(url);

  const frames = () => page.$eval("#frames", (e) => Number(e.dataset.count ?? e.textContent));
  const errorText = () => page.$eval("#error", (e) => (e.hidden ? "" : e.textContent));
  const waitFor = async (what, ok) => {
    const deadline = Date.now() + PATIENCE_MS;
    while (Date.now() < deadline) {
      const err = await errorText();
      if (err) throw new Error(`the page shows an error while waiting for ${what}: ${err}`);
      if (await ok()) return;
      await page.waitForTimeout(100);
    }
    throw new Error(`timed out waiting for ${what} (frames: ${await frames()})`);
  };
  const status = () => page.$eval("#status", (e) => e.textContent);
  // Canvas pixels, to compare drawings.
  const pixels = () =>
    page.$eval("#skeleton", (c) => Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data));
  const changed = (a, b) => {
    let n = 0;
    for (let i = 0; i < a.length; i += 4) {
      if (a[i] !== b[i] || a[i + 1] !== b[i + 1] || a[i + 2] !== b[i + 2]) n++;
    }
    return n;
  };

  // 1. The microphone.
  const idle = await pixels();
  await page.click("#mic");
  await waitFor("40 frames from the microphone", async () => (await frames()) >= 40);
  const framesA = await frames();
  const drawingA = await pixels();
  await page.waitForTimeout(1500);
  const framesB = await frames();
  const drawingB = await pixels();
  const classText = await page.$eval("#class", (e) => e.textContent);
  const gauges = await page.$$eval(".gauge output", (os) => os.map((o) => Number(o.textContent)));
  await page.screenshot({ path: join(outDir, "demo-mic.png"), clip: SHOT });
  await page.click("#mic");
  await waitFor("the microphone session's end", async () => (await status()).startsWith("ended after"));
  const micFrames = await frames();

  // 2. A WAV file. The status still reads the microphone session's end
  // until the page has decoded the file: wait for it to move on first, or
  // that old "ended after" passes for the file session's end.
  const micStatus = await status();
  await page.setInputFiles("#file", wav);
  await waitFor("the WAV session's start", async () => (await status()) !== micStatus);
  await waitFor("the WAV session's end", async () => (await status()).startsWith("ended after"));
  const fileFrames = await frames();
  const fileStatus = await status();
  await page.screenshot({ path: join(outDir, "demo-file.png"), clip: SHOT });

  if (problems.length) throw new Error(problems.join("; "));
  console.log(
    JSON.stringify({
      idleVsLive: changed(idle, drawingA),
      liveChange: changed(drawingA, drawingB),
      framesA,
      framesB,
      micFrames,
      class: classText,
      gauges,
      fileFrames,
      fileStatus,
    }),
  );
} catch (e) {
  console.error(`${e.message}${problems.length ? ` (also: ${problems.join("; ")})` : ""}`);
  process.exitCode = 1;
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
