// Watches a live run in the Rerun web viewer, as a person watches it: opens the viewer on a gRPC
// proxy in headless Chromium (software WebGL) before the run streams there, says so by creating
// READY_FILE, then takes a screenshot every few seconds until DONE_FILE appears (the run is
// over) and one more after it. `shots.json` in OUT_DIR lists the screenshots, each with whether
// the run was still going when it was taken.
// usage: node live_viewer.mjs VIEWER_URL DATA_URL OUT_DIR READY_FILE DONE_FILE
import { launchChromium } from './chromium.mjs';
import fs from 'node:fs';

const [viewer, data, out, ready, done] = process.argv.slice(2);
const every = Number(process.env.EVERY_MS || 3000);
const settle = Number(process.env.SETTLE_MS || 180000);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
fs.mkdirSync(out, { recursive: true });
const browser = await launchChromium();
const shots = [];
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1600, height: 900 });
  const url = data ? `${viewer}/?url=${encodeURIComponent(data)}&renderer=webgl` : `${viewer}&renderer=webgl`;
  await page.goto(url, { waitUntil: 'load', timeout: 120000 });
  await page.waitForSelector('canvas', { timeout: 120000 });
  // The viewer's wasm loads before it connects: give it time, then let the run start.
  await sleep(Number(process.env.LOAD_MS || 15000));
  fs.writeFileSync(ready, '');
  console.log(`the viewer is open at ${url}: the run may start`);
  const t0 = Date.now();
  for (let i = 0; ; i++) {
    await sleep(every);
    const running = !fs.existsSync(done);
    const file = `${out}/live-${String(i).padStart(2, '0')}.png`;
    await page.screenshot({ path: file });
    shots.push({ file, running, s: (Date.now() - t0) / 1000 });
    console.log(`${file}: ${running ? 'the run still going' : 'the run over'} (${((Date.now() - t0) / 1000).toFixed(0)} s)`);
    if (!running) break;
    if (Date.now() - t0 > 900000) throw new Error('the run did not end within 15 minutes');
  }
  // The viewer may lag the stream (software rendering on a small machine): after the run, it has
  // caught up when its views stop changing (two shots 5 s apart the same, the top bar with its
  // latency figure aside), at most `settle` ms.
  const views = { clip: { x: 0, y: 40, width: 1600, height: 820 } };
  let last = await page.screenshot(views);
  for (const t1 = Date.now(); Date.now() - t1 < settle; ) {
    await sleep(5000);
    const now = await page.screenshot(views);
    if (Buffer.compare(now, last) === 0) break;
    last = now;
  }
  // Three shots 15 s apart once it settled (or the wait ran out): a viewer still catching up on
  // a slow machine may be caught between two frames of the map's cells.
  for (let k = 0; k < 3; k++) {
    if (k > 0) await sleep(15000);
    const file = `${out}/after${k ? `-${k}` : ''}.png`;
    await page.screenshot({ path: file });
    shots.push({ file, running: false, after: true, s: (Date.now() - t0) / 1000 });
    console.log(`${file}: the viewer settled (${((Date.now() - t0) / 1000).toFixed(0)} s)`);
  }
} finally {
  fs.writeFileSync(`${out}/shots.json`, JSON.stringify(shots, null, 1));
  await browser.close();
}
