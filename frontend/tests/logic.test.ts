import { describe, expect, it } from "vitest";
import { CHARTS, align, bestText, fmt, showPoints } from "../src/logic/chart";
import { SyncClock, type Media } from "../src/logic/clock";
import { ANSWER_LABEL, actionForKey, isAnswer, keyDecision, shortcutsFor, type Mode } from "../src/logic/keys";
import { RankingDraft, RatingDraft } from "../src/logic/drafts";
import { LabelRate, rateText, roundText, waitingMessage } from "../src/logic/stats";
import { duration, phaseFraction, phaseText, pretrainingWait } from "../src/logic/progress";
import { applies, buildBody, ownSections, parseValue } from "../src/logic/settings";
import { estimateText, fitText, goldText, holdText } from "../src/logic/teachers";
import { sharedScale, stepAt, stripCaption } from "../src/logic/why";
import type { Method, Setting } from "../src/api";

class FakeMedia implements Media {
  currentTime = 0;
  paused = true;
  playbackRate = 1;
  constructor(public duration: number) {}
  play() { this.paused = false; }
  pause() { this.paused = true; }
}

describe("keys", () => {
  it("maps the documented shortcuts", () => {
    expect(actionForKey("ArrowLeft")).toBe("left");
    expect(actionForKey("ArrowRight")).toBe("right");
    expect(actionForKey("ArrowUp")).toBe("equal");
    expect(actionForKey("=")).toBe("equal");
    expect(actionForKey("ArrowDown")).toBe("skip");
    expect(actionForKey(" ")).toBe("playpause");
    expect(actionForKey("z")).toBe("undo");
    expect(actionForKey("q")).toBeNull();
    expect(actionForKey("z", true)).toBeNull(); // Ctrl+Z stays the browser's
    expect(isAnswer("skip") && !isAnswer("undo")).toBe(true);
    expect(ANSWER_LABEL.left).toBe("Left better");
  });

  it("lets shortcuts win over a focused control, and never lets Enter answer", () => {
    // A range, a select or a checkbox would take the arrows and Space: the shortcut wins.
    expect(keyDecision("ArrowLeft", false, "other")).toEqual({ action: "left", block: true });
    expect(keyDecision("ArrowLeft", false, "activatable")).toEqual({ action: "left", block: true });
    expect(keyDecision("z", false, "activatable")).toEqual({ action: "undo", block: true });
    // A focused button, link or checkbox does what it says on Enter and Space ...
    expect(keyDecision(" ", false, "activatable")).toEqual({ action: null, block: false });
    expect(keyDecision("Enter", false, "activatable")).toEqual({ action: null, block: false });
    // ... elsewhere Space plays or pauses ...
    expect(keyDecision(" ", false, "other")).toEqual({ action: "playpause", block: true });
    expect(keyDecision("Enter", false, "other")).toEqual({ action: null, block: false });
    // ... and Enter on an answer button does nothing at all.
    expect(keyDecision("Enter", false, "answer")).toEqual({ action: null, block: true });
    expect(keyDecision(" ", false, "answer")).toEqual({ action: "playpause", block: true });
    // Typing stays typing, and browser shortcuts stay the browser's.
    expect(keyDecision("z", false, "text")).toEqual({ action: null, block: false });
    expect(keyDecision("ArrowLeft", true, "other")).toEqual({ action: null, block: false });
  });

  const RANK3: Mode = { kind: "ranking", clips: 3 };
  const RATE4: Mode = { kind: "rating", clips: 4, scale: 5 };

  it("reads digits as clips in a ranking and as scores in a rating", () => {
    expect(["1", "3", "4", "=", "Backspace", "ArrowLeft", "ArrowUp", "ArrowDown"].map((k) => actionForKey(k, false, RANK3)))
      .toEqual(["1", "3", null, "tie", "back", null, null, "skip"]);
    expect(["1", "5", "6", "ArrowLeft", "ArrowRight", "Backspace", "=", "ArrowDown"].map((k) => actionForKey(k, false, RATE4)))
      .toEqual(["1", "5", null, "prev", "next", "back", null, "skip"]);
    // Digits mean nothing on a pair: a stray "1" answers nothing.
    expect(actionForKey("1")).toBeNull();
    // Digits and Backspace win over a focused control too, and Enter still never answers.
    expect(keyDecision("2", false, "activatable", RANK3)).toEqual({ action: "2", block: true });
    expect(keyDecision("Backspace", false, "activatable", RATE4)).toEqual({ action: "back", block: true });
    expect(keyDecision("Enter", false, "answer", RATE4)).toEqual({ action: null, block: true });
    expect(keyDecision("3", false, "text", RATE4)).toEqual({ action: null, block: false });
    // Each mode lists its own keys; every kind keeps can't tell, play / pause and undo.
    for (const m of [RANK3, RATE4, { kind: "preference" } as Mode]) {
      expect(shortcutsFor(m).map((s) => s.action)).toEqual(expect.arrayContaining(["skip", "playpause", "undo"]));
    }
    expect(shortcutsFor(RANK3)[0].keys).toBe("1–3");
  });
});

