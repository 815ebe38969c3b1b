/** The dashboard's live charts, drawn by uPlot: axes with ticks and units, values on hover in
 * the legend, points where the data is sparse, updated in place as metrics arrive. */
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { align, fmt, showPoints, type ChartSpec, type Points } from "../logic/chart";
import { h } from "../dom";

export class LiveChart {
  readonly box: HTMLElement;
  private plot: uPlot | null = null;
  private empty: HTMLElement;
  private resize: ResizeObserver;

  constructor(private spec: ChartSpec) {
    this.empty = h("p", { class: "chart-empty" }, "no data yet");
    this.box = h("div", { class: "chart", "data-chart": spec.title }, h("div", { class: "chart-title" }, spec.title), this.empty);
    this.resize = new ResizeObserver(() => this.plot?.setSize(this.size()));
    this.resize.observe(this.box);
  }

  private size(): { width: number; height: number } {
    return { width: Math.max(200, this.box.clientWidth - 8), height: 180 };
  }

  update(series: Record<string, Points | undefined>): void {
    let lines = this.spec.lines.filter((l) => series[l.metric]?.length);
    let yLabel = this.spec.yLabel;
    if (!lines.length && this.spec.fallback) {
      lines = this.spec.fallback.spec.lines.filter((l) => series[l.metric]?.length);
      yLabel = this.spec.fallback.spec.yLabel;
    }
    if (!lines.length) return;
    const data = align(lines.map((l) => series[l.metric] as Points));
    const key = lines.map((l) => l.metric).join("|");
    if (this.plot && this.plot.series.length - 1 === lines.length && this.box.dataset.lines === key) {
      this.plot.setData(data as uPlot.AlignedData);
      return;
    }
    this.plot?.destroy();
    this.empty.remove();
    this.box.dataset.lines = key;
    const points = { show: (u: uPlot) => showPoints(u.data[0].length), size: 6 };
    this.plot = new uPlot({
      ...this.size(),
      scales: { x: { time: false }, y: this.spec.yRange ? { range: this.spec.yRange } : {} },
      axes: [
        { label: "learning steps", values: (_u, ticks) => ticks.map((t) => fmt(t)), size: 40, labelSize: 18 },
        { label: yLabel, values: (_u, ticks) => ticks.map((t) => fmt(t)), size: 50, labelSize: 18 },
      ],
      series: [
        { label: "step", value: (_u, v) => fmt(v) },
        ...lines.map((l) => ({ label: l.label, stroke: l.color, width: 2, points, spanGaps: true,
          value: (_u: uPlot, v: number | null) => fmt(v) })),
      ],
      legend: { live: true },
      cursor: { drag: { x: false, y: false } },
    }, data as uPlot.AlignedData, this.box);
  }

  destroy(): void {
    this.resize.disconnect();
    this.plot?.destroy();
  }
}
