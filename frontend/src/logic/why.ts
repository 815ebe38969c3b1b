/** Why the learner asked a query (QueryOut.explanation), in the words and scale the label page's
 * strips show: one y-scale for every clip of the query, so their rewards compare at a glance. */
import type { Explanation } from "../api";

export interface Scale { lo: number; hi: number }

/** The range of every clip's reward (± its spread), so the strips share one scale. */
export function sharedScale(e: Explanation): Scale {
  let lo = Infinity;
  let hi = -Infinity;
  e.rewards.forEach((r, c) => r.forEach((v, t) => {
    const s = e.spread?.[c]?.[t] ?? 0;
    lo = Math.min(lo, v - s);
    hi = Math.max(hi, v + s);
  }));
  if (!Number.isFinite(lo)) return { lo: 0, hi: 1 };
  if (hi - lo < 1e-9) return { lo: lo - 0.5, hi: hi + 0.5 };
  return { lo, hi };
}

/** The strip's caption for clip `c`: the learner's predicted answer, and (on the first clip) the
 * rule and score that chose the query. */
export function stripCaption(e: Explanation, c: number): string {
  let guess: string;
  if (e.p_first !== null && e.rewards.length === 2) {
    const p = c === 0 ? e.p_first : 1 - e.p_first;
    guess = `P(better) ${p.toFixed(2)}`;
  } else {
    guess = `predicted #${e.order.indexOf(c) + 1}`;
  }
  if (c !== 0) return guess;
  const why = e.score === null ? e.selection : `${e.selection} ${e.score.toFixed(2)}`;
  return `${guess} · ${why}`;
}

/** The step of a clip shown at `fraction` (0–1) of the clock, for the strip's cursor. */
export function stepAt(fraction: number, steps: number): number {
  if (steps <= 0) return 0;
  return Math.min(steps - 1, Math.max(0, Math.floor(fraction * steps)));
}