describe("a ranking being built", () => {
  it("places clips best first, ties with =, and takes steps back", () => {
    const d = new RankingDraft(4);
    expect(d.tie()).toBe(false); // nothing to tie with yet
    expect(d.place(2)).toBe(true);
    expect(d.place(2)).toBe(false); // a clip has one place
    expect(d.tie()).toBe(true);
    expect(d.place(0)).toBe(true);
    expect(d.place(3)).toBe(true);
    expect(d.tiers).toEqual([[2, 0], [3]]);
    expect([d.rankOf(2), d.rankOf(0), d.rankOf(3), d.rankOf(1)]).toEqual([1, 1, 2, null]);
    expect(d.tied(0) && !d.tied(3)).toBe(true);
    expect(d.text()).toBe("3 = 1 > 4");
    expect(d.complete).toBe(false);
    d.tie();
    expect(d.back()).toBe(true); // the armed tie first
    expect(d.tieNext).toBe(false);
    expect(d.back()).toBe(true); // then clip 4
    expect(d.tiers).toEqual([[2, 0]]);
    d.place(1);
    d.place(3);
    expect(d.complete).toBe(true);
    expect(d.response()).toEqual({ kind: "ranking", order: [[2, 0], [1], [3]] });
    expect(d.place(5)).toBe(false);
  });
});

describe("a rating being built", () => {
  it("scores the selected clip, moves on to the next unscored one, and takes back", () => {
    const d = new RatingDraft(3, 5);
    expect(d.set(4)).toBe(true);
    expect(d.selected).toBe(1);
    d.move(1);
    expect(d.set(2)).toBe(true); // clip 3
    expect(d.selected).toBe(1); // the one left
    expect(d.set(6)).toBe(false); // off the scale
    expect(d.complete).toBe(false);
    expect(() => d.response()).toThrow();
    d.move(-1);
    d.move(-1);
    expect(d.selected).toBe(2); // round the clips
    expect(d.set(5)).toBe(true); // a new score for clip 3
    expect(d.back()).toBe(true); // and taken back: clip 3 has its 2 again
    expect(d.scores).toEqual([4, null, 2]);
    expect(d.set(1, 1)).toBe(true);
    expect(d.complete).toBe(true);
    expect(d.response()).toEqual({ kind: "rating", scores: [4, 1, 2] });
    expect(d.text()).toBe("4, 1, 2");
  });
});

describe("SyncClock", () => {
  it("drives both clips from one time, holds the shorter one and loops", () => {
    let now = 0;
    const a = new FakeMedia(3.2), b = new FakeMedia(2.0);
    const c = new SyncClock([a, b], () => now);
    c.play();
    expect(a.paused || b.paused).toBe(false);
    now = 1500;
    c.sync();
    expect(c.time()).toBeCloseTo(1.5);
    expect(Math.abs(a.currentTime - 1.5)).toBeLessThan(0.1);
    now = 2500; // past b's end: b rests on its last frame, a plays on
    c.sync();
    expect(b.paused).toBe(true);
    expect(b.currentTime).toBeCloseTo(1.999, 2);
    now = 3500; // past the longer clip: loop
    expect(c.time()).toBeCloseTo(0.3);
  });

  it("pauses, seeks and changes speed without jumps", () => {
    let now = 0;
    const a = new FakeMedia(4), b = new FakeMedia(4);
    const c = new SyncClock([a, b], () => now);
    c.play();
    now = 1000;
    c.pause();
    expect(c.time()).toBeCloseTo(1);
    now = 5000;
    expect(c.time()).toBeCloseTo(1); // paused time does not advance
    c.seek(2.5);
    expect(a.currentTime).toBeCloseTo(2.5);
    c.play();
    c.setRate(2);
    expect(a.playbackRate).toBe(2);
    now = 5500;
    expect(c.time()).toBeCloseTo(3.5);
    c.loop = false;
    now = 9000;
    c.sync();
    expect(c.playing).toBe(false);
    expect(c.time()).toBeCloseTo(4);
  });
});

