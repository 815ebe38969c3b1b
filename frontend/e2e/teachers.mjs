// The Teachers card in a real Chromium: the admin opens a run that simulated teachers taught and
// reads each teacher's agreement with the oracle and fitted noise model, at a desktop width and
// on a phone, then downloads the teachers' report. RUN_ID names the run; what the card showed goes to OUT_DIR/result.json and is
// checked against the API by tests/service/test_teacher_fits.py.
import { readFileSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { BASE, OUT, TOKEN, launch, recorder } from "./harness.mjs";

const RUN = process.env.RUN_ID;
const browser = await launch();
const { result, step, axe } = recorder({ layouts: {} });
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await page.goto(`${BASE}/`);
  await page.waitForSelector("#token");
  await page.fill("#token", TOKEN);
  await page.click("#sign-in");
  await page.waitForSelector("#create-run");
  step("signed in");
  for (const [w, hgt] of [[1280, 800], [390, 844]]) {
    await page.setViewportSize({ width: w, height: hgt });
    await page.goto(`${BASE}/#/runs/${RUN}`);
    await page.waitForSelector("#teachers tbody tr");
    const rows = await page.evaluate(() => [...document.querySelectorAll("#teachers tbody tr")].map((tr) => {
      const cell = (col) => tr.querySelector(`td[data-col="${col}"]`);
      return { name: tr.querySelector("td").textContent, agreement: cell("Agrees with oracle").textContent,
        model: cell("Noise (B-Pref fit)").textContent, detail: cell("Noise (B-Pref fit)").title,
        gold: cell("Gold").textContent, gate: cell("Gold gate").textContent, used: cell("Used").textContent };
    }));
    const fits = await page.evaluate(() => {
      const t = document.querySelector("#teachers");
      return document.documentElement.scrollWidth <= window.innerWidth
        && t.getBoundingClientRect().right <= window.innerWidth && t.scrollWidth <= t.parentElement.clientWidth;
    });
    await page.screenshot({ path: join(OUT, `teachers-${w}x${hgt}.png`), fullPage: true });
    result.layouts[`${w}x${hgt}`] = { rows, fits };
    await axe(page, `teachers-${w}`);
    step(`teachers card at ${w} px`);
  }
  // The report, as the admin downloads it from the card.
  const [download] = await Promise.all([page.waitForEvent("download"), page.click("#teachers-report")]);
  result.report = { name: download.suggestedFilename(), body: JSON.parse(readFileSync(await download.path(), "utf8")) };
  step("report downloaded");
} finally {
  writeFileSync(join(OUT, "result.json"), JSON.stringify(result, null, 1));
  await browser.close();
}
