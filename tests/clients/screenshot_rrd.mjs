// Opens a run's Rerun recording in the Rerun web viewer (served by `rerun --serve-web`) in
// headless Chromium with software WebGL, as a user would, and takes a screenshot of the blueprint
// at each moment given: `node screenshot_rrd.mjs VIEWER_URL DATA_URL OUT_DIR NAME=SECONDS...`.
// The viewer opens paused with the time panel folded (our blueprint); each moment is reached as
// a person reaches it, by typing it into the time field (the panel's row is found on a first
// screenshot).
import puppeteer from 'puppeteer-core';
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

/** The time panel's row (folded by our blueprint to one row: controls, the events, the time
 * field): the first row from three quarters of the height down with at least 15 separate dark
 * grey marks under the 3D view (its events). */
function findTimePanel(img) {
  const dark = (x, y) => {
    const [r, g, b] = img.rgba(x, y);
    return r < 150 && g < 150 && b < 150 && Math.max(r, g, b) - Math.min(r, g, b) < 30;
  };
  for (let y = Math.floor(img.height * 0.75); y < img.height; y++) {
    let marks = 0;
    for (let x = 150; x < 860; x++) if (dark(x, y) && !dark(x - 1, y)) marks++;
    if (marks >= 15) return y;
  }
  throw new Error('no time panel found in the screenshot');
}

const settle = Number(process.env.SETTLE_MS || 25000);
fs.mkdirSync(out, { recursive: true });
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: [
    '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update',
    '--disable-sync', '--window-size=1600,900',
  ],
});
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1600, height: 900 });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(`${viewer}/?url=${encodeURIComponent(data)}&renderer=webgl`, { waitUntil: 'load', timeout: 120000 });
  await page.waitForSelector('canvas', { timeout: 120000 });
  // The viewer loads its wasm, then the recording, then draws: wait for its time panel.
  await new Promise((r) => setTimeout(r, settle));
  let y = -1;
  for (let tries = 0; y < 0 && tries < 30; tries++) {
    try {
      y = findTimePanel(decodePng(await page.screenshot()));
    } catch {
      await new Promise((r) => setTimeout(r, 3000));
    }
  }
  if (y < 0) throw new Error('the viewer never showed its time panel');
  const x = 1600 - 120;
  console.log(`the time panel is the row at y = ${y}; its time field at x = ${x}`);
  // The time field's pixels, to see that a typed time took.
  const field = async () => {
    const img = decodePng(await page.screenshot());
    let sum = 0;
    for (let yy = y - 8; yy <= y + 8; yy++) for (let xx = x - 60; xx < x + 100; xx++) sum = (sum * 31 + img.rgba(xx, yy)[0]) % 1000000007;
    return sum;
  };
  for (const m of moments) {
    const [name, secs] = m.split('=');
    // The time typed into the time field at the panel's right end, as a person types it; again
    // if the field did not change (the viewer busy, the field not yet focused).
    for (let attempt = 0; ; attempt++) {
      const before = await field();
      await page.mouse.click(x, y);
      await new Promise((r) => setTimeout(r, 500));
      await page.keyboard.down('Control');
      await page.keyboard.press('KeyA');
      await page.keyboard.up('Control');
      await page.keyboard.type(`+${secs}s`, { delay: 50 });
      await page.keyboard.press('Enter');
      // Nothing selected, no tooltip: the pointer leaves for the window's top bar.
      await page.keyboard.press('Escape');
      await page.mouse.move(800, 5);
      await new Promise((r) => setTimeout(r, 6000));
      if ((await field()) !== before || attempt >= 3) break;
    }
    await page.screenshot({ path: `${out}/${name}.png` });
    console.log(`${name}: ${out}/${name}.png at sim_time +${secs}s`);
  }
  if (errors.length) console.log(`page errors: ${errors.join(' | ')}`);
} finally {
  await browser.close();
}
