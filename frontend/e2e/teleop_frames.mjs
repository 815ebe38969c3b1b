// The teleop benchmark's client: Debian's headless Chromium opens the viewer and records when
// each websocket frame arrives (Date.now(), the same clock as the Python driver) for SECONDS.
// Started by bench/teleop.py with TELEOP_URL, SECONDS and OUT_FILE.
import { chromium } from "playwright-core";
import { writeFileSync } from "node:fs";

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
});
const frames = [];
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  page.on("websocket", (ws) => ws.on("framereceived", (f) => {
    frames.push([Date.now() / 1000, typeof f.payload === "string" ? f.payload.length : f.payload.byteLength]);
  }));
  await page.goto(process.env.TELEOP_URL);
  await page.waitForSelector("canvas", { timeout: 60000 });
  console.log("connected");
  await page.waitForTimeout(Number(process.env.SECONDS) * 1000);
} finally {
  await browser.close();
  writeFileSync(process.env.OUT_FILE, JSON.stringify(frames));
}
