// Opens a run's Rerun recording in the Rerun web viewer (served by `rerun --serve-web`) in
// headless Chromium with software WebGL, as a user would, and takes a screenshot of the blueprint
// at each moment given: `node screenshot_rrd.mjs VIEWER_URL GRPC_URL OUT_DIR NAME=SECONDS...`.
// The time cursor is set by the URL's `#when=sim_time@<seconds>s` fragment.
import puppeteer from 'puppeteer-core';
import fs from 'node:fs';

const [viewer, grpc, out, ...moments] = process.argv.slice(2);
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
  for (const m of moments) {
    const [name, secs] = m.split('=');
    const page = await browser.newPage();
    await page.setViewport({ width: 1600, height: 900 });
    const errors = [];
    page.on('pageerror', (e) => errors.push(String(e)));
    const data = encodeURIComponent(`${grpc}#when=sim_time@${secs}s`);
    const url = `${viewer}/?url=${data}&renderer=webgl&hide_welcome_screen=true`;
    await page.goto(url, { waitUntil: 'load', timeout: 120000 });
    await page.waitForSelector('canvas', { timeout: 120000 });
    // The viewer loads its wasm, then the recording, then draws; give it the time it needs.
    await new Promise((r) => setTimeout(r, Number(process.env.SETTLE_MS || 25000)));
    await page.screenshot({ path: `${out}/${name}.png` });
    console.log(`${name}: ${out}/${name}.png at sim_time ${secs} s${errors.length ? `; page errors: ${errors.join(' | ')}` : ''}`);
    await page.close();
  }
} finally {
  await browser.close();
}
