// Debian's Chromium, headless, as both viewer checks start it: software WebGL (SwiftShader), a
// 1600 x 900 window, and none of the background connections this machine's closed network refuses.
//
// Chromium now and then dies while it starts (CI saw it once: "Failed to launch the browser
// process: Code: null", crashpad's dump in its stderr, before any page was opened). That is the
// browser's start, not what the viewer shows: the launch is tried again, CHROMIUM_TRIES times in
// all (3 unless set), each failure printed whole. Nothing after the launch is retried here.
import puppeteer from 'puppeteer-core';

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

export async function launchChromium() {
  const tries = Math.max(1, Number(process.env.CHROMIUM_TRIES || 3));
  for (let attempt = 1; ; attempt++) {
    try {
      return await puppeteer.launch({
        executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
        headless: true,
        // A screenshot of software WebGL on two busy cores can take minutes: not a protocol error.
        protocolTimeout: 600000,
        // A start on two busy cores can be slow too: not a failure before a minute.
        timeout: 60000,
        args: [
          '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
          '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update',
          '--disable-sync', '--window-size=1600,900',
        ],
      });
    } catch (e) {
      console.log(`Chromium did not start (attempt ${attempt} of ${tries}): ${e}`);
      if (attempt >= tries) throw e;
      await sleep(5000);
    }
  }
}