describe("LabelRate", () => {
  it("is a pace over a recent window, not hundreds a minute after two quick answers", () => {
    const r = new LabelRate();
    expect(r.perMinute(0)).toBeNull(); // nothing shown yet
    r.start(0);
    r.record(3_000);
    r.record(3_300);
    expect(r.perMinute(3_400)).toBeNull(); // 3.4 s of looking is too little to tell a pace
    expect(r.perMinute(30_000)).toBeCloseTo(4); // 2 labels in 30 s
    r.record(40_000);
    r.undo();
    expect(r.perMinute(60_000)).toBeCloseTo(2); // the undone one does not count
    r.record(400_000);
    // Only the last 5 minutes count: one label in them.
    expect(r.perMinute(400_000)).toBeCloseTo(0.2);
    expect(rateText(null)).toBe("–");
    expect(rateText(12.345)).toBe("12.3");
  });

  it("shows a round as x of N", () => {
    expect(roundText(3, 10)).toBe("3 of 10");
    expect(roundText(0, 0)).toBe("–");
    expect(roundText(11, 10)).toBe("10 of 10");
  });

  it("explains the wait", () => {
    const run = { id: 4, status: "running", pretraining: null };
    expect(waitingMessage({ rendering: 3, rendering_now: 1, estimate_seconds: 2.4 }, run)).toContain("about 2 s");
    expect(waitingMessage({ rendering: 0, rendering_now: 0 }, run)).toContain("next round");
    // "Preparing" only while a clip is being made; otherwise the state as it is.
    expect(waitingMessage({ rendering: 2, rendering_now: 0 }, run)).toBe(
      "2 pairs wait for clips that no worker is making right now; they appear once a training worker runs.");
    expect(waitingMessage({ rendering: 0, rendering_now: 0 }, { ...run, status: "paused" })).toContain("is paused");
    expect(waitingMessage({ rendering: 0, rendering_now: 0 }, { ...run, status: "completed" })).toContain("ended");
    expect(waitingMessage({ rendering: 0, rendering_now: 0 }, { ...run, pretraining: "explores" })).toBe("explores");
    expect(waitingMessage({ rendering: 0, rendering_now: 0 }, null)).toContain("your runs");
  });
});

describe("the best policy kept", () => {
  it("is the last evaluation marked as a new best", () => {
    expect(bestText({})).toBeNull();
    const series = {
      "eval/success": [{ step: 1000, value: 0.5 }, { step: 2000, value: 1 }, { step: 3000, value: 0 }],
      "eval/new_best": [{ step: 1000, value: 1 }, { step: 2000, value: 1 }, { step: 3000, value: 0 }],
    };
    expect(bestText(series)).toBe("success 100 % at 2,000 learning steps");
  });
});

describe("charts", () => {
  it("aligns lines on one x axis, with gaps where a line has no value", () => {
    const [xs, a, b] = align([[{ step: 0, value: 1 }, { step: 10, value: 2 }], [{ step: 5, value: 7 }, { step: 10, value: NaN }]]);
    expect(xs).toEqual([0, 5, 10]);
    expect(a).toEqual([1, null, 2]);
    expect(b).toEqual([null, 7, null]);
    expect(align([[{ step: 3, value: 0.5 }]])).toEqual([[3], [0.5]]); // a single point is data too
  });
  it("marks points where lines alone would hide the data, and formats ticks", () => {
    expect(showPoints(1) && showPoints(40) && !showPoints(500)).toBe(true);
    expect(fmt(12500)).toBe("12.5k");
    expect(fmt(0.25)).toBe("0.25");
    expect(fmt(null)).toBe("–");
  });
  it("gives every chart an axis label with its unit", () => {
    expect(CHARTS.every((c) => c.yLabel.length > 0 && c.lines.length > 0)).toBe(true);
  });
});

