// Opens the teleop viewer (viser) in Debian's headless Chromium and saves a screenshot of the
// scene: WebGL through SwiftShader, as on a machine without a GPU. Started by
// tests/teacher_ui/test_teleop_browser.py with TELEOP_URL and OUT_FILE.
import { chromium } from "playwright-core";

const URL = process.env.TELEOP_URL;
const OUT = process.env.OUT_FILE;
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
});
const result = { external_requests: [], console_errors: [] };
try {
  const width = Number(process.env.WIDTH ?? 1280);
  const page = await browser.newPage({ viewport: { width, height: 800 } });
  await page.route((url) => !url.href.startsWith(URL), (route) => {
    result.external_requests.push(route.request().url());
    return route.abort();
  });
  page.on("console", (m) => { if (m.type() === "error") result.console_errors.push(m.text()); });
  await page.goto(URL);
  await page.waitForSelector("canvas", { timeout: 60000 });
  // The scene arrives over the websocket after the page: wait until the GUI shows the status.
  await page.getByText("Step", { exact: false }).first().waitFor({ timeout: 60000 });
  await page.waitForTimeout(Number(process.env.SETTLE_MS ?? 4000));
  await page.screenshot({ path: OUT });
  // Where the control panel is against the scene's canvas: docked beside it, never over it.
  result.layout = await page.evaluate(() => {
    const canvas = [...document.querySelectorAll("canvas")].sort((a, b) =>
      b.getBoundingClientRect().width * b.getBoundingClientRect().height
      - a.getBoundingClientRect().width * a.getBoundingClientRect().height)[0].getBoundingClientRect();
    let el = [...document.querySelectorAll("*")].find((e) => e.children.length === 0 && e.textContent.startsWith("Step"));
    while (el && el.parentElement && el.getBoundingClientRect().height < 300) el = el.parentElement;
    const panel = el.getBoundingClientRect();
    const overlap = Math.max(0, Math.min(canvas.right, panel.right) - Math.max(canvas.left, panel.left))
      * Math.max(0, Math.min(canvas.bottom, panel.bottom) - Math.max(canvas.top, panel.top));
    return { canvas: [canvas.left, canvas.top, canvas.width, canvas.height],
      panel: [panel.left, panel.top, panel.width, panel.height], overlap_share: overlap / (canvas.width * canvas.height) };
  });
  // A panel button first (CLICK, e.g. "Record"), then keys (KEYS, e.g. "EEW"): each one press
  // in the page, KEY_MS apart, as a teacher types them; the time of each press is recorded.
  if (process.env.CLICK) await page.getByRole("button", { name: process.env.CLICK, exact: true }).click();
  result.key_times = [];
  const keys = process.env.KEYS ?? "";
  if (keys) await page.mouse.click(result.layout.canvas[0] + result.layout.canvas[2] / 2, result.layout.canvas[3] - 40);
  for (const key of keys) {
    result.key_times.push(Date.now() / 1000);
    await page.keyboard.press(key === " " ? "Space" : key);
    await page.waitForTimeout(Number(process.env.KEY_MS ?? 300));
  }
  if (keys) {
    // The last press is carried out once the episode holds again: wait for that, not a fixed
    // time (on a loaded machine the last move took longer than 1.5 s, and the hint still moved).
    const moving = () => [...document.querySelectorAll("*")]
      .some((e) => e.children.length === 0 && /^Moving/.test(e.textContent ?? ""));
    await page.waitForTimeout(300);
    await page.waitForFunction(`!(${moving.toString()})()`, null, { timeout: Number(process.env.AFTER_MS ?? 30000) })
      .catch(() => {}); // still moving: the caller's check of the hint says so
  }
  result.hint = await page.evaluate(() => [...document.querySelectorAll("*")].filter((e) => e.children.length === 0)
    .map((e) => e.textContent).filter((t) => /^(Recording|Practise|Waiting|Moving|The episode)/.test(t ?? "")));
  result.ok = true;
} catch (e) {
  result.error = String(e);
} finally {
  await browser.close();
  console.log(JSON.stringify(result));
}
