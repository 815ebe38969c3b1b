// The cost of the label page's strips in a real Chromium: for a run whose pairs carry the
// learner's explanation (strips drawn on every frame of the shared clock) and one whose pairs
// do not, the page plays its pair for PLAY_MS and records each strip redraw's duration (the
// "ailp:strip-draw" user-timing measure) and the interval between animation frames.
// RUNS is "with:ID,without:ID"; the result goes to OUT_DIR/result.json (bench/strip_draw.py).
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { BASE, OUT, TOKEN, launch, recorder } from "./harness.mjs";

const RUNS = Object.fromEntries((process.env.RUNS ?? "").split(",").map((p) => p.split(":")));
const PLAY_MS = Number(process.env.PLAY_MS ?? 10000);
const browser = await launch();
const { result, step } = recorder({ pages: {} });
try {
  for (const [name, run] of Object.entries(RUNS)) {
    const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
    // Every measure from the page's first script on: the page clears its buffer as it fills.
    await page.addInitScript(() => {
      window.__draws = [];
      new PerformanceObserver((l) => { for (const e of l.getEntries()) window.__draws.push(e.duration); })
        .observe({ entryTypes: ["measure"] });
    });
    await page.goto(`${BASE}/`);
    await page.waitForSelector("#token");
    await page.fill("#token", TOKEN);
    await page.click("#sign-in");
    await page.waitForSelector("#create-run");
    await page.goto(`${BASE}/#/label/${run}`);
    await page.waitForFunction(() => window.__ailp && window.__ailp.shown !== null, null, { timeout: 60_000 });
    await page.waitForFunction(() => [...document.querySelectorAll(".clip-box video")].every((v) => v.readyState >= 2));
    const strips = await page.$$eval(".clip-box .strip", (els) => els.length);
    const measured = await page.evaluate(async (ms) => {
      window.__draws.length = 0;
      const frames = [];
      let last = performance.now();
      await new Promise((done) => {
        const end = last + ms;
        const tick = (t) => {
          frames.push(t - last);
          last = t;
          if (t < end) requestAnimationFrame(tick); else done();
        };
        requestAnimationFrame(tick);
      });
      const playing = [...document.querySelectorAll(".clip-box video")].map((v) => !v.paused);
      return { frames, draws: [...window.__draws], playing };
    }, PLAY_MS);
    result.pages[name] = { run: Number(run), strips, ...measured };
    step(`${name}: ${measured.draws.length} draws over ${measured.frames.length} frames`);
    await page.close();
  }
} finally {
  writeFileSync(join(OUT, "result.json"), JSON.stringify(result));
  await browser.close();
}