describe("run settings", () => {
  const s = (key: string, path: string, section: string | null, top: boolean, dflt: unknown, type: string) =>
    ({ key, path, section, top_level: top, default: dflt, json_schema: { type } }) as Setting;
  const alpha = s("alpha", "ldre.alpha", "ldre", true, 1, "number");
  const steps = s("steps", "steps", null, true, 300000, "integer");
  const ens = s("pebble.ensemble_size", "pebble.ensemble_size", "pebble", false, 3, "integer");
  const levels = s("drex.noise_levels", "drex.noise_levels", "drex", false, [0, 0.5, 1], "array");
  const m = (name: string, sections: string[]) => ({ name, sections }) as Method;
  const ailp = m("ailp", ["ldre", "feedback"]);
  const pebble = m("pebble", ["pebble", "feedback"]);
  const drex = m("drex-pebble", ["pebble", "drex", "feedback"]);
  const own = ownSections([ailp, pebble, drex]);

  it("applies a method's own sections to it alone, the shared ones to all", () => {
    expect(applies(alpha, ailp, own)).toBe(true);
    expect(applies(alpha, pebble, own)).toBe(false);
    expect(applies(ens, pebble, own) && !applies(ens, ailp, own)).toBe(true);
    expect(applies(steps, pebble, own) && applies(steps, ailp, own)).toBe(true);
  });

  it("parses values by their schema and names the setting when one is wrong", () => {
    expect(parseValue(steps, "2000")).toBe(2000);
    expect(parseValue(steps, "2.5")).toEqual({ error: "steps: not an integer" });
    expect(parseValue(alpha, "")).toEqual({ error: "alpha: not a number" });
    expect(parseValue(levels, "0, 0.25 1")).toEqual([0, 0.25, 1]);
  });

  it("leaves a blank server-chosen setting (the seed) out of the request", () => {
    const seed = s("seed", "seed", null, true, null, "integer");
    expect(parseValue(seed, "")).toBeNull();
    expect(parseValue(seed, "7")).toBe(7);
    const body = buildBody("button-press", pebble, new Map<Setting, number | null>([[seed, null], [steps, 10]]), own, undefined);
    expect(body).toEqual({ task: "button-press", method: "pebble", steps: 10 });
    expect(buildBody("button-press", pebble, new Map([[seed, 3]]), own, undefined)).toEqual(
      { task: "button-press", method: "pebble", seed: 3 });
  });

  it("puts top-level settings at the top and changed own ones under config", () => {
    const values = new Map<Setting, number | number[]>([[steps, 5000], [alpha, 2], [ens, 3], [levels, [0, 1]]]);
    const body = buildBody("button-press", pebble, values, own, { sac: { batch_size: 64 } });
    expect(body).toEqual({ task: "button-press", method: "pebble", steps: 5000,
      config: { sac: { batch_size: 64 } } }); // alpha is AILP's; ensemble_size unchanged; drex not pebble's
    const b2 = buildBody("button-press", drex, values, own, undefined);
    expect(b2.config).toEqual({ drex: { noise_levels: [0, 1] } });
  });
});

describe("a run's wait", () => {
  const pre = { phase_label: "pre-training", phase_done: 1250, phase_planned: 10000, seconds_left: 1750 };
  it("says the phase, the steps and the time left", () => {
    expect(phaseText(pre)).toBe("pre-training 1,250 / 10,000 steps · about 29 min left");
    expect(phaseText({ ...pre, seconds_left: null })).toBe("pre-training 1,250 / 10,000 steps");
    expect(phaseText({ ...pre, seconds_left: null, status: "running" })).toBe(
      "pre-training 1,250 / 10,000 steps · estimating the time left");
    expect(phaseFraction(pre)).toBeCloseTo(0.125);
    expect(pretrainingWait(pre)).toContain("1,250 of 10,000 steps, about 29 min left");
    expect(pretrainingWait({ ...pre, phase_label: "learning" })).toBeNull();
  });
  it("rounds durations as a person says them", () => {
    expect(duration(12)).toBe("about 10 s");
    expect(duration(2)).toBe("about 5 s");
    expect(duration(600)).toBe("about 10 min");
    expect(duration(4800)).toBe("about 1 h 20 min");
    expect(duration(7200)).toBe("about 2 h");
  });
});

