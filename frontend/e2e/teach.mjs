// The browser test: a real Chromium (Debian's), driven by playwright-core, teaches a run through
// the UI: sign in, create a run, wait for a pair, label with the mouse and the keyboard, undo one,
// watch the counts; screenshots and timings go to OUT_DIR. Started by tests/frontend/test_browser.py.
import { chromium } from "playwright-core";
import { mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { createRequire } from "node:module";
import { join } from "node:path";

// axe-core from node_modules, evaluated in the page (CDP evaluation is outside the page's CSP).
const AXE = readFileSync(createRequire(import.meta.url).resolve("axe-core/axe.min.js"), "utf8");

const BASE = process.env.BASE_URL;
const TOKEN = process.env.ADMIN_TOKEN;
const OUT = process.env.OUT_DIR;
const CONFIG = process.env.RUN_CONFIG ?? "";
mkdirSync(OUT, { recursive: true });

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--autoplay-policy=no-user-gesture-required"],
});
const result = { steps: [], axe: {} };
const step = (name) => { result.steps.push(name); console.log("step:", name); };
// Accessibility of the page as shown now: each rule broken, its impact and how many elements.
const axe = async (page, name) => {
  await page.evaluate(AXE);
  const found = await page.evaluate(async () =>
    (await window.axe.run(document, { resultTypes: ["violations"] })).violations.map((v) =>
      ({ id: v.id, impact: v.impact, nodes: v.nodes.length, first: v.nodes[0]?.target?.join(" ") })));
  result.axe[name] = found;
  if (found.length) console.log(`axe ${name}:`, JSON.stringify(found));
};
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 },
    permissions: ["clipboard-read", "clipboard-write"] });
  // Offline, as on a machine without internet: anything not from the service is refused and counted.
  result.external_requests = [];
  await page.route((url) => !url.href.startsWith(BASE), (route) => {
    result.external_requests.push(route.request().url());
    return route.abort();
  });
  result.csp_violations = [];
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    console.log("browser:", m.text());
    if (m.text().includes("Content Security Policy")) result.csp_violations.push(m.text());
  });
  await page.goto(BASE);
  await page.waitForSelector("#token");
  result.nav_on_sign_in = await page.isVisible("#nav");
  await axe(page, "sign-in");
  await page.fill("#token", TOKEN);
  await page.click("#sign-in");
  await page.waitForSelector("#create-run");
  step("signed in");
  await axe(page, "runs");

  // What the form offers: each method, and the settings shown when it is chosen.
  result.form = {};
  for (const m of await page.$$eval("#method option", (os) => os.map((o) => o.value))) {
    await page.selectOption("#method", m);
    result.form[m] = await page.$$eval("[data-setting]", (rows) =>
      rows.filter((r) => !r.hidden && !r.closest("fieldset[hidden]")).map((r) => r.dataset.setting));
  }
  await page.selectOption("#method", "ailp");
  await page.selectOption("#task", "point-reach");
  await page.fill("#demos", "1");
  await page.fill("#prefs_per_round", "6");
  await page.fill("#query_interval", "300");
  await page.fill("#steps", "100000");
  await page.fill("#run-name", "browser run");
  result.instructions_placeholder = await page.getAttribute("#instructions", "placeholder");
  await page.fill("#instructions", "Better is the dot reaching the ring in a straight line.");
  await page.click("#advanced summary");
  await page.fill("#config", CONFIG);
  const createdAt = Date.now();
  await page.click("#create");
  await page.waitForFunction(() => document.querySelector("#runs-body tr[data-run]")
    || document.querySelector("#create-error").textContent);
  const createError = await page.textContent("#create-error");
  if (createError) throw new Error(`create run: ${createError}`);
  const row = await page.waitForSelector("#runs-body tr[data-run]");
  result.run_id = Number(await row.getAttribute("data-run"));
  result.progress_note = await page.textContent(`tr[data-run="${result.run_id}"] .progress-note`);
  result.created = await page.textContent("#created");
  step("created run");

  await page.goto(`${BASE}/#/label/${result.run_id}`);
  await page.waitForFunction(() => window.__ailp && window.__ailp.shown !== null, null, { timeout: 240_000 });
  result.first_pair_seconds = (Date.now() - createdAt) / 1000;
  result.seed = (await (await fetch(`${BASE}/api/runs/${result.run_id}`,
    { headers: { Authorization: `Bearer ${TOKEN}` } })).json()).config.seed;
  step("first pair playable");
  await page.waitForTimeout(500);
  await page.screenshot({ path: join(OUT, "label.png") });

  const answered = async (n) => {
    try {
      await page.waitForFunction((k) => window.__ailp.answered >= k && window.__ailp.readyTimes.length >= k,
        n, { timeout: 120_000 });
    } catch (e) {
      const state = await page.evaluate(() => ({ probe: window.__ailp,
        error: document.querySelector("#label-error").textContent,
        status: document.querySelector("#label-status").textContent,
        waiting: document.querySelector("#waiting").textContent }));
      throw new Error(`waiting for answer ${n}: ${JSON.stringify(state)}`);
    }
  };
  await axe(page, "label");
  const WATCH_MS = 1500; // a teacher watches the clips before answering (and the next pair preloads)
  const count = () => page.evaluate(() => window.__ailp.answered);
  await page.waitForTimeout(WATCH_MS);
  await page.click("#ans-left"); // the mouse
  await answered(1);
  result.saved = await page.textContent("#saved-text");
  result.saved_undo = await page.isVisible("#saved-undo");
  step("answered with the mouse");
  // Enter after a click answers nothing: not the next pair with the same label.
  await page.keyboard.press("Enter");
  await page.waitForTimeout(WATCH_MS);
  result.answered_after_enter = await count();
  // The keyboard traps: focus left on Speed, on the scrubber, on Loop; the shortcuts still act.
  result.traps = {};
  await page.selectOption("#speed", "1.5");
  await page.focus("#speed");
  await page.keyboard.press("ArrowRight");
  await answered(2);
  result.traps.speed = { value: await page.inputValue("#speed"), answered: await count() };
  await page.waitForTimeout(WATCH_MS);
  await page.click("#scrub");
  await page.focus("#scrub");
  await page.keyboard.press("ArrowUp");
  await answered(3);
  result.traps.scrubber = { answered: await count() };
  await page.waitForTimeout(WATCH_MS);
  await page.click("#loop"); // unticks it: a click is the control's
  await page.focus("#loop");
  const before = { loop: await page.isChecked("#loop"), play: await page.textContent("#play") };
  await page.keyboard.press(" ");
  await page.waitForFunction((t) => document.querySelector("#play").textContent !== t, before.play, { timeout: 5_000 });
  result.traps.loop = { before, after: { loop: await page.isChecked("#loop"), play: await page.textContent("#play") },
    answered: await count() };
  await page.keyboard.press("ArrowDown");
  await answered(4);
  step("answered with the keyboard");
  await page.keyboard.press("z");
  await page.waitForFunction(() => document.querySelector("#label-status").textContent.startsWith("Undone"));
  step("undid one");
  await page.keyboard.press("ArrowLeft");
  await page.waitForFunction(() => window.__ailp.answered >= 5, null, { timeout: 240_000 });
  await page.waitForFunction(() => document.querySelector("#stat-total").textContent === "4");
  result.page_total = await page.textContent("#stat-total");
  result.ready_ms = await page.evaluate(() => window.__ailp.readyTimes);
  result.round_text = await page.textContent("#stat-round");
  result.rate_text = await page.textContent("#stat-rate");
  result.label_task = await page.textContent("#label-task");
  result.label_goal = await page.textContent("#label-goal");
  result.label_title = await page.textContent("#label-title");
  step("counts on the label page");
  // The counts are the server's: a reload keeps them.
  await page.reload();
  await page.waitForFunction(() => document.querySelector("#stat-total")?.textContent === "4", null, { timeout: 30_000 });
  result.total_after_reload = await page.textContent("#stat-total");
  step("counts after a reload");

  await page.goto(`${BASE}/#/runs/${result.run_id}`);
  await page.waitForFunction(() => document.querySelector("#dash-labels")?.textContent === "4", null, { timeout: 60_000 });
  result.dashboard_labels = await page.textContent("#dash-labels");
  result.dashboard_demos = await page.textContent("#dash-demos");
  try {
    await page.waitForFunction(() => document.querySelector("#eval-note")?.textContent.startsWith("After"), null, { timeout: 90_000 });
    await page.waitForFunction(() => document.querySelector(".eval-clip").readyState >= 2, null, { timeout: 30_000 });
    result.evaluation_clip = true;
  } catch {
    result.evaluation_clip = false;
  }
  await page.waitForSelector('.chart[data-chart="Evaluation success rate"] .uplot canvas', { timeout: 60_000 });
  // Values on hover: the legend reads the success rate under the cursor.
  const over = page.locator('.chart[data-chart="Evaluation success rate"] .u-over');
  const box = await over.boundingBox();
  const legendValue = '.chart[data-chart="Evaluation success rate"] .u-legend .u-series:nth-child(2) .u-value';
  await over.hover({ position: { x: box.width / 2, y: box.height / 2 } }); // scrolls it into view
  await over.hover({ position: { x: box.width - 3, y: box.height / 2 } });
  await page.waitForFunction((sel) => /^[\d.]+$/.test(document.querySelector(sel).textContent), legendValue,
    { timeout: 5_000 }).catch(() => undefined);
  result.hover_value = await page.textContent(legendValue);
  result.chart_axes = await page.$$eval('.chart[data-chart="Evaluation success rate"] .u-axis', (a) => a.length);
  result.dashboard_progress = await page.textContent("#dash-progress");
  await page.screenshot({ path: join(OUT, "dashboard.png"), fullPage: true });
  await axe(page, "dashboard");
  step("dashboard");

  // Teachers, from the run's page: invite one (token shown once, copied), see them listed, revoke.
  await page.fill("#invite-name", "ana");
  await page.click("#invite");
  const anaToken = (await (await page.waitForSelector("#invite-token")).textContent()).trim();
  await page.click("#invite-copy");
  await page.waitForFunction(() => document.querySelector("#invite-copy").textContent === "Copied");
  result.invite = { copied: (await page.evaluate(() => navigator.clipboard.readText())) === anaToken };
  const me = async (tok) => (await fetch(`${BASE}/api/me`, { headers: { Authorization: `Bearer ${tok}` } })).status;
  result.invite.before = await me(anaToken);
  const anaRow = page.locator("#teachers tbody tr", { hasText: "ana" });
  result.invite.listed = await anaRow.count();
  await anaRow.locator('button[data-action="revoke"]').click();
  await page.waitForFunction(() => ![...document.querySelectorAll("#teachers tbody tr td:first-child")]
    .some((td) => td.textContent === "ana"), null, { timeout: 10_000 });
  result.invite.after = await me(anaToken);
  result.invite.note = await page.textContent("#invite-result");
  step("invited and revoked a teacher");

  // Record a demonstration: the service starts a tele-operation viewer and the UI opens it.
  const [popup] = await Promise.all([page.waitForEvent("popup", { timeout: 30_000 }), page.click("#teleop-start")]);
  await page.waitForFunction(() => document.querySelector("#teleop-note")?.textContent.startsWith("Viewer open"),
    null, { timeout: 90_000 });
  await popup.waitForURL(/^http:\/\/127\.0\.0\.1:\d+\/$/, { timeout: 30_000 });
  await popup.waitForSelector("canvas", { timeout: 60_000 });
  result.teleop_url = popup.url();
  result.teleop_note = await page.textContent("#teleop-note");
  result.demo_list = await page.textContent("#demo-list");
  await popup.close();
  step("teleop viewer");

  // The pages at three sizes (docs/screenshots/), and the label page on a phone: it fits the
  // width, and both clips and the answer buttons are in view without scrolling.
  mkdirSync(join(OUT, "screens"), { recursive: true });
  result.layout = {};
  for (const [w, hgt] of [[1280, 800], [1920, 1080], [390, 844]]) {
    await page.setViewportSize({ width: w, height: hgt });
    const size = `${w}x${hgt}`;
    await page.goto(`${BASE}/#/runs`);
    await page.waitForSelector(`tr[data-run="${result.run_id}"]`);
    await page.screenshot({ path: join(OUT, "screens", `runs-${size}.png`), fullPage: true });
    await page.goto(`${BASE}/#/runs/${result.run_id}`);
    await page.waitForSelector("#dash-status");
    await page.waitForSelector(".chart .uplot canvas", { timeout: 30_000 });
    await page.screenshot({ path: join(OUT, "screens", `dashboard-${size}.png`), fullPage: true });
    const fits = () => page.evaluate(() => document.documentElement.scrollWidth <= window.innerWidth);
    const dashboardFits = await fits();
    await page.goto(`${BASE}/#/label/${result.run_id}`);
    await page.waitForFunction(() => window.__ailp && window.__ailp.shown !== null, null, { timeout: 90_000 });
    await page.waitForTimeout(400);
    await page.screenshot({ path: join(OUT, "screens", `label-${size}.png`) });
    const inView = await page.evaluate(() => ["#clip-left", "#clip-right", "#ans-left", "#ans-equal", "#ans-skip", "#ans-right"]
      .filter((sel) => {
        const r = document.querySelector(sel).getBoundingClientRect();
        return !(r.top >= 0 && r.left >= 0 && r.bottom <= window.innerHeight && r.right <= window.innerWidth && r.width > 0);
      }));
    result.layout[size] = { label_fits: await fits(), dashboard_fits: dashboardFits, out_of_view: inView };
  }
  await page.setViewportSize({ width: 1280, height: 800 });
  step("layouts");

  // Pause from the runs list: the row shows the request at once, before the worker confirms.
  await page.goto(`${BASE}/#/runs`);
  await page.click(`tr[data-run="${result.run_id}"] button[data-action="pause"]`);
  await page.waitForFunction((id) => {
    const s = document.querySelector(`tr[data-run="${id}"] .status`)?.textContent;
    return s === "pausing" || s === "paused";
  }, result.run_id, { timeout: 5_000 });
  result.status_after_pause = await page.textContent(`tr[data-run="${result.run_id}"] .status`);
  await page.waitForFunction((id) => document.querySelector(`tr[data-run="${id}"] .status`)?.textContent === "paused",
    result.run_id, { timeout: 60_000 });
  result.resume_offered = await page.isVisible(`tr[data-run="${result.run_id}"] button[data-action="resume"]`);
  step("paused");

  // A teacher who opens a run they were not invited to: told so once, and nothing polls it.
  const invite = await (await fetch(`${BASE}/api/runs/${result.run_id}/invites`, { method: "POST",
    headers: { Authorization: `Bearer ${TOKEN}`, "Content-Type": "application/json" },
    body: JSON.stringify({ name: "visitor", role: "teacher" }) })).json();
  const teacher = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await teacher.goto(BASE);
  await teacher.fill("#token", invite.token);
  await teacher.click("#sign-in");
  await teacher.waitForSelector("#nav:not([hidden])");
  const other = result.run_id + 1000;
  result.refused = {};
  for (const [name, hash, selector] of [["label", `#/label/${other}`, "#label-refused"], ["dashboard", `#/runs/${other}`, "#dash-refused"]]) {
    await teacher.goto(`${BASE}/${hash}`);
    await teacher.waitForSelector(selector, { timeout: 15_000 });
    let calls = 0;
    const counter = (req) => { if (req.url().includes(`/${other}`) || req.url().includes(`run_id=${other}`)) calls += 1; };
    teacher.on("request", counter);
    await teacher.waitForTimeout(3_000);
    teacher.off("request", counter);
    result.refused[name] = { text: await teacher.textContent(selector), requests_in_3s: calls };
    await axe(teacher, `refused-${name}`);
  }
  await teacher.close();
  step("inaccessible runs");

  // The API docs, offline, with the token the UI signed in with (the schema is private).
  await page.goto(`${BASE}/docs`);
  await page.waitForSelector(".opblock", { timeout: 30_000 });
  result.docs_operations = await page.locator(".opblock").count();
  step("docs");
} finally {
  writeFileSync(join(OUT, "result.json"), JSON.stringify(result, null, 2));
  await browser.close();
}
