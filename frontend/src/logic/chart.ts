/** Small SVG line charts (no chart library: the figures are few and simple). */

export interface Series {
  name: string;
  color: string;
  points: Array<[number, number]>;
}

export interface ChartOptions {
  width: number;
  height: number;
  yMin?: number;
  yMax?: number;
  title: string;
}

const PAD = { left: 44, right: 10, top: 26, bottom: 24 };

export function extent(values: number[], lo?: number, hi?: number): [number, number] {
  let a = lo ?? Math.min(...values);
  let b = hi ?? Math.max(...values);
  if (!Number.isFinite(a) || !Number.isFinite(b)) return [0, 1];
  if (a === b) {
    a -= 0.5;
    b += 0.5;
  }
  return [a, b];
}

export function pathFor(points: Array<[number, number]>, x: [number, number], y: [number, number], w: number, h: number): string {
  const sx = (v: number) => PAD.left + ((v - x[0]) / (x[1] - x[0] || 1)) * (w - PAD.left - PAD.right);
  const sy = (v: number) => h - PAD.bottom - ((v - y[0]) / (y[1] - y[0] || 1)) * (h - PAD.top - PAD.bottom);
  return points.map(([a, b], i) => `${i ? "L" : "M"}${sx(a).toFixed(1)},${sy(b).toFixed(1)}`).join(" ");
}

function esc(s: string): string {
  return s.replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c] as string);
}

export function renderChart(series: Series[], o: ChartOptions): string {
  const all = series.flatMap((s) => s.points);
  const head = `<svg viewBox="0 0 ${o.width} ${o.height}" width="100%" role="img" aria-label="${esc(o.title)}">`;
  const title = `<text x="${PAD.left}" y="14" class="chart-title">${esc(o.title)}</text>`;
  if (all.length === 0) {
    return `${head}${title}<text x="${o.width / 2}" y="${o.height / 2}" text-anchor="middle" class="chart-empty">no data yet</text></svg>`;
  }
  const x = extent(all.map((p) => p[0]));
  const y = extent(all.map((p) => p[1]), o.yMin, o.yMax);
  const axes =
    `<line x1="${PAD.left}" y1="${o.height - PAD.bottom}" x2="${o.width - PAD.right}" y2="${o.height - PAD.bottom}" class="axis"/>` +
    `<text x="${PAD.left - 4}" y="${PAD.top + 4}" text-anchor="end" class="tick">${fmt(y[1])}</text>` +
    `<text x="${PAD.left - 4}" y="${o.height - PAD.bottom}" text-anchor="end" class="tick">${fmt(y[0])}</text>` +
    `<text x="${o.width - PAD.right}" y="${o.height - 6}" text-anchor="end" class="tick">${fmt(x[1])} steps</text>`;
  const lines = series
    .map((s) => `<path d="${pathFor(s.points, x, y, o.width, o.height)}" stroke="${s.color}" fill="none" stroke-width="2"><title>${esc(s.name)}</title></path>`)
    .join("");
  // One line of legend entries right of the title, so it never covers the lines.
  let x0 = o.width - PAD.right;
  const legend = [...series]
    .reverse()
    .map((s) => {
      const t = `<text x="${x0}" y="14" text-anchor="end" fill="${s.color}" class="legend">${esc(s.name)}</text>`;
      x0 -= 14 + 6.5 * s.name.length;
      return t;
    })
    .join("");
  return `${head}${title}${axes}${lines}${legend}</svg>`;
}

export function fmt(v: number): string {
  const a = Math.abs(v);
  if (a >= 1e6) return `${(v / 1e6).toFixed(1)}M`;
  if (a >= 1e3) return `${(v / 1e3).toFixed(1)}k`;
  if (a >= 10 || v === 0) return v.toFixed(0);
  return v.toFixed(2);
}
