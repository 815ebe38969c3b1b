// What every browser test script shares: its settings from the environment, Debian's Chromium,
// the step log and axe-core run inside the page (CDP evaluation is outside the page's CSP).
import { chromium } from "playwright-core";
import { mkdirSync, readFileSync } from "node:fs";
import { createRequire } from "node:module";

const AXE = readFileSync(createRequire(import.meta.url).resolve("axe-core/axe.min.js"), "utf8");

export const BASE = process.env.BASE_URL;
export const TOKEN = process.env.ADMIN_TOKEN;
export const OUT = process.env.OUT_DIR;
export const CONFIG = process.env.RUN_CONFIG ?? "";
mkdirSync(OUT, { recursive: true });

export const launch = () => chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--autoplay-policy=no-user-gesture-required"],
});

/** The result a script writes, with its step log and what axe found on each page it checked. */
export function recorder(extra = {}) {
  const result = { steps: [], axe: {}, ...extra };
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
  return { result, step, axe };
}
