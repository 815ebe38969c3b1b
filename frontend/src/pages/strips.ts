/** The thin strip over the foot of each clip: the learner's reward per frame (the ensemble's
 * spread as a band), a cursor on the shared clock, and the predicted answer. Only drawn when the
 * query carries an explanation (admins; teachers where the run shows predictions). */
import { h } from "../dom";
import type { Explanation } from "../api";
import { sharedScale, stepAt, stripCaption, type Scale } from "../logic/why";

/** The name of the user-timing measure of each redraw of the strips. */
export const DRAW_MEASURE = "ailp:strip-draw";

interface Strip { canvas: HTMLCanvasElement; rewards: number[]; spread: number[] | null }

export class ExplanationStrips {
  private strips: Strip[] = [];
  private scale: Scale = { lo: 0, hi: 1 };
  private last = -1;
  private measured = 0;

  /** Puts one strip on each clip box for this query's explanation (none when it has none). */
  show(boxes: HTMLElement[], e: Explanation | null | undefined): void {
    for (const b of boxes) b.querySelector(".strip")?.remove();
    this.strips = [];
    this.last = -1;
    if (!e) return;
    this.scale = sharedScale(e);
    boxes.forEach((box, c) => {
      const canvas = h("canvas", { class: "strip-plot", "aria-hidden": "true" }) as HTMLCanvasElement;
      const caption = stripCaption(e, c);
      box.append(h("div", { class: "strip", id: `strip-${c}`, title: `The learner's reward per frame. ${caption}` },
        canvas, h("span", { class: "strip-text" }, caption)));
      this.strips.push({ canvas, rewards: e.rewards[c] ?? [], spread: e.spread?.[c] ?? null });
    });
  }

  /** Redraws the strips with the cursor at `fraction` of the clock (skipped if unchanged). */
  draw(fraction: number): void {
    const key = Math.round(fraction * 1000);
    if (key === this.last || !this.strips.length) return;
    this.last = key;
    const start = performance.now();
    for (const s of this.strips) this.drawOne(s, fraction);
    // A user-timing entry per redraw (DevTools' timeline shows it; bench/strip_draw.py reads
    // it), kept to the last thousand or so.
    performance.measure(DRAW_MEASURE, { start });
    if (++this.measured % 1000 === 0) performance.clearMeasures(DRAW_MEASURE);
  }

  private drawOne(s: Strip, fraction: number): void {
    const c = s.canvas;
    const w = Math.max(1, Math.round(c.clientWidth * devicePixelRatio));
    const hgt = Math.max(1, Math.round(c.clientHeight * devicePixelRatio));
    if (c.width !== w || c.height !== hgt) { c.width = w; c.height = hgt; }
    const g = c.getContext("2d");
    if (!g || !s.rewards.length) return;
    g.clearRect(0, 0, w, hgt);
    const n = s.rewards.length;
    const x = (t: number) => (n === 1 ? w / 2 : (t / (n - 1)) * w);
    const y = (v: number) => hgt - ((v - this.scale.lo) / (this.scale.hi - this.scale.lo)) * (hgt - 2) - 1;
    if (s.spread) {
      g.fillStyle = "#7fb3ff55";
      g.beginPath();
      s.rewards.forEach((v, t) => g.lineTo(x(t), y(v + s.spread![t])));
      for (let t = n - 1; t >= 0; t--) g.lineTo(x(t), y(s.rewards[t] - s.spread[t]));
      g.fill();
    }
    g.strokeStyle = "#9fd0ff";
    g.lineWidth = Math.max(1, devicePixelRatio);
    g.beginPath();
    s.rewards.forEach((v, t) => (t ? g.lineTo(x(t), y(v)) : g.moveTo(x(t), y(v))));
    g.stroke();
    const at = stepAt(fraction, n);
    g.fillStyle = "#ffd24a";
    g.fillRect(Math.min(w - 2, x(at)), 0, Math.max(2, devicePixelRatio * 1.5), hgt);
  }
}
