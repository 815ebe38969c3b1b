// The browser test of queries of k clips: a real Chromium (Debian's) ranks 3 clips and rates 3
// clips by keyboard alone, and ranks 4 clips on a phone by tapping them. Each run is created
// through the create form. What each step showed goes to OUT_DIR/result.json; the answers stored
// are checked by tests/frontend/test_browser_kinds.py.
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { BASE, CONFIG, OUT, TOKEN, launch, recorder } from "./harness.mjs";

const browser = await launch();
const { result, step, axe } = recorder({ runs: {} });

// A run made through the create form, as a person makes it.
const createRun = async (page, name, kind, clips) => {
  await page.goto(`${BASE}/#/runs`);
  await page.waitForSelector("#create-run");
  await page.selectOption("#method", "ailp");
  await page.selectOption("#task", "point-reach");
  await page.fill("#demos", "1");
  await page.fill("#prefs_per_round", "4");
  await page.fill("#query_interval", "300");
  await page.fill("#steps", "100000");
  await page.selectOption("#feedback_kind", kind);
  await page.fill("#clips_per_query", String(clips));
  await page.fill("#run-name", name);
  if (!(await page.isVisible("#config"))) await page.click("#advanced summary");
  await page.fill("#config", CONFIG);
  await page.click("#create");
  await page.waitForFunction((n) => document.querySelector("#created")?.textContent.includes(n)
    || document.querySelector("#create-error").textContent, name);
  const err = await page.textContent("#create-error");
  if (err) throw new Error(`create ${name}: ${err}`);
  const id = Number((await page.textContent("#created")).match(/#(\d+)/)[1]);
  result.runs[name] = { id, kind, clips, shown: [], answered: [] };
  return id;
};

const shownQuery = (page) => page.evaluate(() => window.__ailp?.shown ?? null);
// The next query on screen after `previous` (null for the first), playing.
const nextShown = async (page, previous) => {
  await page.waitForFunction((p) => window.__ailp && window.__ailp.shown !== null && window.__ailp.shown !== p
    && !window.__ailp.busy, previous, { timeout: 240_000 });
  await page.waitForTimeout(800); // a teacher watches before answering
  return shownQuery(page);
};
const badges = (page, k) => page.evaluate((n) => Array.from({ length: n }, (_, i) => {
  const b = document.querySelector(`#badge-${i}`);
  return b.hidden ? null : b.textContent;
}), k);
const pressAll = async (page, keys) => { for (const k of keys) await page.keyboard.press(k); };
const answeredCount = (page) => page.evaluate(() => window.__ailp.answered);
const waitAnswered = (page, n) => page.waitForFunction((k) => window.__ailp.answered >= k, n, { timeout: 60_000 });

try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await page.route((url) => !url.href.startsWith(BASE), (route) => route.abort());
  page.on("console", (m) => { if (m.type() === "error") console.log("browser:", m.text()); });
  await page.goto(BASE);
  await page.waitForSelector("#token");
  await page.fill("#token", TOKEN);
  await page.click("#sign-in");
  await page.waitForSelector("#create-run");
  const rankId = await createRun(page, "rank three", "ranking", 3);
  const rateId = await createRun(page, "rate three", "rating", 3);
  const phoneId = await createRun(page, "rank four", "ranking", 4);
  step("created runs");

  // Rank 3 clips by keyboard: 3, then 1, take back 1, tie 1 with 3, then 2.
  const rank = result.runs["rank three"];
  await page.goto(`${BASE}/#/label/${rankId}`);
  let q = await nextShown(page, null);
  result.rank_title = await page.textContent("#label-title");
  result.rank_shortcuts = await page.$$eval(".shortcuts li kbd", (ks) => ks.map((k) => k.textContent));
  await axe(page, "ranking");
  await page.screenshot({ path: join(OUT, "ranking.png") });
  await pressAll(page, ["3", "1"]);
  result.rank_badges_two = await badges(page, 3);
  result.rank_draft = await page.textContent("#draft-text");
  await page.keyboard.press("Backspace");
  result.rank_badges_back = await badges(page, 3);
  await page.keyboard.press("Enter"); // never answers
  await pressAll(page, ["=", "1"]);
  result.rank_badges_tied = await badges(page, 3);
  result.rank_answered_before_last = await answeredCount(page);
  await page.keyboard.press("2");
  await waitAnswered(page, 1);
  result.rank_saved = await page.textContent("#saved-text");
  rank.answered.push(q);
  // A second: 1, 2, 3 in order (no tie).
  q = await nextShown(page, q);
  await pressAll(page, ["1", "2", "3"]);
  await waitAnswered(page, 2);
  rank.answered.push(q);
  step("ranked 3 clips by keyboard");

  // Rate 3 clips by keyboard: the selected clip takes the number, the next unscored one is selected.
  const rate = result.runs["rate three"];
  await page.goto(`${BASE}/#/label/${rateId}`);
  q = await nextShown(page, null);
  result.rate_title = await page.textContent("#label-title");
  await axe(page, "rating");
  await page.screenshot({ path: join(OUT, "rating.png") });
  const selected = () => page.evaluate(() => document.querySelector(".clip-box.selected")?.id ?? null);
  result.rate_selected_first = await selected();
  await pressAll(page, ["4", "ArrowRight", "2", "Backspace"]);
  result.rate_badges_partial = await badges(page, 3);
  result.rate_selected_after_back = await selected();
  await page.keyboard.press("1"); // clip 3 gets 1; clip 2 is the one left
  result.rate_selected_last = await selected();
  await page.keyboard.press("5");
  await waitAnswered(page, 1);
  result.rate_saved = await page.textContent("#saved-text");
  rate.answered.push(q);
  // A second, reaching the clips with Tab: focus lands on a clip's scores, and stays with the
  // selection as it moves.
  q = await nextShown(page, q);
  const focused = () => page.evaluate(() => document.activeElement?.id ?? null);
  const tabs = [];
  for (let i = 0; i < 40 && (await focused()) !== "scores-0"; i++) {
    await page.keyboard.press("Tab");
    tabs.push(await focused());
  }
  result.rate_tab_order = tabs;
  await page.keyboard.press("Tab");
  result.rate_focus_after_tab = await focused();
  result.rate_selected_after_tab = await selected();
  await page.keyboard.press("Enter"); // never answers, nor scores
  await page.keyboard.press("3"); // clip 2
  result.rate_focus_follows = await focused();
  await pressAll(page, ["2", "Backspace", "4", "1"]); // clip 3: 2, taken back, 4; then clip 1: 1
  await waitAnswered(page, 2);
  rate.answered.push(q);
  step("rated 3 clips by keyboard");

  // A phone (390 × 844): 4 clips as 2 × 2 with the answers in view; ranked by tapping the clips.
  const phone = result.runs["rank four"];
  await page.setViewportSize({ width: 390, height: 844 });
  await page.goto(`${BASE}/#/label/${phoneId}`);
  q = await nextShown(page, null);
  await page.screenshot({ path: join(OUT, "phone-4-clips.png") });
  const ids = ["#clip-0", "#clip-1", "#clip-2", "#clip-3", "#ans-skip", "#ans-back", "#undo"];
  result.phone = await page.evaluate((sels) => ({
    fits: document.documentElement.scrollWidth <= window.innerWidth,
    out_of_view: sels.filter((sel) => {
      const r = document.querySelector(sel).getBoundingClientRect();
      return !(r.top >= 0 && r.left >= 0 && r.bottom <= window.innerHeight && r.right <= window.innerWidth && r.width > 0);
    }),
    columns: getComputedStyle(document.querySelector("#stage")).gridTemplateColumns.split(" ").length,
  }), ids);
  await axe(page, "phone-ranking");
  const before = await answeredCount(page);
  for (const i of [3, 2, 1, 0]) await page.click(`#pick-${i}`);
  await waitAnswered(page, before + 1);
  phone.answered.push(q);
  // Undo brings it back with no ranks; can't tell answers it.
  await page.click("#undo");
  await page.waitForFunction((id) => window.__ailp.shown === id && !window.__ailp.busy, q);
  result.phone_badges_after_undo = await badges(page, 4);
  await page.keyboard.press("ArrowDown");
  await waitAnswered(page, before + 2);
  phone.answered.push(q);
  step("ranked 4 clips on a phone");
} catch (e) {
  result.error = String(e.stack ?? e);
  throw e;
} finally {
  writeFileSync(join(OUT, "result.json"), JSON.stringify(result, null, 2));
  await browser.close();
}
