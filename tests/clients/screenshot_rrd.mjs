// Opens a run's Rerun recording in the Rerun web viewer (served by `rerun --serve-web`) in
// headless Chromium with software WebGL, as a user would, and takes a screenshot of the blueprint
// at each moment given: `node screenshot_rrd.mjs VIEWER_URL DATA_URL OUT_DIR NAME=TIME...` (TIME as the
// viewer's time field takes a timestamp: `2024-01-08T10:00:00Z`).
// The viewer opens paused with the time panel folded (our blueprint); each moment is reached as
// a person reaches it, by typing it into the time field (the panel's row is found on a first
// screenshot).
import { launchChromium } from './chromium.mjs';
import fs from 'node:fs';
import zlib from 'node:zlib';

const [viewer, data, out, ...moments] = process.argv.slice(2);

/** A PNG (8-bit RGB or RGBA, as Chromium writes them) as { width, height, rgba(x, y) }. */
function decodePng(buf) {
  let pos = 8, width = 0, height = 0, channels = 4;
  const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos), type = buf.toString('ascii', pos + 4, pos + 8);
    const body = buf.subarray(pos + 8, pos + 8 + len);
    if (type === 'IHDR') {
      width = body.readUInt32BE(0); height = body.readUInt32BE(4);
      channels = body[9] === 6 ? 4 : 3;
    } else if (type === 'IDAT') idat.push(body);
    pos += 12 + len;
  }
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels, px = Buffer.alloc(stride * height);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)], src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let i = 0; i < stride; i++) {
      const a = i >= channels ? px[y * stride + i - channels] : 0;
      const b = y > 0 ? px[(y - 1) * stride + i] : 0;
      const c = y > 0 && i >= channels ? px[(y - 1) * stride + i - channels] : 0;
      let v = src[i];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) { const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c); v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c; }
      px[y * stride + i] = v & 255;
    }
  }
  return { width, height, rgba: (x, y) => px.subarray((y * width + x) * channels, (y * width + x) * channels + 3) };
}

/** The time panel's row (folded by our blueprint to one row at the window's bottom: controls,
 * the events, the time field): the lowest band of rows, below three quarters of the height, with
 * at least 15 separate dark grey marks (its events) under the 3D view; the band's top row. Found
 * from the bottom up: the 3D view above it has rows of dark marks too (the floor's cells). */
function findTimePanel(img) {
  const dark = (x, y) => {
    const [r, g, b] = img.rgba(x, y);
    return r < 150 && g < 150 && b < 150 && Math.max(r, g, b) - Math.min(r, g, b) < 30;
  };
  const marked = (y) => {
    let marks = 0;
    for (let x = 150; x < 860; x++) if (dark(x, y) && !dark(x - 1, y)) marks++;
    return marks >= 15;
  };
  const top = Math.floor(img.height * 0.75);
  let y = img.height - 1;
  while (y >= top && !marked(y)) y--;
  if (y < top) throw new Error('no time panel found in the screenshot');
  // Up through the band (its marks are dots on a line: a row or two may miss).
  for (let gap = 0; y - 1 >= top && gap <= 2; ) {
    if (marked(y - 1 - gap)) { y -= 1 + gap; gap = 0; } else gap++;
  }
  return y;
}

