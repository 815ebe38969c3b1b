// The browser test: a real Chromium (Debian's), driven by playwright-core, teaches a run through
// the UI: sign in, create a run, wait for a pair, label with the mouse and the keyboard, undo one,
// watch the counts; screenshots and timings go to OUT_DIR. Started by tests/frontend/test_browser.py.
import { mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { BASE, CONFIG, OUT, TOKEN, launch, recorder } from "./harness.mjs";

const browser = await launch();
const { result, step, axe } = recorder();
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
  // Why the learner asked this pair: a strip over each clip (the admin always sees it).
  await page.waitForTimeout(300);
  result.strips = await page.$$eval(".clip-box .strip", (els) => els.map((el) => ({
    caption: el.querySelector(".strip-text").textContent,
    drawn: (() => { const c = el.querySelector("canvas"); return c.width > 1 && c.height > 1; })() })));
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
  // Speed is a group of buttons: no list opens to swallow the keys (a <select> did, until Escape).
  await page.click('[data-speed="1.5"]');
  await page.focus('[data-speed="1.5"]');
  await page.keyboard.press("Enter"); // a focused speed button does what it says, nothing more
  await page.keyboard.press("ArrowRight");
  await answered(2);
  result.traps.speed = { value: await page.getAttribute("#speed", "data-value"), answered: await count() };
  await page.waitForTimeout(WATCH_MS);
  await page.click("#scrub");
  await page.focus("#scrub");
  await page.keyboard.press("ArrowUp");
  await answered(3);
  result.traps.scrubber = { answered: await count() };
  await page.waitForTimeout(WATCH_MS);
  await page.click("#loop"); // unticks it: a click is the control's, and gives focus back
  await page.waitForFunction(() => document.activeElement?.id !== "loop", null, { timeout: 5_000 });
  const before = { loop: await page.isChecked("#loop"), play: await page.textContent("#play") };
  await page.keyboard.press(" "); // no control focused: Space plays or pauses
  await page.waitForFunction((t) => document.querySelector("#play").textContent !== t, before.play, { timeout: 5_000 });
  const afterSpace = { loop: await page.isChecked("#loop"), play: await page.textContent("#play") };
  await page.focus("#loop"); // reached with the keyboard: Space is the checkbox's
  await page.keyboard.press(" ");
  result.traps.loop = { before, afterSpace, focusedSpace: { loop: await page.isChecked("#loop"),
    play: await page.textContent("#play") }, answered: await count() };
  await page.keyboard.press("ArrowDown");
  await answered(4);
  step("answered with the keyboard");
  await page.keyboard.press("z");
  await page.waitForFunction(() => document.querySelector("#label-status").textContent.startsWith("Undone"));
  step("undid one");
  await page.keyboard.press("ArrowLeft");
  await page.waitForFunction(() => window.__ailp.answered >= 5, null, { timeout: 240_000 });

  // Every control of the label page by keyboard alone: Tab reaches it, Enter or Space uses it,
  // the answer keys answer whatever has focus, and Tab never lands on an answer button.
  const tabTo = async (selector) => {
    await page.evaluate(() => document.activeElement?.blur());
    for (let i = 0; i < 60; i++) {
      await page.keyboard.press("Tab");
      if (await page.evaluate((sel) => document.activeElement?.matches(sel) ?? false, selector)) return true;
    }
    throw new Error(`Tab never reached ${selector}`);
  };
  result.keyboard = { order: [] };
  const k = result.keyboard;
  // Undo by its button, then answer again from the keyboard while the button keeps focus.
  await tabTo("#undo");
  await page.keyboard.press("Enter");
  await page.waitForFunction(() => document.querySelector("#label-status").textContent.startsWith("Undone"), null,
    { timeout: 30_000 }).catch(async (e) => {
    throw new Error(`undo by Enter: ${JSON.stringify(await page.evaluate(() => ({
      focus: document.activeElement?.id, status: document.querySelector("#label-status").textContent,
      probe: window.__ailp, videos: [...document.querySelectorAll("video")].map((v) => [v.id, v.readyState, v.src.slice(-40)]),
      error: document.querySelector("#label-error").textContent })))} ${e}`);
  });
  k.undo_by_enter = true;
  await page.waitForFunction(() => window.__ailp.shown !== null);
  await page.waitForTimeout(WATCH_MS);
  await page.keyboard.press("ArrowLeft");
  await page.waitForFunction(() => window.__ailp.answered >= 6, null, { timeout: 60_000 });
  k.answered_with_undo_focused = await count();
  await page.evaluate(() => document.activeElement?.blur());
  for (let i = 0; i < 30; i++) {
    await page.keyboard.press("Tab");
    result.keyboard.order.push(await page.evaluate(() => {
      const el = document.activeElement;
      return el?.id || el?.getAttribute("href") || el?.textContent?.trim().slice(0, 20) || el?.tagName;
    }));
  }
  await page.waitForFunction(() => window.__ailp.shown !== null && document.querySelector("#play").textContent === "Pause",
    null, { timeout: 30_000 }).catch(() => undefined);
  const playText = () => page.textContent("#play");
  // The button's text follows the clock at the next animation frame: wait for it (5 s at most).
  const playTurns = (from) => page.waitForFunction((t) => document.querySelector("#play").textContent !== t, from,
    { timeout: 5_000 }).catch(() => undefined);
  await tabTo("#play");
  k.play_before = await playText();
  await page.keyboard.press("Enter");
  await playTurns(k.play_before);
  k.play_after_enter = await playText();
  await page.keyboard.press(" ");
  await playTurns(k.play_after_enter);
  k.play_after_space = await playText();
  await tabTo('[data-speed="2"]');
  await page.keyboard.press(" ");
  k.speed_after_space = await page.getAttribute("#speed", "data-value");
  await tabTo('[data-speed="1"]');
  await page.keyboard.press("Enter");
  k.speed_after_enter = await page.getAttribute("#speed", "data-value");
  await tabTo("#loop");
  const loopWas = await page.isChecked("#loop");
  await page.keyboard.press(" ");
  k.loop_toggled = (await page.isChecked("#loop")) !== loopWas;
  await tabTo(".shortcuts summary");
  const openWas = await page.evaluate(() => document.querySelector(".shortcuts").open);
  await page.keyboard.press("Enter");
  k.shortcuts_toggled = (await page.evaluate(() => document.querySelector(".shortcuts").open)) !== openWas;
  await page.keyboard.press("Enter");
  step("label page by keyboard alone");
  await page.waitForFunction(() => document.querySelector("#stat-total").textContent === "4");
  result.page_total = await page.textContent("#stat-total");
  result.ready_ms = await page.evaluate(() => window.__ailp.readyTimes);
  result.round_text = await page.textContent("#stat-round");
  result.rate_text = await page.textContent("#stat-rate");
  result.label_task = await page.textContent("#label-task");
  result.label_goal = await page.textContent("#label-goal");
  result.label_title = await page.textContent("#label-title");
  result.label_phase = await page.textContent("#label-phase");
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

  // "Download policy": once the run has a checkpoint, the button saves the TorchScript file.
  const exportReady = async () => (await fetch(`${BASE}/api/runs/${result.run_id}/export?format=policy`,
    { headers: { Authorization: `Bearer ${TOKEN}` } })).status === 200;
  const waitFrom = Date.now();
  let ready = false;
  for (let i = 0; i < 120 && !(ready = await exportReady()); i++) await page.waitForTimeout(1000);
  result.policy_wait = { seconds: (Date.now() - waitFrom) / 1000, ready };
  console.log("policy export ready:", JSON.stringify(result.policy_wait));
  const [download] = await Promise.all([page.waitForEvent("download", { timeout: 60_000 }),
    page.click("#policy-download")]).catch(async (e) => {
    console.log("no download; the note says:", await page.textContent("#policy-note"));
    throw e;
  });
  const saved = join(OUT, "policy.pt");
  await download.saveAs(saved);
  await page.waitForFunction(() => !document.querySelector("#policy-best").disabled, null, { timeout: 30_000 })
    .catch(() => undefined);
  result.policy = { name: download.suggestedFilename(), bytes: readFileSync(saved).length,
    note: await page.textContent("#policy-note"), best: await page.textContent("#policy-best") };
  step("downloaded the policy");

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
  await page.waitForFunction(() => [...document.querySelectorAll("#teachers tbody tr.revoked td:first-child")]
    .some((td) => td.textContent === "ana"), null, { timeout: 10_000 });
  result.invite.after = await me(anaToken);
  result.invite.kept = { listed: await anaRow.count(), status: await anaRow.locator(".status.revoked").textContent(),
    labels: await anaRow.locator('td[data-col="Labels"]').textContent() };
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
    const runsOut = await page.evaluate((id) => {
      const row = document.querySelector(`tr[data-run="${id}"]`);
      const cells = [...row.querySelectorAll("td")].map((td, i) => [td.dataset.col ?? `cell ${i}`, td]);
      cells.push(["Label button", row.querySelector('a[href^="#/label/"]')]);
      return cells.filter(([, el]) => { const r = el.getBoundingClientRect();
        return r.width === 0 || r.left < 0 || r.right > window.innerWidth; }).map(([name]) => name);
    }, result.run_id);
    const runsFit = await page.evaluate(() => document.documentElement.scrollWidth <= window.innerWidth);
    await page.goto(`${BASE}/#/runs/${result.run_id}`);
    await page.waitForSelector("#dash-status");
    await page.waitForSelector(".chart .uplot canvas", { timeout: 30_000 });
    await page.screenshot({ path: join(OUT, "screens", `dashboard-${size}.png`), fullPage: true });
    const fits = () => page.evaluate(() => document.documentElement.scrollWidth <= window.innerWidth);
    const dashboardFits = await fits() && await page.evaluate(() => {
      const t = document.querySelector("#teachers");
      return !t || (t.getBoundingClientRect().right <= window.innerWidth && t.scrollWidth <= t.parentElement.clientWidth);
    });
    await page.goto(`${BASE}/#/label/${result.run_id}`);
    await page.waitForFunction(() => window.__ailp && window.__ailp.shown !== null, null, { timeout: 90_000 });
    await page.waitForTimeout(400);
    await page.screenshot({ path: join(OUT, "screens", `label-${size}.png`) });
    const inView = await page.evaluate(() => ["#clip-left", "#clip-right", "#ans-left", "#ans-equal", "#ans-skip", "#ans-right"]
      .filter((sel) => {
        const r = document.querySelector(sel).getBoundingClientRect();
        return !(r.top >= 0 && r.left >= 0 && r.bottom <= window.innerHeight && r.right <= window.innerWidth && r.width > 0);
      }));
    result.layout[size] = { label_fits: await fits(), dashboard_fits: dashboardFits, out_of_view: inView,
      runs_fit: runsFit, runs_out_of_view: runsOut };
  }
  await page.setViewportSize({ width: 1280, height: 800 });
  step("layouts");

  // The route race: the runs page waits 3 s for /api/methods, and the admin opens Label before it
  // has drawn. The runs page must never draw over the label page, and once the admin has moved on
  // to the dashboard, keys store nothing and the label page's pairs are back in the queue.
  const runInfo = async () => (await (await fetch(`${BASE}/api/runs/${result.run_id}`,
    { headers: { Authorization: `Bearer ${TOKEN}` } })).json()).feedback;
  const labelsNow = async () => Object.values((await runInfo()).labels).reduce((a, b) => a + b, 0);
  const slowMethods = async (route) => { await new Promise((r) => setTimeout(r, 3000)); await route.continue(); };
  await page.route("**/api/methods", slowMethods);
  const race = { labels_before: await labelsNow() };
  await page.evaluate(() => { location.hash = "#/runs"; });
  await page.click('#nav a[href="#/label"]'); // at once, before the runs page has drawn
  await page.waitForFunction(() => window.__ailp && window.__ailp.shown !== null, null, { timeout: 90_000 });
  await page.waitForTimeout(3_500); // the runs page's requests come back meanwhile
  race.runs_page_drawn = await page.isVisible("#create-run");
  race.label_page_shown = await page.isVisible("#label-title");
  // #/label names the run whose pair is playing.
  race.label_title = await page.textContent("#label-title");
  race.label_task = await page.textContent("#label-task");
  race.held_on_label = (await runInfo()).queries_leased;
  await page.evaluate((id) => { location.hash = `#/runs/${id}`; }, result.run_id);
  await page.waitForSelector("#dash-status");
  for (const key of ["ArrowLeft", "ArrowDown", "ArrowUp", "ArrowRight"]) await page.keyboard.press(key);
  await page.waitForTimeout(1_500);
  race.labels_after = await labelsNow();
  race.held_after_leaving = (await runInfo()).queries_leased;
  await page.unroute("**/api/methods", slowMethods);
  result.race = race;
  step("route race");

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

  // The nav by keyboard: Runs and Label links on Enter, Sign out on Space.
  await page.goto(`${BASE}/#/runs/${result.run_id}`);
  await page.waitForSelector("#dash-status");
  const nav = {};
  await tabTo('#nav a[href="#/runs"]');
  await page.keyboard.press("Enter");
  await page.waitForSelector("#runs-body");
  nav.runs = await page.evaluate(() => location.hash);
  await tabTo('#nav a[href="#/label"]');
  await page.keyboard.press("Enter");
  await page.waitForSelector("#label-title");
  nav.label = await page.evaluate(() => location.hash);
  await tabTo("#sign-out");
  await page.keyboard.press(" ");
  await page.waitForSelector("#token");
  nav.signed_out = await page.evaluate(() => location.hash);
  result.keyboard_nav = nav;
  step("nav by keyboard");
} finally {
  writeFileSync(join(OUT, "result.json"), JSON.stringify(result, null, 2));
  await browser.close();
}