describe("teachers", () => {
  const est = (value: number | null, low: number | null, high: number | null) => ({ value, low, high });
  const fit = {
    kind: "preference" as "preference" | "ranking", answers: 160, strict: 150, level: 0.95,
    agreement: est(0.92, 0.87, 0.95),
    beta: est(0.0512, 0.0296, 0.102), epsilon: est(0.0858, 0.0319, 0.152), position_bias: est(1.05, 0.351, 2.6),
    equal_rate: est(0.05, 0.02, 0.1), cant_tell_rate: est(0.01, 0, 0.04),
    by_margin: [{ margin_low: 0.4, margin_high: 31, answers: 53, equal: est(0.1, 0.04, 0.2), cant_tell: est(0, 0, 0.07) }],
    closest_preset: null as string | null,
  };
  it("writes a fit as values with their intervals, infinite ends as ∞", () => {
    const t = fitText(fit);
    expect(t.agreement).toBe("92% [87–95%]");
    expect(t.model).toBe("β 0.051 [0.03, 0.1] · ε 0.086 [0.032, 0.15] · left bias 1.1 [0.35, 2.6] (favours left)");
    expect(t.detail).toContain("|ΔR| 0.4–31 (53): equal 10% [4–20%]");
    expect(estimateText(est(null, 0.2, null))).toBe("∞ [0.2, ∞]");
    expect(estimateText(est(-6, null, 0.5))).toBe("−6 [−∞, 0.5]");
  });
  it("says when there is nothing to fit yet", () => {
    expect(fitText(null).model).toBe("no answered pair or ranking yet");
    expect(fitText({ ...fit, beta: null, epsilon: null, position_bias: null, strict: 4 }).model).toBe("too few answers to fit (4 of 10)");
    expect(fitText({ ...fit, position_bias: est(-0.8, -1.7, -0.5) }).model).toContain("(favours right)");
    expect(fitText({ ...fit, closest_preset: "mistake" }).model).toMatch(/\(favours left\) · closest preset: mistake$/);
  });
  it("reads a ranking's bias as the first clip's, and its rates as over clip pairs", () => {
    const t = fitText({ ...fit, kind: "ranking" });
    expect(t.model).toContain("first-clip bias 1.1 [0.35, 2.6] (favours the first clip)");
    expect(t.detail).toContain("160 answered rankings (150 of two or more tiers); rates over their clip pairs");
    expect(fitText({ ...fit, kind: "ranking", position_bias: est(-0.8, -1.7, -0.5) }).model).toContain("(favours the others)");
  });
});

describe("gold", () => {
  it("writes a teacher's gold score and the gate's hold", () => {
    expect(goldText(null)).toBe("–");
    expect(goldText({ answered: 10, cant_tell: 1, accuracy: { value: 0.9, low: 0.6, high: 0.98 } })).toBe("90% [60–98%] of 10");
    expect(goldText({ answered: 0, cant_tell: 2, accuracy: null })).toBe("2 can't tell");
    expect(holdText({ held_at: null })).toBeNull();
    expect(holdText({ held_at: "2026-12-17T07:00:00Z", hold_released_at: null, held_labels: 1 }))
      .toBe("held back by the gold gate: 1 label waiting");
    expect(holdText({ held_at: "2026-12-17T07:00:00Z", hold_released_at: "2026-12-17T08:00:00Z" })).toContain("released");
  });
});

describe("why", () => {
  const e = { rewards: [[0, 1, 2], [-1, 0, 3]], spread: [[0.5, 0.5, 0.5], [0, 0, 0]], p_first: 0.62, order: [0, 1],
    selection: "entropy", score: 0.664 };
  it("puts every clip of a query on one scale, spread included", () => {
    expect(sharedScale(e)).toEqual({ lo: -1, hi: 3 });
    expect(sharedScale({ ...e, rewards: [[2, 2]], spread: null })).toEqual({ lo: 1.5, hi: 2.5 });
  });
  it("captions each clip with the learner's guess, the first with why it asked", () => {
    expect(stripCaption(e, 0)).toBe("P(better) 0.62 · entropy 0.66");
    expect(stripCaption(e, 1)).toBe("P(better) 0.38");
    const ranking = { ...e, rewards: [[0], [1], [2]], p_first: null, order: [2, 0, 1], selection: "uniform", score: null };
    expect(stripCaption(ranking, 0)).toBe("predicted #2 · uniform");
    expect(stripCaption(ranking, 2)).toBe("predicted #1");
  });
  it("follows the clock to a step", () => {
    expect(stepAt(0, 250)).toBe(0);
    expect(stepAt(0.5, 250)).toBe(125);
    expect(stepAt(1, 250)).toBe(249);
    expect(stepAt(2, 250)).toBe(249);
  });
});