const settle = Number(process.env.SETTLE_MS || 25000);
fs.mkdirSync(out, { recursive: true });
const browser = await launchChromium();
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1600, height: 900 });
  // The viewer's errors are printed as they come, with the time since the start: when a moment
  // fails, they say whether the viewer had stopped (a panic in its wasm) or was only slow.
  const t0 = Date.now();
  const stamp = () => `${((Date.now() - t0) / 1000).toFixed(0)} s`;
  // The viewer, offline here, fails to fetch what it would from the internet (its console says
  // so at every opening): those are counted, not printed.
  const errors = [];
  let offline = 0;
  // A viewer that panicked shows its last frame for ever (`dead`): nothing it shows is kept.
  let dead = false;
  page.on('pageerror', (e) => { errors.push(String(e)); dead = true; console.log(`[${stamp()}] page error: ${e}`); });
  page.on('console', (m) => {
    if (m.type() !== 'error') return;
    if (/Failed to load resource: net::ERR_NAME_NOT_RESOLVED|Failed to fetch/.test(m.text())) offline++;
    else console.log(`[${stamp()}] viewer console error: ${m.text()}`);
  });
  // The panel's row, once the viewer has settled on its layout: the same row found on three
  // screenshots in a row, 3 s apart (the recording's blueprint arrives after the first frames,
  // and the default layout before it has another panel there).
  const panelRow = async () => {
    const rows = [];
    for (let tries = 0; tries < 40; tries++) {
      let row = -1;
      try {
        row = findTimePanel(decodePng(await page.screenshot()));
      } catch {}
      rows.push(row);
      const last = rows.slice(-3);
      if (row >= 0 && last.length === 3 && last.every((r) => r === row)) return row;
      await new Promise((r) => setTimeout(r, 3000));
    }
    throw new Error(`the viewer never showed its time panel in one place (rows found: ${rows.join(' ')})`);
  };
  const x = 1600 - 120;
  let y = -1;
  // The viewer opened on the recording: it loads its wasm, then the recording, then draws; then
  // its time panel is found.
  const open = async () => {
    dead = false;
    await page.goto(`${viewer}/?url=${encodeURIComponent(data)}&renderer=webgl`, { waitUntil: 'load', timeout: 120000 });
    await page.waitForSelector('canvas', { timeout: 120000 });
    await new Promise((r) => setTimeout(r, settle));
    y = await panelRow();
    console.log(`[${stamp()}] the time panel is the row at y = ${y}; its time field at x = ${x}`);
  };
  // The time field's pixels, to see that a typed time took.
  const field = async () => {
    const img = decodePng(await page.screenshot());
    let sum = 0;
    for (let yy = y - 8; yy <= y + 8; yy++) for (let xx = x - 60; xx < x + 100; xx++) sum = (sum * 31 + img.rgba(xx, yy)[0]) % 1000000007;
    return sum;
  };
  // The time typed into the time field at the panel's right end, as a person types it; again if
  // the field did not change (the viewer busy, the field not yet focused), up to `tries` times.
  // The field is compared with what it showed before the first try: a slow viewer may take a
  // typed time only after the wait, and a second try must not then count as "no change".
  const reach = async (name, when, tries) => {
    if (dead) return false;
    const before = await field();
    for (let attempt = 0; attempt < tries; attempt++) {
      await page.mouse.click(x, y);
      await new Promise((r) => setTimeout(r, 500));
      await page.keyboard.down('Control');
      await page.keyboard.press('KeyA');
      await page.keyboard.up('Control');
      // The whole time goes in as one text input, as a paste does: typed a key at a time, the
      // viewer (rerun 0.36.3) parses each partial text as it comes, and some partial texts made
      // its wasm panic ("RuntimeError: unreachable"), seen in CI and here.
      await page.keyboard.sendCharacter(when);
      await new Promise((r) => setTimeout(r, 500));
      await page.keyboard.press('Enter');
      // Nothing selected, no tooltip: the pointer leaves for the window's top bar.
      await page.keyboard.press('Escape');
      await page.mouse.move(800, 5);
      // Software WebGL on two busy cores can take many seconds a frame: watch for up to 30 s.
      for (let t = 0; t < 10; t++) {
        await new Promise((r) => setTimeout(r, 3000));
        if (dead) return false;
        if ((await field()) !== before) {
          await new Promise((r) => setTimeout(r, 3000));
          return true;
        }
      }
      // The field did not take the time: the layout may have moved since; find the row again.
      if (attempt >= 1 && attempt + 1 < tries) {
        y = await panelRow();
        console.log(`[${stamp()}] ${name}: the time field did not change; the time panel is now found at y = ${y}`);
      }
    }
    return false;
  };
  await open();
  for (const m of moments) {
    const [name, when] = m.split('=');
    let reached = await reach(name, when, 4);
    // A panic while the shot was taken leaves a frame that may be stale: not kept.
    if (reached) await page.screenshot({ path: `${out}/${name}.png` });
    if (dead) reached = false;
    if (!reached) {
      // What the viewer showed is kept beside the shots, to be looked at; exit status 3 says
      // "the viewer failed, not the recording": viewer_shots.sh starts it all again.
      const shot = `${out}/${name}-not-taken.png`;
      await page.screenshot({ path: shot });
      console.log(`[${stamp()}] ${name}: the time field at y = ${y} did not take ${when}${dead ? ' (the viewer panicked)' : ''}; the viewer as it was: ${shot}`);
      process.exitCode = 3;
      break;
    }
    console.log(`[${stamp()}] ${name}: ${out}/${name}.png at sim_time ${when}`);
  }
  if (errors.length) console.log(`page errors: ${errors.join(' | ')}`);
  console.log(`${offline} fetches of the offline viewer failed (its console errors, not printed)`);
} finally {
  await browser.close();
}
