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
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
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
  result.ok = true;
} catch (e) {
  result.error = String(e);
} finally {
  await browser.close();
  console.log(JSON.stringify(result));
}
