/** A teacher's fitted noise model (GET /api/runs/{id}/invites, `fit`) in words for the
 * Teachers card. The server fits B-Pref's teacher model to the answers against the true returns:
 * P(left) = ε + (1 − 2ε) σ(β ΔR + bias) for pairs; for rankings, Plackett–Luce on βR with the
 * bias on the first clip shown and adjacent tiers swapped with probability ε. Infinite ends come
 * as null. */
import type { Estimate, Gold, TeacherFit } from "../api";

function num(x: number | null, digits: number, end: "low" | "high" | "value"): string {
  if (x === null) return end === "low" ? "−∞" : "∞";
  if (Math.abs(x) >= 100) return x.toFixed(0);
  return Number(x.toPrecision(digits)).toString().replace("-", "−");
}

/** "0.05 [0.03, 0.07]": the value and its interval. */
export function estimateText(e: Estimate, digits = 2): string {
  return `${num(e.value, digits, "value")} [${num(e.low, digits, "low")}, ${num(e.high, digits, "high")}]`;
}

/** "92% [85–96%]". */
export function rateText(e: Estimate): string {
  const p = (x: number | null) => `${Math.round((x ?? 0) * 100)}`;
  return `${p(e.value)}% [${p(e.low)}–${p(e.high)}%]`;
}

export interface FitText {
  agreement: string;
  model: string;
  /** The equal and can't-tell rates by margin, for the cell's tooltip. */
  detail: string;
}

export function fitText(fit: TeacherFit | null | undefined): FitText {
  if (!fit) return { agreement: "–", model: "no answered pair or ranking yet", detail: "" };
  const ranked = fit.kind === "ranking";
  const agreement = fit.agreement ? rateText(fit.agreement) : "–";
  let model: string;
  if (!fit.beta || !fit.epsilon || !fit.position_bias) {
    model = `too few answers to fit (${fit.strict} of 10)`;
  } else {
    const bias = fit.position_bias;
    const [first, other] = ranked ? ["the first clip", "the others"] : ["left", "right"];
    const side = bias.low !== null && bias.low > 0 ? ` (favours ${first})` : bias.high !== null && bias.high < 0 ? ` (favours ${other})` : "";
    model = `β ${estimateText(fit.beta)} · ε ${estimateText(fit.epsilon)} · ${ranked ? "first-clip" : "left"} bias ${estimateText(bias)}${side}`;
    if (fit.closest_preset) model += ` · closest preset: ${fit.closest_preset}`;
  }
  const bands = fit.by_margin.map((b) =>
    `|ΔR| ${num(b.margin_low, 2, "value")}–${num(b.margin_high, 2, "value")} (${b.answers}): equal ${rateText(b.equal)}, can't tell ${rateText(b.cant_tell)}`);
  const level = ranked
    ? `${Math.round(fit.level * 100)}% intervals over ${fit.answers} answered rankings (${fit.strict} of two or more tiers); rates over their clip pairs`
    : `${Math.round(fit.level * 100)}% intervals over ${fit.answers} answered pairs (${fit.strict} left or right)`;
  return { agreement, model, detail: [level, ...bands].join("\n") };
}

/** "9 of 10 right · 90% [60–98%]", the teacher's score on gold queries. */
export function goldText(gold: Gold | null | undefined): string {
  if (!gold || (!gold.answered && !gold.cant_tell)) return "–";
  if (!gold.accuracy) return `${gold.cant_tell} can't tell`;
  return `${rateText(gold.accuracy)} of ${gold.answered}`;
}

/** What the gold gate did to this teacher's labels, for the card; null when it did nothing. */
export function holdText(t: { held_at?: string | null; hold_released_at?: string | null; held_labels?: number }): string | null {
  if (!t.held_at) return null;
  if (t.hold_released_at) return "released: their labels go to the learner";
  const n = t.held_labels ?? 0;
  return `held back by the gold gate: ${n} label${n === 1 ? "" : "s"} waiting`;
}
